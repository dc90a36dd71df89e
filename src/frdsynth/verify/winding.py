"""Closed-loop stability from frequency response data: the winding number of P~ around 0.

With r the plants' poles at z = 1 and Delta = (1 - z^-1)^r, P~ = Delta (Y + sum_j G_j X_j) is analytic on
and outside the unit circle when the plants are stable apart from those poles (multiplying by Delta is the
indentation of the Nyquist contour around z = 1). P~ -> 1 as z -> infinity, so its zeros outside the disc
(the unstable closed-loop poles) are the encirclements of 0 by P~(e^{j omega}), omega from 0 to 2 pi.

The count r used is the data's own (:mod:`.poles`), never the declared one: with too small an r, P~ keeps
poles on the circle, the phase jumps at omega = 0 and an unstable loop can show winding number 0.

What the check needs and says when it lacks it (status ``unverified``):

* the pole count, determined by the data;
* a grid that resolves P~: between neighbouring points its phase may turn by at most ``MAX_STEP_DEG``
  (else an encirclement can hide between them), and the plant data's phase by at most
  ``MAX_DATA_STEP_DEG`` wherever the sampled loop gain |G_j K_j| is above ``LOOP_GAIN_FLOOR`` (below it the
  data are mostly measurement noise) and a resonance between the points could lift it to
  ``LOOP_GAIN_RISK``: two samples whose phases differ by dphi straddle a lightly damped peak at
  cos(dphi / 2) of its height, so max(|G_j K_j|) / cos(dphi / 2) estimates the loop gain between them
  (1 + L cannot encircle 0 between two points where |L| stays below 1);
* below the grid, P~ from the low-frequency expansion of Delta G (``problem.assemble.Evaluator``); above
  the last measured frequency (when it is below Nyquist), the plant is taken as negligible, which the
  check accepts only when the loop gain at the top of the data is below ``LOOP_GAIN_FLOOR``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..formatting import hz, hz_range
from ..frd import FRD
from ..parametrization import Parametrization
from ..maps import Evaluator
from ..spec import HinfConstraint, Spec, Weight
from .checks import Check, CheckKind, CheckStatus
from .poles import PoleEstimate

MAX_STEP_DEG = 60.0
MAX_DATA_STEP_DEG = 30.0
LOOP_GAIN_RISK = 0.5
LOOP_GAIN_FLOOR = 0.1
TOP_POINTS = 200  # points from the last measured frequency up to Nyquist (controller only)
REFINE_DEG = 20.0
REFINE_SPLIT = 16
REFINE_PASSES = 6
REFINE_POINTS_MAX = 2_000_000


RESOLUTION_SHARE = 0.98  # the design's loop-gain bounds keep this share of what the check allows


def resolution_constraints(frd: FRD) -> tuple[HinfConstraint, ...]:
    """Loop-gain bounds that let this check confirm stability on these data: where the data's phase turns
    by more than ``MAX_DATA_STEP_DEG`` between neighbouring points (the plants' worst), an encirclement can
    hide between them unless the loop gain is low there, so at both points of such an interval
    |G_j K_j| <= share * max(``LOOP_GAIN_RISK`` cos(dphi / 2), ``LOOP_GAIN_FLOOR``) (the check's own
    estimate of the loop gain between them, and its floor). One H-infinity constraint on the map L per
    channel that has such intervals (a weight at those measured points only), named with its band."""
    out = []
    f = frd.freq_hz
    for j, ch in enumerate(frd.channel_names):
        G = frd.response[:, j]
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.abs(np.angle(G[:, 1:] / G[:, :-1]))
        step = np.minimum(np.nan_to_num(step, nan=np.pi), np.radians(179.0)).max(axis=0)  # (N - 1,)
        coarse = step > np.radians(MAX_DATA_STEP_DEG)
        if not coarse.any():
            continue
        allowed = RESOLUTION_SHARE * np.maximum(LOOP_GAIN_RISK * np.cos(step / 2), LOOP_GAIN_FLOOR)
        bound = np.full(f.size, np.inf)
        ks = np.flatnonzero(coarse)
        np.minimum.at(bound, ks, allowed[ks])
        np.minimum.at(bound, ks + 1, allowed[ks])
        pts = np.flatnonzero(np.isfinite(bound))
        runs = np.split(pts, np.flatnonzero(np.diff(pts) > 1) + 1)
        band = ", ".join(hz_range(f[r[0]], f[r[-1]], 4) for r in runs[:4]) + (", ..." if len(runs) > 4 else "") + " Hz"
        out.append(HinfConstraint("L", Weight.points(frd.omega[pts], 1.0 / bound[pts]), channel=ch,
                                  name=f"loop gain |G K| of {ch} where the data cannot resolve the phase ({band})"))
    return tuple(out)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def winding_numbers(P: np.ndarray, *, p_dc: np.ndarray | None = None, at_nyquist: bool = True) -> np.ndarray:
    """Encirclements of 0 by P(e^{j omega}) over the whole circle, per row of P (l, N) on (0, pi/Ts].

    P has real coefficients, so the full-circle winding is the phase change from omega = 0 to pi over pi;
    both ends are real. ``p_dc`` (l,): the real value at omega = 0 (the phase from there to the first grid
    point is taken the short way); without it, and at the top end when the grid stops short of Nyquist,
    the phase is closed to the nearest real direction. Integers mean a consistent count.
    """
    phase = np.unwrap(np.angle(P), axis=-1)
    total = phase[:, -1] - phase[:, 0]
    start = phase[:, 0]
    if p_dc is not None:
        target = np.where(np.asarray(p_dc) >= 0, 0.0, np.pi)
        total = total + _wrap(start - target)
    else:
        total = total + _wrap(start - np.round(start / np.pi) * np.pi)
    if not at_nyquist:
        end = phase[:, -1]
        total = total + (np.round(end / np.pi) * np.pi - end)
    return total / np.pi


def _max_step_deg(H: np.ndarray) -> tuple[float, int]:
    """Largest phase change between neighbouring points over the rows of H (l, N), and where (index)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.abs(np.angle(H[:, 1:] / H[:, :-1]))
    step = np.nan_to_num(step, nan=np.pi)
    k = int(np.argmax(step.max(axis=0))) if step.size else 0
    return (float(np.degrees(step.max())) if step.size else 0.0), k


def _refined(theta: np.ndarray, param: Parametrization, dd: Evaluator, actuators: tuple[int, ...]):
    """P~ on the grid (l, N'), with sub-points inserted where it turns by more than ``REFINE_DEG`` between
    neighbours (up to ``REFINE_PASSES`` rounds): there the controller is evaluated exactly and Delta G
    interpolated linearly between the two measured points (the data check makes sure the plant itself is
    resolved there), so that the controller's own fast dynamics (a pole or zero near the circle) no longer
    look like an unresolved grid. Returns P~ and the number of sub-points inserted."""
    om_m = dd.frd.omega
    den, num = param.polynomials(theta)
    Gt = dd.Gt[:, list(actuators)]  # (l, A, N)

    def P_at(om):
        zi = np.exp(-1j * om * dd.frd.Ts)
        P = np.broadcast_to((1 - zi) ** dd.spec.poles_at_one * np.polyval(den[::-1], zi), (dd.l, om.size)).copy()
        for a, j in enumerate(actuators):
            g = np.stack([np.interp(om, om_m, Gt[i, a].real) + 1j * np.interp(om, om_m, Gt[i, a].imag)
                          for i in range(dd.l)])
            P += g * np.polyval(num[j][::-1], zi)[None]
        return P

    om = om_m.copy()
    P = dd.P_at(theta, actuators)
    for _ in range(REFINE_PASSES):
        step = np.max(np.abs(np.angle(P[:, 1:] / P[:, :-1])), axis=0)
        where = np.flatnonzero(step > np.radians(REFINE_DEG))
        if where.size == 0 or om.size > REFINE_POINTS_MAX:
            break
        n = np.minimum(REFINE_SPLIT, np.ceil(np.degrees(step[where]) / 5.0)).astype(int)
        new = np.concatenate([om[k] + np.arange(1, m) / m * (om[k + 1] - om[k]) for k, m in zip(where, n)])
        om_all = np.concatenate([om, new])
        order = np.argsort(om_all, kind="stable")
        om = om_all[order]
        P = np.concatenate([P, P_at(new)], axis=1)[:, order]
    return P, int(om.size - om_m.size)


def _check(names: tuple[str, ...], status: CheckStatus, detail: str, evidence: dict) -> Check:
    return Check(f"stability [{'+'.join(names)}] (winding number)", status, detail, evidence,
                 kind=CheckKind.STABILITY_WINDING, actuators=names)


def stability_check(theta: np.ndarray, spec: Spec, param: Parametrization, frd: FRD, actuators: tuple[int, ...],
                    poles: PoleEstimate) -> Check:
    """The winding-number check of the loop with the channels ``actuators`` (indices) acting."""
    names = tuple(frd.channel_names[j] for j in actuators)
    r = poles.count(names)
    ev = {"points": int(frd.omega.size), "declared_poles_at_one": int(spec.poles_at_one), "pole_count_used": r}
    if r is None:
        return _check(names, CheckStatus.UNVERIFIED,
                      f"the data cannot tell the number of poles at z = 1 ({poles.reason(names)}); without it the "
                      "winding number proves nothing", ev)
    ev_spec = replace(spec, objective=(), h2=(), poles_at_one=r)
    dd = Evaluator(frd, ev_spec, param, {})
    P_grid, n_refined = _refined(theta, param, dd, actuators)
    parts = [dd.P_low_at(theta, actuators), P_grid]
    nyq = np.pi / frd.Ts
    at_nyq = abs(frd.omega[-1] - nyq) < 1e-9 * nyq
    K = param.controller(theta).freq_response(frd.omega)
    GK = np.abs(frd.response[:, list(actuators)] * K[None, list(actuators)])  # (l, A, N)
    reasons = []
    if not at_nyq:
        top = float(GK[..., -min(5, frd.omega.size):].max())
        ev["loop_gain_at_top"] = top
        if top >= LOOP_GAIN_FLOOR:
            reasons.append(f"the loop gain is {20 * np.log10(top):.1f} dB at the top of the data "
                           f"({hz(frd.freq_hz[-1], 4)} Hz) and nothing is known above it up to Nyquist")
        om_top = np.linspace(frd.omega[-1], nyq, TOP_POINTS + 1)[1:]
        zi = np.exp(-1j * om_top * frd.Ts)
        den, _ = param.polynomials(theta)
        P_top = ((1 - zi) ** r * np.polyval(den[::-1], zi))[None]
        parts.append(np.broadcast_to(P_top, (frd.n_plants, om_top.size)))
    P = np.concatenate(parts, axis=1)
    P0, Pt = dd.P_dc_affine(actuators)
    w = winding_numbers(P, p_dc=P0 + Pt @ theta, at_nyquist=True)
    step, k = _max_step_deg(P)
    with np.errstate(divide="ignore", invalid="ignore"):
        dstep = np.abs(np.angle(frd.response[:, list(actuators), 1:] / frd.response[:, list(actuators), :-1]))
    dstep = np.minimum(np.nan_to_num(dstep, nan=np.pi), np.radians(179.0))
    gk_pair = np.maximum(GK[..., 1:], GK[..., :-1])
    relevant = (gk_pair >= LOOP_GAIN_FLOOR) & (gk_pair / np.cos(dstep / 2) >= LOOP_GAIN_RISK)
    dmax = float(np.degrees(np.max(np.where(relevant, dstep, 0.0)))) if dstep.size else 0.0
    ev.update(winding_numbers=[float(x) for x in w], extrapolated_below=int(dd.low_omega.size),
              max_phase_step_deg=step, max_data_phase_step_deg=dmax, points_inserted=n_refined)
    pmin = float(np.min(np.abs(P) / np.max(np.abs(P), axis=1, keepdims=True)))
    base = (f"P~ = (1 - z^-1)^{r} (Y + G X) with {r} pole(s) at z = 1 from the data (declared {spec.poles_at_one}); "
            f"winding numbers [{', '.join(f'{v:g}' for v in np.round(w, 2) + 0.0)}] on {frd.omega.size} points and "
            f"{dd.low_omega.size} extrapolated below {hz(frd.freq_hz[0])} Hz")  # + 0.0: -0.0 prints as 0
    if np.any(np.abs(np.round(w)) >= 1) and np.all(np.abs(w - np.round(w)) < 0.1):
        return _check(names, CheckStatus.FAILED, base + ": an unstable closed loop", ev)
    if dd.rho is not None:
        # with disks of uncertainty: no response within them may move P~ through 0 (REAL-DATA section 2),
        # else some plant the data allow has another winding number
        rm = dd.robust_margin(theta, actuators)
        i, k = np.unravel_index(np.argmin(rm), rm.shape)
        ev.update(uncertainty_sigma=dd.k_sigma, robust_margin=float(rm[i, k]))
        base += f"; for every response within {dd.k_sigma:g} std of the data"
        if rm[i, k] <= 0:
            return _check(names, CheckStatus.FAILED,
                          base + f": a response within the disks at {hz(frd.freq_hz[k])} Hz ({frd.plant_names[i]}) "
                          "moves P~ through 0, so the loop is not stable for every plant the data allow", ev)
    if step > MAX_STEP_DEG:
        reasons.append(f"P~ turns by {step:.0f} deg between neighbouring points (at point {k + 1}): an "
                       "encirclement can hide there")
    if dmax > MAX_DATA_STEP_DEG:
        reasons.append(f"the data's phase turns by {dmax:.0f} deg between neighbouring points where the loop gain "
                       f"between them may reach {20 * np.log10(LOOP_GAIN_RISK):.0f} dB or more: measure more "
                       "densely there")
    if np.any(np.abs(w - np.round(w)) >= 0.1):
        reasons.append("the winding numbers are not whole numbers")
    if pmin <= 1e-9:
        reasons.append("P~ comes within rounding of 0 on the grid")
    if reasons:
        return _check(names, CheckStatus.UNVERIFIED, base + "; but " + "; ".join(reasons), ev)
    return _check(names, CheckStatus.PASSED, base, ev)
