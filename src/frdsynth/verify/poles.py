"""The number of plant poles at z = 1 (integrators, a rigid body), read from the data itself.

With r poles at z = 1 a plant behaves at the lowest frequencies like c R(s) / s^r with R(0) = 1: the
magnitude tends to a slope of -20 r dB per decade and the phase to -90 r degrees (modulo 180: the sign of c
is free). Where a corner of the plant lies at or near the lowest measured frequency, neither the slope nor
the phase has reached its limit there (a stable low-pass plant shows -5 to -10 dB/decade and -20 to -30
degrees), so the count is decided by model fits: per plant and channel, over the lowest decade of the data
(then the lowest ``SPANS`` factors when no model fits a decade), the models

    M_r(s) = c (1 + s/w_z) / (s^r (1 + s/w_p)),   r = 0 .. ``MAX_COUNT``,

(c real of either sign, one real zero and one real pole each of either sign or absent; the delay of a
measurement is a real zero's worth of phase there) are fitted to G by least squares with relative
residuals. A corner below half the lowest measured frequency is not allowed: the
data cannot see it, and with it any count could pass for another (a pole at 0 with a zero just above it
looks like no pole). The residuals are relative (|log G - log M_r|), weighted by the data's relative
standard deviation std/|G| where the data carry one (:attr:`frdsynth.frd.FRD.std`), at least
``NOISE_FLOOR``, so that the fit is judged against the noise (without a std the best model's own residual
stands for it). The count is the r whose fit is acceptable (root-mean-square residual within ``ACCEPT``
noise standard deviations, or ``ACCEPT_REL`` relative without a std: the models are approximate, a mode
above the span leaves its tail in it) and clearly better than every other count's (by ``DISTINCT``
times, and by more than the noise); for r >= 1, also than r - 1 poles with a corner down to
``CORNER_BELOW`` times the lowest frequency (the slope must persist, not be a corner just below the data).
Otherwise the data cannot tell, and the estimate says why. Every plant must agree.

P = Y + sum_j G_j X_j has the poles of every acting channel, so the count of a loop is the largest count
of its channels (the VCM's 2 for the benchmark's dual-stage and VCM-only loops alike).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..formatting import hz
from ..frd import FRD

SPANS = (10.0, 4.0)  # fit over omega_min .. SPAN * omega_min, the first span a model fits
MIN_POINTS = 4
MIN_RATIO = 2.0  # the fitted points must span at least this frequency ratio
MAX_COUNT = 3
CORNER_MIN = 0.5  # corners of a model at least this times the lowest measured frequency
CORNER_BELOW = 0.1  # ... and, for the check that a count's slope persists, one fewer with a corner this low
# a fit is acceptable within this many noise standard deviations: the first-order models are approximate
# (a mode above the span still leaves its tail there), the decision rests on the counts' contrast
ACCEPT = 25.0
ACCEPT_REL = 0.15  # ... and, without a std, within this relative error
DISTINCT = 3.0  # the next best count's rms residual must be this many times the best one's, and above 1
NOISE_FLOOR = 1e-3  # relative noise assumed at least (model data: the low-order models' own misfit)


@dataclass(frozen=True)
class ChannelPoles:
    """The estimate for one channel: ``count`` (None when the data cannot tell), the best model's slope at
    the lowest point (in units of 20 dB/decade) and phase as omega -> 0 (deg) of every plant, the points
    fitted, and ``reason`` when undetermined. With a count, ``models`` holds every plant's fitted model of
    that count, (c, a_z, a_p) of c (1 + a_z s) / (s^count (1 + a_p s)) (s in rad/s), and ``misfits`` its
    root-mean-square relative residual |log G - log M| over the fitted points (noise and model error)."""

    channel: str
    count: int | None
    slopes: tuple[float, ...]
    phases_deg: tuple[float, ...]
    points: int
    reason: str = ""
    models: tuple[tuple[float, float, float], ...] = ()
    misfits: tuple[float, ...] = ()

    def describe(self) -> str:
        s = ", ".join(f"{20 * v:.1f}" for v in self.slopes)
        p = ", ".join(f"{v:.0f}" for v in self.phases_deg)
        return (f"{self.channel}: slope {s} dB/decade at the lowest point, phase {p} deg extrapolated to 0 Hz, by "
                f"low-order fits to the lowest {self.points} points")


@dataclass(frozen=True)
class PoleEstimate:
    """Estimated poles at z = 1 of every channel of an FRD; :meth:`count` of a set of acting channels."""

    channels: tuple[ChannelPoles, ...]
    f_low_hz: float

    def channel(self, name: str) -> ChannelPoles:
        for c in self.channels:
            if c.channel == name:
                return c
        raise ValidationError(f"no channel {name!r} in the pole estimate")

    def count(self, channels=None) -> int | None:
        """The loop's count with ``channels`` acting (default all): the largest channel count, None if
        any of them is undetermined."""
        sel = [c for c in self.channels if channels is None or c.channel in channels]
        if any(c.count is None for c in sel):
            return None
        return max((c.count for c in sel), default=0)

    def reason(self, channels=None) -> str:
        sel = [c for c in self.channels if (channels is None or c.channel in channels) and c.count is None]
        return "; ".join(f"{c.channel}: {c.reason}" for c in sel)

    def describe(self, channels=None) -> str:
        return "; ".join(c.describe() for c in self.channels if channels is None or c.channel in channels)

    def as_dict(self) -> dict:
        return {
            "f_low_hz": self.f_low_hz,
            "channels": [{"channel": c.channel, "count": c.count, "slope_db_per_decade": [20 * s for s in c.slopes],
                          "phase_at_dc_deg": list(c.phases_deg), "points": c.points, "reason": c.reason}
                         for c in self.channels],
        }


@dataclass(frozen=True)
class _Fit:
    count: int
    rms: float  # root-mean-square residual, in noise standard deviations (with a std) or relative
    slope: float  # of the fitted model at the lowest point, in units of 20 dB/decade
    phase_deg: float  # of the model's c R(s) s^-r as omega -> 0
    model: tuple[float, float, float] = (np.nan, np.nan, np.nan)  # (c, a_z, a_p)
    misfit: float = np.nan  # root-mean-square |log G - log M|, unweighted (relative)


def _fit_count(omega: np.ndarray, G: np.ndarray, rel_std: np.ndarray, r: int, *,
               corner_min: float = CORNER_MIN) -> _Fit:
    """The best model c (1 + a_z s) / (s^r (1 + a_p s)) over the given points (module docstring; the delay
    of a measurement there is a real zero's worth of phase, e^(-s tau) ~ 1 - s tau, so a zero of either sign
    stands for it). Linear least squares in (c, c a_z, a_p) on G s^r (1 + a_p s) = c (1 + a_z s), weighted
    by 1/|c (1 + a_z s)| (Sanathanan-Koerner passes) so that the residual is relative, with each of the
    pole and the zero also tried absent; a time constant beyond what the data can see
    (|a| > 1/(``corner_min`` omega_min)) is held at that limit."""
    s = 1j * omega
    Gs = G * s**r
    w = 1.0 / rel_std
    tmax = 1.0 / (corner_min * omega[0])
    best = None
    for use_p in (True, False):
        for use_z in (True, False):
            fixed: dict = {}  # a time constant held at the limit
            for _ in range(3):  # at most: free, then the pole and/or the zero held
                c, az, ap = _solve(Gs, s, w, use_p and "p" not in fixed, use_z and "z" not in fixed, fixed)
                over = {k: v for k, v in (("p", ap), ("z", az)) if abs(v) > tmax * (1 + 1e-9) and k not in fixed}
                if not over:
                    break
                fixed.update({k: np.sign(v) * tmax for k, v in over.items()})
            if c == 0 or max(abs(az), abs(ap)) > tmax * (1 + 1e-6):
                continue
            e = np.log(G) - (np.log(c + 0j) + np.log(1 + az * s) - np.log(1 + ap * s) - r * np.log(s))
            e = e.real + 1j * (np.mod(e.imag + np.pi, 2 * np.pi) - np.pi)
            rms = float(np.sqrt(np.mean(np.abs(w * e) ** 2)))
            if best is None or rms < best[0]:
                best = (rms, c, az, ap, float(np.sqrt(np.mean(np.abs(e) ** 2))))
    if best is None:
        return _Fit(r, np.inf, np.nan, np.nan)
    rms, c, az, ap, misfit = best
    m = np.log(c + 0j) + np.log(1 + az * s[:2]) - np.log(1 + ap * s[:2]) - r * np.log(s[:2])
    slope = float(np.real(m[1] - m[0]) / np.log(omega[1] / omega[0]))
    phase = float(np.degrees(np.angle(c) - r * np.pi / 2))
    return _Fit(r, rms, slope, (phase + 180.0) % 360.0 - 180.0, (float(c), float(az), float(ap)), misfit)


def _solve(Gs, s, w, free_p: bool, free_z: bool, fixed: dict) -> tuple[float, float, float]:
    """(c, a_z, a_p) of G s^r (1 + a_p s) = c (1 + a_z s) by weighted linear least squares, the free ones
    fitted and those in ``fixed`` held."""
    ap_f, az_f = fixed.get("p", 0.0), fixed.get("z", 0.0)
    # unknowns: c, [c a_z], [a_p];  G s^r (1 + ap_f s) = c (1 + az_f s) + [c a_z s] - [a_p G s^r s]
    cols = [-(1 + az_f * s)] + ([-s] if free_z else []) + ([Gs * s] if free_p else [])
    A = np.stack(cols, axis=1)
    rhs = -Gs * (1 + ap_f * s)
    wt = w.copy()
    c = az = ap = 0.0
    for _ in range(3):
        Aw, bw = A * wt[:, None], rhs * wt
        x = np.linalg.lstsq(np.concatenate([Aw.real, Aw.imag]), np.concatenate([bw.real, bw.imag]), rcond=None)[0]
        c = x[0]
        az = (x[1] / c if c != 0 else 0.0) if free_z else az_f
        ap = x[-1] if free_p else ap_f
        wt = w / np.maximum(np.abs(c * (1 + az * s)), 1e-300)
    return c, az, ap


def _decide(fits: list[_Fit], accept: float, with_std: bool) -> tuple[int | None, str]:
    """The count the fits determine (residuals in noise standard deviations ``with_std``, else in units
    of ``NOISE_FLOOR``), or None and why."""
    order = sorted(fits, key=lambda f: f.rms)
    b, nxt = order[0], order[1]
    unit = " noise standard deviations" if with_std else f" x {NOISE_FLOOR:g} (relative)"
    if b.rms > accept:
        return None, (f"no low-order model fits the lowest frequencies within the noise (best: {b.count} pole(s) at "
                      f"z = 1, rms residual {b.rms:.3g}{unit})")
    if nxt.rms < DISTINCT * max(b.rms, 1.0):
        return None, (f"{b.count} and {nxt.count} pole(s) at z = 1 fit comparably (rms residual {b.rms:.3g} and "
                      f"{nxt.rms:.3g}{unit})")
    return b.count, ""


def _channel(frd: FRD, j: int) -> ChannelPoles:
    name = frd.channel_names[j]
    om_all = frd.omega
    reason = ""
    idx = np.zeros(0, int)
    for span in SPANS:
        idx = np.flatnonzero(om_all <= span * om_all[0] * (1 + 1e-12))
        om = om_all[idx]
        if idx.size < MIN_POINTS or om[-1] < MIN_RATIO * om[0]:
            reason = (f"too few low-frequency points to tell ({idx.size} between {hz(frd.freq_hz[0])} and "
                      f"{hz(span * frd.freq_hz[0])} Hz; need {MIN_POINTS} spanning a factor {MIN_RATIO:g})")
            continue
        G = frd.response[:, j, idx]
        if np.any(G == 0):
            return ChannelPoles(name, None, (), (), int(idx.size), "the response is zero at the lowest frequencies")
        # residuals in noise standard deviations (with a std), else in units of NOISE_FLOOR: then the best
        # model's own residual stands for the noise (the contrast decides, ACCEPT_REL bounds the misfit)
        if frd.std is not None:
            rel, accept = np.maximum(frd.std[:, j, idx] / np.abs(G), NOISE_FLOOR), ACCEPT
        else:
            rel, accept = np.full(G.shape, NOISE_FLOOR), ACCEPT_REL / NOISE_FLOOR
        counts, slopes, phases, reasons, plant_fits = [], [], [], [], []
        for i in range(frd.n_plants):
            fits = [_fit_count(om, G[i], rel[i], r) for r in range(MAX_COUNT + 1)]
            plant_fits.append(fits)
            r, why = _decide(fits, accept, frd.std is not None)
            if r:
                # r poles at z = 1 need the slope to persist: one fewer with a corner just below the data
                # (which they cannot see) must not explain them as well
                below = _fit_count(om, G[i], rel[i], r - 1, corner_min=CORNER_BELOW)
                best_rms = min(f.rms for f in fits)
                if below.rms < DISTINCT * max(best_rms, 1.0):
                    r, why = None, (f"{below.count + 1} pole(s) at z = 1, or {below.count} and a corner below "
                                    f"{hz(frd.freq_hz[0])} Hz the data do not reach (rms residual {best_rms:.3g} and "
                                    f"{below.rms:.3g})")
            best = min(fits, key=lambda f: f.rms)
            slopes.append(best.slope)
            phases.append(best.phase_deg)
            counts.append(r)
            reasons.append(f"{frd.plant_names[i]}: {why}" if why else "")
        if all(c is not None for c in counts):
            if len(set(counts)) > 1:
                return ChannelPoles(name, None, tuple(slopes), tuple(phases), int(idx.size),
                                    "the plants disagree: " + ", ".join(f"{p} {c}" for p, c in
                                                                        zip(frd.plant_names, counts)))
            chosen = [fits[counts[0]] for fits in plant_fits]
            return ChannelPoles(name, counts[0], tuple(slopes), tuple(phases), int(idx.size),
                                models=tuple(f.model for f in chosen), misfits=tuple(f.misfit for f in chosen))
        reason = next(r for r in reasons if r)
        if "no low-order model fits" not in reason:
            break  # a span the models fit but cannot tell apart: a shorter span would tell less
    return ChannelPoles(name, None, tuple(slopes) if idx.size >= MIN_POINTS else (),
                        tuple(phases) if idx.size >= MIN_POINTS else (), int(idx.size), reason)


def estimate_poles_at_one(frd: FRD) -> PoleEstimate:
    """Estimate the plant poles at z = 1 of every channel of ``frd`` from its lowest frequencies."""
    return PoleEstimate(tuple(_channel(frd, j) for j in range(frd.n_channels)), float(frd.freq_hz[0]))


def check_declared(declared: int, estimate: PoleEstimate, *, channels=None) -> None:
    """Raise a one-line ``ValidationError`` when the data determine a pole count at z = 1 that differs
    from the ``declared`` one (the spec's ``poles_at_one``)."""
    found = estimate.count(channels)
    if found is not None and found != declared:
        raise ValidationError(
            f"poles_at_one = {declared} is declared, but the data show {found} pole(s) at z = 1 "
            f"({estimate.describe(channels)}): set poles_at_one = {found}"
        )
