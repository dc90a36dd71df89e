"""The H-infinity bounds on a verification grid, with the evidence that makes a pass mean something.

A bound ||W M||_inf < 1 is checked at every verification point. It is

* ``failed`` when |W M| >= 1 at some point;
* ``unverified`` when the verification grid holds fewer than ``MIN_INDEPENDENT`` times as many points the
  design did not use as design points (re-checking the design's own points proves nothing), or when the
  grid is too coarse for the map: between neighbouring points the peak of a resonance may exceed the
  sampled values. Near a lightly damped peak, two samples whose phases differ by dphi straddle it at
  |H| cos(dphi / 2) of its height (H ~ 1/(1 + j x)), so max(|W M|_k, |W M|_k+1) / cos(dphi_k / 2) estimates
  the largest value between points k and k+1; a grid whose estimate reaches 1 cannot confirm the bound;
* ``passed`` otherwise.

With a plant model (the benchmark), intervals whose estimate reaches 1 are refined on the model
(:func:`refine_on_model`) until the grid resolves them.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..frd import FRD
from ..maps import Evaluator
from .checks import Check, CheckStatus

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


def _interval_estimates(level: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per interval between neighbouring points: the estimated largest |W M| (l, N-1) and M's phase step."""
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.abs(np.angle(M[:, 1:] / M[:, :-1]))
    step = np.minimum(np.nan_to_num(step, nan=np.pi), MAX_STEP_RAD)
    top = np.maximum(level[:, 1:], level[:, :-1])
    return np.where(top >= LEVEL_FLOOR, top / np.cos(step / 2), top), step


def between_points(level: np.ndarray, M: np.ndarray) -> tuple[float, float, int]:
    """(largest estimated |W M| between neighbouring points, the largest phase step of M there in deg,
    the interval's index) over the rows of ``level`` = |W M| and ``M`` (l, N)."""
    if level.shape[1] < 2:
        return float(level.max(initial=0.0)), 0.0, 0
    est, step = _interval_estimates(level, M)
    flat = int(np.argmax(est))
    i, k = np.unravel_index(flat, est.shape)
    return float(est[i, k]), float(np.degrees(step[i, k])), int(k)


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
            est, _ = _interval_estimates(level, M)
            ks = np.flatnonzero(est.max(axis=0) >= 1.0)
            new.extend(om[k] + np.arange(1, split) / split * (om[k + 1] - om[k]) for k in ks)
        if not new:
            break
        new = np.setdiff1d(np.concatenate(new), om)
        add = oracle(new)
        omega = np.concatenate([om, add.omega])
        order = np.argsort(omega)
        resp = np.concatenate([ev.frd.response, add.response], axis=2)[:, :, order]
        frd = FRD(omega[order], resp, ev.frd.Ts, ev.frd.plant_names, ev.frd.channel_names)
        ev = Evaluator(frd, ev.spec, ev.param, {})
    return ev


def _level(x: float) -> str:
    """A level with enough digits to tell it from 1 (0.99996 is not "1.0000")."""
    return f"{x:.4f}" if abs(x - 1.0) >= 1e-4 else f"{x:.6f}"


def bound_checks(theta: np.ndarray, ev: Evaluator, design_omega: np.ndarray | None, *,
                 model: bool = False) -> list[Check]:
    """One check per H-infinity constraint of ``ev.spec`` on the grid of ``ev`` (module docstring).
    ``model``: the grid comes from a plant model (said in the detail)."""
    frd: FRD = ev.frd
    omega, f = frd.omega, frd.freq_hz
    n_design = 0 if design_omega is None else int(np.asarray(design_omega).size)
    n_ind = independent_points(omega, design_omega)
    source = "model" if model else "measured"
    out = []
    for c, level in zip(ev.spec.hinf, ev.hinf_values(theta)):
        M = ev.map_at(theta, c.map, c.channel, c.actuators)
        i, k = np.unravel_index(np.argmax(level), level.shape)
        worst = float(level[i, k])
        est, step, kb = between_points(level, M)
        evidence = {"points": int(omega.size), "independent_points": n_ind, "design_points": n_design,
                    "grid": source, "max_level": worst, "max_level_hz": float(f[k]),
                    "max_level_between_points_estimate": est, "phase_step_deg_there": step}
        detail = (f"max |W M| = {_level(worst)} at {f[k]:.0f} Hz ({frd.plant_names[i]}) on {omega.size} {source} points, "
                  f"{n_ind} of them not design points ({n_design} design points)")
        if worst >= 1.0:
            status = CheckStatus.FAILED
        elif n_ind < MIN_INDEPENDENT * max(n_design, 1):
            status = CheckStatus.UNVERIFIED
            detail += (f"; fewer than {MIN_INDEPENDENT:g}x as many independent points as design points: "
                       "the design's own points prove nothing")
        elif est >= 1.0:
            status = CheckStatus.UNVERIFIED
            detail += (f"; the grid is too coarse near {f[kb]:.0f}-{f[kb + 1]:.0f} Hz: M turns by {step:.0f} deg "
                       f"between neighbouring points, a peak there may reach {est:.3g}")
        else:
            status = CheckStatus.PASSED
            detail += f"; between points at most {_level(est)} (estimated from the phase steps)"
        out.append(Check(c.name, status, detail, evidence))
    return out
