"""Learning gains for a periodic disturbance of a given period, from measured FRD data.

For a period of N samples the candidate harmonics are h = 1 .. ceil(N/2) - 1 at w_h = 2 pi h / (N Ts)
inside the measured band (or those asked for). Per harmonic the sensitivity S = 1 / (1 + sum_j G_j K_j)
of every plant and of every actuator subset the specification's H-infinity constraints name (e.g. an
actuator failed) must give |1 - g S| <= rho: the gain is the least one reaching ``rho`` (or the harmonic's
rho_min when that is larger, up to ``rho_max``; beyond, the harmonic is not learned), an SOC problem
(:func:`frdsynth.periodic.gains.least_gain`). Without a model of the random error here, the smallest gain
for the required convergence is the one that absorbs the least noise.

Verification: the factor on every plant and subset at the harmonic frequencies. It *fails* when a
factor reaches 1; otherwise it is *unverified*: the factor is met on the very points the gains were
designed on, and it is the quasi-static model (the loop settles within a period), which a loop with a
slow transient breaks (a table can diverge with every factor at 0.9). The exact per-period map needs a
model of the loop (the benchmark's check has one). Harmonics between measured points (relative
tolerance 1e-6) use interpolated data, and the check says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from ..analysis import closed_loop
from ..errors import ValidationError
from ..formatting import hz, hz_band
from ..frd import FRD
from ..verify.checks import Check, CheckKind, CheckStatus
from .gains import convergence_factors, least_gain, rho_min
from .law import MAX_PERIOD, LearningLaw

ON_GRID_RTOL = 1e-6


@dataclass(frozen=True)
class PeriodicLearning:
    law: LearningLaw
    check: Check
    extension: dict


@dataclass(frozen=True)
class Harmonics:
    """The candidate harmonics of a ``period``-sample table on measured data (:func:`periodic_harmonics`):
    ``numbers`` (H,) int, ``omega`` (H,) rad/s, ``G`` (plants, channels, H) the data there (interpolated
    between measured points), ``measured`` (H,) bool: the harmonic is a measured frequency."""

    period: int
    Ts: float
    numbers: np.ndarray
    omega: np.ndarray
    G: np.ndarray
    measured: np.ndarray

    @property
    def off_grid(self) -> list[int]:
        """The harmonics between measured points."""
        return [int(h) for h, m in zip(self.numbers, self.measured) if not m]

    def off_grid_words(self) -> str:
        """E.g. "3 harmonic(s) (e.g. 5 at 166.7 Hz) lie between measured points"."""
        off = self.off_grid
        return (f"{len(off)} harmonic(s) (e.g. {off[0]} at {hz(off[0] / (self.period * self.Ts), 5)} Hz) lie between "
                "measured points (measure at f_h = h / (N Ts))") if off else ""


def parse_harmonics(text: str | None) -> list[int] | None:
    """``"1-20,25,30"`` -> [1, ..., 20, 25, 30]; None -> None (all)."""
    if text is None:
        return None
    out: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if lo > hi:
                    raise ValueError
                out.update(range(lo, hi + 1))
            elif part:
                out.add(int(part))
        except ValueError:
            raise ValidationError(f"--harmonics: {part!r} is not a harmonic or a range like 1-20") from None
    if not out or min(out) < 1:
        raise ValidationError("--harmonics must name harmonics 1, 2, ...")
    return sorted(out)


def _response_at(frd, omega_h):
    """G at omega_h (plants, channels, H): measured where on the grid, else linear interpolation; and the
    on-grid mask (H,)."""
    om = frd.omega
    idx = np.clip(np.searchsorted(om, omega_h), 1, om.size - 1)
    lo, hi = idx - 1, idx
    near = np.where(np.abs(om[hi] - omega_h) < np.abs(om[lo] - omega_h), hi, lo)
    on = np.abs(om[near] - omega_h) <= ON_GRID_RTOL * omega_h
    w = (omega_h - om[lo]) / (om[hi] - om[lo])
    G = frd.response[:, :, lo] * (1 - w) + frd.response[:, :, hi] * w
    G[:, :, on] = frd.response[:, :, near[on]]
    return G, on


def periodic_harmonics(frd, period: int, harmonics=None) -> Harmonics:
    """The harmonics a ``period``-sample table learns on the measured ``frd``: ``harmonics`` (numbers,
    default every one in the measured band) checked against the period (1 .. ceil(period/2) - 1) and the
    data's band, with the data there. Needs no controller: a bad period or harmonic is refused (one-line
    ``ValidationError``) before any design work.
    """
    if not isinstance(period, (int, np.integer)) or isinstance(period, bool) or not 3 <= period <= MAX_PERIOD:
        raise ValidationError(f"--periodic must be a period of 3..{MAX_PERIOD} samples (got {period})")
    top = (period + 1) // 2 - 1
    cand = np.arange(1, top + 1) if harmonics is None else np.asarray(harmonics, dtype=int)
    if cand.size and cand.max() > top:
        raise ValidationError(f"--harmonics: harmonic {int(cand.max())} is above {top}, the highest of a "
                              f"{period}-sample period (h < period / 2)")
    omega_h = 2 * np.pi * cand / (period * frd.Ts)
    inside = (omega_h >= frd.omega[0] * (1 - ON_GRID_RTOL)) & (omega_h <= frd.omega[-1] * (1 + ON_GRID_RTOL))
    band = hz_band(frd.omega[0] / 2 / np.pi, frd.omega[-1] / 2 / np.pi, 4)
    if harmonics is not None and not inside.all():
        bad = cand[~inside]
        raise ValidationError(f"--harmonics: harmonic(s) {', '.join(map(str, bad[:5]))} of a {period}-sample period "
                              f"lie outside the measured band {band}")
    cand, omega_h = cand[inside], omega_h[inside]
    base = f"{hz(1 / (period * frd.Ts), 4)} Hz"
    if cand.size == 0:
        raise ValidationError(f"--periodic {period}: no harmonic of a {period}-sample period ({base} and its "
                              f"multiples below {top + 1}) lies in the measured band {band}")
    if cand.size == 1:  # the sensitivities are evaluated on an FRD, which needs two frequencies
        raise ValidationError(f"--periodic {period}: only harmonic {int(cand[0])} ({hz(omega_h[0] / 2 / np.pi, 4)} Hz) "
                              f"of a {period}-sample period lies in the measured band {band}; a learning table "
                              "needs at least 2 (a longer period has more)")
    G, on = _response_at(frd, omega_h)
    return Harmonics(int(period), frd.Ts, cand, omega_h, G, on)


def design_periodic(frd, controller, spec, period: int, *, harmonics=None, rho: float = 0.7,
                    rho_max: float = 0.95) -> PeriodicLearning:
    """Learning law for ``controller`` on the measured ``frd`` (all its plants), period in samples."""
    if not 0 < rho < rho_max < 1:
        raise ValidationError(f"need 0 < rho ({rho}) < rho_max ({rho_max}) < 1")
    plan = periodic_harmonics(frd, period, harmonics)
    cand, omega_h, on = plan.numbers, plan.omega, plan.measured
    at_h = FRD(omega_h, plan.G, frd.Ts, frd.plant_names, frd.channel_names)
    # every plant with all actuators and with each actuator subset the spec names (in the data's channel order)
    subsets = {tuple(frd.channel_names)} | {tuple(n for n in frd.channel_names if n in c.actuators)
                                            for c in spec.hinf if c.actuators}
    S = np.vstack([closed_loop(at_h, controller, channels=A).S for A in sorted(subsets)])  # (plants x subsets, H)
    chosen, gains, rows = [], [], []
    for i, h in enumerate(cand):
        _, rmin = rho_min(S[:, i])
        target = max(rho, rmin * 1.02 + 1e-3)
        g = least_gain(S[:, i], target) if target <= rho_max else None
        if g is not None:
            chosen.append(int(h))
            gains.append(g)
        rows.append({"harmonic": int(h), "freq_hz": float(omega_h[i] / 2 / np.pi), "measured": bool(on[i]),
                     "rho_min": float(rmin), "learned": g is not None})
    law = LearningLaw(period, np.asarray(chosen, dtype=int), np.asarray(gains, dtype=complex))
    sel = np.searchsorted(cand, law.harmonics)
    f = convergence_factors(law, S[:, sel]) if sel.size else np.zeros((S.shape[0], 0))
    fmax = float(f.max()) if f.size else 0.0
    off = [int(h) for h, o in zip(law.harmonics, on[sel]) if not o]  # learned ones only
    # every plant and actuator subset: no one loop (actuators None)
    verdict = partial(Check, f"periodic learning converges (period {period}, per harmonic, measured FRD, every "
                      "plant and subset)", kind=CheckKind.LEARNING_CONVERGENCE)
    if not law.harmonics.size:
        check = verdict(CheckStatus.UNVERIFIED, f"no harmonic can be learned with a factor below {rho_max:g} on "
                        "every plant and subset", {"evidence": "measured FRD"})
    elif fmax >= 1:
        check = verdict(CheckStatus.FAILED, f"largest factor |1 - g S| {fmax:.4f} per period",
                        {"evidence": "measured FRD", "max_factor": fmax})
    elif off:
        check = verdict(CheckStatus.UNVERIFIED,
                        f"{len(off)} learned harmonic(s) (e.g. {off[0]} at {hz(off[0] / (period * frd.Ts), 5)} Hz) are "
                        "not measured frequencies: their sensitivity is interpolated (measure at f_h = h / (N Ts))",
                        {"evidence": "measured FRD, interpolated", "off_grid": off, "max_factor": fmax})
    else:
        # the factor is met on the very points the gains were designed on, and it is the quasi-static model:
        # it says nothing about a loop whose transient outlasts a period (the exact per-period map needs a
        # model of the loop), so it is not evidence of convergence
        check = verdict(CheckStatus.UNVERIFIED,
                        f"per-harmonic factor |1 - g S| at most {fmax:.4f} per period over {law.harmonics.size} "
                        f"measured harmonics and {S.shape[0]} plant-subset loops, but on the design's own points and "
                        "in the quasi-static model only: exact convergence needs a model of the loop",
                        {"evidence": "measured FRD, design points, quasi-static", "max_factor": fmax})
    ext = {"law": law.to_dict(), "rho": rho, "rho_max": rho_max,
           "max_factor_per_harmonic": f.max(axis=0).tolist() if f.size else [], "harmonics": rows}
    return PeriodicLearning(law, check, ext)
