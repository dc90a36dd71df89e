"""The H-infinity bounds on a verification grid, with the evidence that makes a pass mean something.

A bound ||W M||_inf < 1 is checked at every verification point. It is

* ``failed`` when |W M| >= 1 at some point;
* ``unverified`` when the verification grid holds fewer than ``MIN_INDEPENDENT`` times as many points the
  design did not use as design points (re-checking the design's own points proves nothing), or when the
  grid is too coarse for the map: between neighbouring points the peak of a resonance may exceed the
  sampled values. Near a lightly damped peak, two samples whose phases differ by dphi straddle it at
  |H| cos(dphi / 2) of its height (H ~ 1/(1 + j x)), so max(|W M|_k, |W M|_k+1) / cos(dphi_k / 2) estimates
  the largest value between points k and k+1; and a smooth maximum sampled coarsely rises above its
  samples by what the parabola through the three points around it says (:func:`parabola_peaks`); a grid
  whose estimate reaches 1 cannot confirm the bound. The weight is known between the points: where |W|
  rises above the geometric interpolation of its two samples (a breakpoint of a bound in dB between two
  coarse points, a weight's peak), the estimate grows by that ratio (:func:`weight_rise`);
* ``passed`` otherwise.

With a plant model (the benchmark), intervals whose estimate reaches 1 are refined on the model
(:func:`refine_on_model`) until the grid resolves them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..formatting import hz, hz_band
from ..frd import FRD
from ..maps import Evaluator
from .checks import Check, CheckKind, CheckStatus

MIN_INDEPENDENT = 2.0
LEVEL_FLOOR = 0.1  # intervals whose samples are below this cannot hide a peak above 1 unless unresolved
MAX_STEP_RAD = np.radians(179.0)
REFINE_PASSES = 5


def independent_points(omega: np.ndarray, design_omega: np.ndarray | None) -> int:
    """How many of ``omega`` (rad/s) are not design frequencies (to 1e-9 relative)."""
    if design_omega is None or design_omega.size == 0:
        return int(omega.size)
    d = np.sort(np.asarray(design_omega, dtype=float))
    i = np.clip(np.searchsorted(d, omega), 1, d.size - 1) if d.size > 1 else np.zeros(omega.size, int)
    near = np.minimum(np.abs(omega - d[i]), np.abs(omega - d[np.maximum(i - 1, 0)]))
    return int(np.sum(near > 1e-9 * omega))


def parabola_peaks(level: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """(l, N) the peak of the parabola (in omega) through the three points around each sampled local
    maximum of ``level`` (the level itself elsewhere): a smooth maximum between coarse points rises above
    both of its samples even where the phase hardly turns."""
    out = level.copy()
    if level.shape[1] < 3:
        return out
    x0, x1, x2 = omega[:-2], omega[1:-1], omega[2:]
    y0, y1, y2 = level[:, :-2], level[:, 1:-1], level[:, 2:]
    peak = (y1 >= y0) & (y1 >= y2) & (y1 >= LEVEL_FLOOR)
    # Lagrange parabola through the three points: a x^2 + b x + c
    d0, d1, d2 = (x0 - x1) * (x0 - x2), (x1 - x0) * (x1 - x2), (x2 - x0) * (x2 - x1)
    a = y0 / d0 + y1 / d1 + y2 / d2
    b = -(y0 * (x1 + x2) / d0 + y1 * (x0 + x2) / d1 + y2 * (x0 + x1) / d2)
    with np.errstate(divide="ignore", invalid="ignore"):
        xm = -b / (2 * a)
        c = y1 - a * x1 * x1 - b * x1
        top = a * xm * xm + b * xm + c
    ok = peak & (a < 0) & (xm > x0) & (xm < x2) & np.isfinite(top)
    out[:, 1:-1] = np.where(ok, np.maximum(top, y1), y1)
    return out


WEIGHT_SUBPOINTS = 16  # weight evaluations inside each interval (besides the breakpoints of a bound in dB)


def weight_rise(weight, omega: np.ndarray) -> np.ndarray:
    """(N-1,) per interval between neighbouring points of ``omega`` (rad/s), the largest ratio (>= 1) of
    |W| inside it to the geometric interpolation (linear in omega) of its values at the two ends: how much
    more than its samples the weight asks between them. 1 for a weight known at the points only
    (sampled, or a bound at measured points)."""
    if weight.kind in ("frd", "points", "constant") or omega.size < 2:
        return np.ones(max(omega.size - 1, 0))
    a, b = omega[:-1], omega[1:]
    t = np.arange(1, WEIGHT_SUBPOINTS + 1) / (WEIGHT_SUBPOINTS + 1)
    sub = a[:, None] + t[None, :] * (b - a)[:, None]  # (N-1, S)
    T = np.broadcast_to(t, sub.shape)
    if weight.kind == "pwl_db":  # the breakpoints inside an interval, where the dB line bends
        brk = 2 * np.pi * np.asarray(weight.data[0], dtype=float)
        k = np.searchsorted(omega, brk, side="right") - 1
        ok = (k >= 0) & (k < omega.size - 1) & (brk > omega[np.clip(k, 0, omega.size - 1)])
        sub = np.concatenate([sub.ravel(), brk[ok]])
        T = np.concatenate([T.ravel(), (brk[ok] - a[k[ok]]) / (b[k[ok]] - a[k[ok]])])
        idx = np.concatenate([np.repeat(np.arange(a.size), t.size), k[ok]])
    else:
        sub, T, idx = sub.ravel(), T.ravel(), np.repeat(np.arange(a.size), t.size)
    ends = np.log(np.maximum(weight.magnitude(omega), 1e-300))
    chord = ends[idx] + T * (ends[idx + 1] - ends[idx])
    ratio = np.exp(np.log(np.maximum(weight.magnitude(sub), 1e-300)) - chord)
    out = np.ones(a.size)
    np.maximum.at(out, idx, ratio)
    return out


def _interval_estimates(level: np.ndarray, M: np.ndarray, omega: np.ndarray, weight=None,
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per interval between neighbouring points: the estimated largest |W M| (l, N-1), M's phase step,
    whether the estimate is the parabola's, and the weight's rise (N-1,). The larger of the resonance estimate
    max(|W M|_k, |W M|_k+1) / cos(dphi / 2) (module docstring) and the peak of a smooth maximum
    (:func:`parabola_peaks`) at either end, times the weight's rise inside the interval
    (:func:`weight_rise`, when ``weight`` is given)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.abs(np.angle(M[:, 1:] / M[:, :-1]))
    step = np.minimum(np.nan_to_num(step, nan=np.pi), MAX_STEP_RAD)
    top = np.maximum(level[:, 1:], level[:, :-1])
    est = np.where(top >= LEVEL_FLOOR, top / np.cos(step / 2), top)
    par = parabola_peaks(level, omega)
    smooth = np.maximum(par[:, 1:], par[:, :-1])
    rise = np.ones(omega.size - 1) if weight is None else weight_rise(weight, omega)
    return np.maximum(est, smooth) * rise[None, :], step, smooth > est, rise


@dataclass(frozen=True)
class BetweenPoints:
    """The largest estimated |W M| between neighbouring points (``level``), in the interval ``index``, the
    phase step of M there (deg), and how it was estimated (``source``): "phase step" (the resonance
    estimate), "parabola" (through the three points around a sampled maximum), or "points" (a bound at
    measured points only: nothing between them)."""

    level: float
    step_deg: float
    index: int
    source: str = "phase step"
    weight_rise: float = 1.0

    def words(self) -> str:
        """How the estimate was made, for a check's detail."""
        if self.source == "points":
            return "the points alone: a bound at measured points only"
        words = ("the parabola through the three points around a sampled maximum" if self.source == "parabola"
                 else f"the phase steps (M turns by {self.step_deg:.0f} deg there)")
        if self.weight_rise > 1.0 + 1e-6:
            words += f" and the weight's rise between the points (x{self.weight_rise:.4g})"
        return words


def between_points(level: np.ndarray, M: np.ndarray, omega: np.ndarray, weight=None) -> BetweenPoints:
    """The largest estimated |W M| between neighbouring points (:class:`BetweenPoints`) over the rows of
    ``level`` = |W M| and ``M`` (l, N) on ``omega`` (rad/s), ``weight`` W (its rise between the points)."""
    if level.shape[1] < 2:
        return BetweenPoints(float(level.max(initial=0.0)), 0.0, 0)
    est, step, par, rise = _interval_estimates(level, M, omega, weight)
    flat = int(np.argmax(est))
    i, k = np.unravel_index(flat, est.shape)
    return BetweenPoints(float(est[i, k]), float(np.degrees(step[i, k])), int(k),
                         "parabola" if par[i, k] else "phase step", float(rise[k]))


def refine_on_model(theta: np.ndarray, ev: Evaluator, oracle: Callable[[np.ndarray], FRD], *,
                    passes: int = REFINE_PASSES, split: int = 16) -> Evaluator:
    """With a plant model, the grid need not stay coarse: insert ``split`` - 1 model points into every
    interval whose estimate reaches 1 (while the samples stay below it), up to ``passes`` times, and
    return the evaluator on the refined grid. Measured data cannot do this."""
    for _ in range(passes):
        new = []
        om = ev.frd.omega
        for c, level in zip(ev.spec.hinf, ev.hinf_values(theta)):
            M = ev.map_at(theta, c.map, c.channel, c.actuators)
            if level.max() >= 1.0 or level.shape[1] < 2:
                continue
            est = _interval_estimates(level, M, om, c.weight)[0]
            ks = np.flatnonzero(est.max(axis=0) >= 1.0)
            new.extend(om[k] + np.arange(1, split) / split * (om[k + 1] - om[k]) for k in ks)
        if not new:
            break
        new = np.setdiff1d(np.concatenate(new), om)
        ev = Evaluator(ev.frd.merged(oracle(new)), ev.spec, ev.param, {})  # (its performance outputs too)
    return ev


def no_information(frd: FRD) -> dict:
    """The points whose std exceeds |G| (the measurement says nothing there beyond the disk), counted, and
    the band they span (for the evidence)."""
    if frd.std is None:
        return {}
    bad = np.any(frd.std > np.abs(frd.response), axis=(0, 1))
    if not bad.any():
        return {"points_without_information": 0}
    f = frd.freq_hz[bad]
    return {"points_without_information": int(bad.sum()), "band_without_information_hz": hz_band(f.min(), f.max())}


def _level(x: float) -> str:
    """A level with enough digits to tell it from 1 (0.99996 is not "1.0000")."""
    return f"{x:.4f}" if abs(x - 1.0) >= 1e-4 else f"{x:.6f}"


def bound_checks(theta: np.ndarray, ev: Evaluator, design_omega: np.ndarray | None, *,
                 model: bool = False, below=None) -> list[Check]:
    """One check per H-infinity constraint of ``ev.spec`` on the grid of ``ev`` (module docstring).
    ``model``: the grid comes from a plant model (said in the detail); ``below``: a
    :class:`frdsynth.verify.below.BelowData` that amends each check by its bound below the data."""
    frd: FRD = ev.frd
    omega, f = frd.omega, frd.freq_hz
    n_design = 0 if design_omega is None else int(np.asarray(design_omega).size)
    n_ind = independent_points(omega, design_omega)
    source = "model" if model else "measured"
    robust = ""
    extra: dict = {}
    if ev.rho is not None:
        robust = f" for every response within {ev.k_sigma:g} std of the data"
        extra = {"uncertainty_sigma": ev.k_sigma, **no_information(frd)}
    out = []
    for c, level in zip(ev.spec.hinf, ev.hinf_values(theta)):
        M = ev.map_at(theta, c.map, c.channel, c.actuators)
        i, k = np.unravel_index(np.argmax(level), level.shape)
        worst = float(level[i, k])
        # a bound given at measured points only (Weight.points) says nothing between them
        bp = (BetweenPoints(worst, 0.0, 0, "points") if c.weight.kind == "points"
              else between_points(level, M, omega, c.weight))
        est, kb = bp.level, bp.index
        evidence = {"points": int(omega.size), "independent_points": n_ind, "design_points": n_design,
                    "grid": source, "max_level": worst, "max_level_hz": float(f[k]),
                    "max_level_between_points_estimate": est, "phase_step_deg_there": bp.step_deg,
                    "between_points_estimate_from": bp.source, **extra}
        detail = (f"max |W M|{robust} = {_level(worst)} at {hz(f[k])} Hz ({frd.plant_names[i]}) on {omega.size} "
                  f"{source} points, {n_ind} of them not design points ({n_design} design points)")
        if extra.get("points_without_information"):
            detail += (f"; {extra['points_without_information']} points ({extra['band_without_information_hz']}) "
                       "carry a std above |G|: no information there beyond the disks")
        if worst >= 1.0:
            status = CheckStatus.FAILED
        elif n_ind < MIN_INDEPENDENT * max(n_design, 1):
            status = CheckStatus.UNVERIFIED
            detail += (f"; fewer than {MIN_INDEPENDENT:g}x as many independent points as design points: "
                       "the design's own points prove nothing")
        elif est >= 1.0:
            status = CheckStatus.UNVERIFIED
            detail += (f"; the grid is too coarse near {hz_band(f[kb], f[kb + 1])}: a peak between the points there "
                       f"may reach {_level(est)} (estimated from {bp.words()})")
        else:
            status = CheckStatus.PASSED
            detail += f"; between points at most {_level(est)} (estimated from {bp.words()})"
        check = Check(c.name, status, detail, evidence, kind=CheckKind.HINF, constraint=c.name,
                      actuators=tuple(c.actuators) if c.actuators else None)
        out.append(check if below is None else below.judge(check, theta))
    return out
