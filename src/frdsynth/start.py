"""Starting controllers for the synthesis: a given one, or a low-order lead found from the data.

The paper's K_0 comes from the plain form of the H-infinity constraints (Pc = 1), which is conservative:
with a double integrator it often has no solution at low order although simple controllers meet the
bounds easily. Any stabilising controller can start the phase-aligned iterations instead (METHOD section 3:
Re(P~ conj Pc) > 0 keeps the winding number of Pc). This module provides such a start:

* :func:`theta_of` puts a given controller (of order at most the design order) into the design's
  parametrisation (common denominator, fixed factors, zero padding);
* :func:`lead_start` searches a family of textbook loop shapes on the data: for a loop with r_eff poles at
  z = 1 (the plants' r plus fixed integrators of the controller), r_eff - 1 lead stages
  k ((1 + s/(w_c/a)) / (1 + s/(a w_c)))^m with an optional roll-off pole at b w_c (r_eff = 1: a gain with
  roll-off; r_eff = 0: a small gain), discretised by Tustin prewarped at the crossover w_c, with k putting
  the median loop gain over the plants at 1 at w_c. The crossover runs over the data's grid (from 4 times
  its lowest frequency to a quarter of its highest). A candidate must stabilise every plant and actuator
  subset of the spec (winding number of P~ on the data with the data's pole count); of those that meet
  every H-infinity bound the one with the highest crossover is kept (the best start for disturbance
  rejection), else the one with the smallest worst level max_g ||W M||_g.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .controller import Controller
from .errors import InfeasibleError, ValidationError
from .frd import FRD
from .parametrization import Parametrization
from .maps import Evaluator
from .spec import Spec
from .verify.winding import winding_numbers

LEAD_RATIOS = (2.0, 3.0, 4.0, 6.0)
ROLL_OFF = (4.0, 10.0, None)
CROSSOVERS = 40
SMALL_GAINS = (0.1, 0.3, 0.5, 0.8)


@dataclass(frozen=True)
class Start:
    """A starting controller in the design parametrisation: ``theta``, its H-infinity ``levels`` (one per
    constraint, ||W M|| on the design grid) and a description."""

    theta: np.ndarray
    levels: tuple[float, ...]
    description: str


def theta_of(controller: Controller, param: Parametrization) -> np.ndarray:
    """theta of ``controller`` in ``param`` (same channels and Ts; order at most ``param.order``; the fixed
    factors of ``param`` must divide its polynomials)."""
    if abs(controller.Ts - param.Ts) > 1e-9 * param.Ts:
        raise ValidationError(f"the initial controller's Ts {controller.Ts:g} s differs from the design's {param.Ts:g} s")
    if set(controller.channel_names) != set(param.channel_names):
        raise ValidationError(f"the initial controller's channels {list(controller.channel_names)} differ from the "
                              f"design's {list(param.channel_names)}")
    paths = [controller.paths[controller.channel_names.index(c)] for c in param.channel_names]
    if controller.den is not None and controller.num is not None:
        order = [controller.channel_names.index(c) for c in param.channel_names]
        den, num = controller.den, controller.num[order]
    else:
        # common denominator of the paths: den = prod den_j, num_j = num_j prod_{i != j} den_i
        den = np.ones(1)
        for p in paths:
            den = np.convolve(den, p.den)
        num = []
        for j, p in enumerate(paths):
            nj = p.num
            for i, q in enumerate(paths):
                if i != j:
                    nj = np.convolve(nj, q.den)
            num.append(nj)
        width = max(den.size, max(n.size for n in num))
        den = np.pad(den, (0, width - den.size))
        num = np.array([np.pad(n, (0, width - n.size)) for n in num])
    den = np.trim_zeros(np.asarray(den, float), "b")
    q = max(den.size - 1, max(np.flatnonzero(np.abs(n) > 0).max(initial=0) for n in num))
    if q > param.order:
        raise ValidationError(f"the initial controller has order {q}, above the design order {param.order}: "
                              "raise --order or give a lower-order controller")
    num = np.asarray(num, float)[:, : q + 1]
    try:
        theta = param.theta_from_polynomials(den, num)
    except ValidationError as exc:
        raise ValidationError(f"the initial controller does not fit the design's fixed factors: {exc}") from None
    d2, n2 = param.polynomials(theta)
    ref = np.max(np.abs(np.concatenate([den, num.ravel()])))
    if (np.max(np.abs(np.pad(den, (0, d2.size - den.size)) - d2)) > 1e-8 * ref
            or np.max(np.abs(np.pad(num, ((0, 0), (0, n2.shape[1] - num.shape[1]))) - n2)) > 1e-8 * ref):
        raise ValidationError("the initial controller does not contain the design's fixed factors")
    return theta


def _first_order(c: float, w: float) -> np.ndarray:
    """(1 + s/w) under Tustin s = c (1 - z^-1)/(1 + z^-1), times (1 + z^-1): coefficients in z^-1."""
    return np.array([1 + c / w, 1 - c / w])


def _shape(r_eff: int, wc: float, a: float, b: float | None, Ts: float, max_order: int):
    """(den, num) in z^-1 of the lead/roll-off shape with unit gain, or None when it exceeds ``max_order``."""
    c = wc / np.tan(wc * Ts / 2)
    den, num = np.ones(1), np.ones(1)
    for _ in range(max(r_eff - 1, 0)):
        num = np.convolve(num, _first_order(c, wc / a))
        den = np.convolve(den, _first_order(c, wc * a))
    if b is not None:
        num = np.convolve(num, [1.0, 1.0])
        den = np.convolve(den, _first_order(c, wc * b))
    if den.size - 1 > max_order:
        return None
    return den / den[0], num / den[0]


class StartCheck:
    """Levels and stability (winding number of P~ on the grid, with the given pole counts per actuator
    subset) of candidate starting controllers on a design grid."""

    def __init__(self, frd: FRD, spec: Spec, param: Parametrization, poles_count: dict):
        self.frd, self.param = frd, param
        self.ev = Evaluator(frd, replace(spec, objective=(), h2=()), param, {})
        self.subsets = self.ev.hinf_subsets()
        self.evs = {}
        for A in self.subsets:
            self.evs[A] = Evaluator(frd, replace(spec, objective=(), h2=(), poles_at_one=poles_count[A]), param, {})
        nyq = np.pi / frd.Ts
        self.at_nyq = abs(frd.omega[-1] - nyq) < 1e-9 * nyq

    def stable(self, theta: np.ndarray) -> bool:
        for A in self.subsets:
            ev = self.evs[A]
            P = np.concatenate([ev.P_low_at(theta, A), ev.P_at(theta, A)], axis=1)
            if np.min(np.abs(P)) <= 1e-12 * np.max(np.abs(P)):
                return False
            P0, Pt = ev.P_dc_affine(A)
            w = winding_numbers(P, p_dc=P0 + Pt @ theta, at_nyquist=self.at_nyq)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.abs(np.angle(P[:, 1:] / P[:, :-1]))
            if np.any(np.abs(w) >= 0.5) or np.nanmax(step) > np.radians(90):
                return False
        return True

    def levels(self, theta: np.ndarray) -> tuple[float, ...]:
        return tuple(float(M.max()) for M in self.ev.hinf_values(theta))


def lead_start(frd: FRD, spec: Spec, param: Parametrization, poles_count: dict) -> Start:
    """The best stabilising lead/roll-off start on the data (module docstring).

    ``poles_count``: the loop's poles at z = 1 per actuator subset (tuple of channel indices) of the spec.
    Raises ``InfeasibleError`` when no candidate stabilises every plant and subset.
    """
    cand = StartCheck(frd, spec, param, poles_count)
    common = set(range(frd.n_channels))
    for A in cand.subsets:
        common &= set(A)
    if not common:
        raise InfeasibleError("no actuator acts in every loop of the specification, so no single-channel start exists; "
                              "give one with --initial")
    fixed_int = int(np.sum(np.abs(np.roots(param.fixed_den) - 1) < 1e-9)) if param.fixed_den.size > 1 else 0
    om = frd.omega
    inside = np.flatnonzero((om >= 4 * om[0]) & (om <= om[-1] / 4))
    if inside.size == 0:
        inside = np.arange(om.size)
    picks = np.unique(inside[np.linspace(0, inside.size - 1, min(CROSSOVERS, inside.size)).round().astype(int)])
    zi = np.exp(-1j * om * frd.Ts)
    fd = np.polyval(param.fixed_den[::-1], zi)
    best: Start | None = None
    best_key = None
    eps = spec.margin
    for j in sorted(common, key=lambda j: -max(poles_count[A] for A in cand.subsets)):
        ch = frd.channel_names[j]
        fn = param.fixed_num.get(ch, np.ones(1))
        Gj = frd.response[:, j]
        r_eff = max(poles_count[A] for A in cand.subsets) + fixed_int
        room = param.order - (param.fixed_den.size - 1)
        room_x = param.order - (fn.size - 1)
        shapes = []
        if r_eff == 0:
            shapes = [(g, None) for g in SMALL_GAINS]
        else:
            for k in picks:
                for a in LEAD_RATIOS if r_eff >= 2 else (1.0,):
                    for b in ROLL_OFF:
                        s = _shape(r_eff, om[k], a, b, frd.Ts, min(room, room_x))
                        if s is not None:
                            shapes.append((k, s))
        for item in shapes:
            if r_eff == 0:
                g, _ = item
                den_c, num_c = np.ones(1), np.ones(1)
                base = np.abs(Gj * np.polyval(fn[::-1], zi) / fd).max()
                gain = g / base
                label = f"gain with max loop gain {g:g}"
            else:
                k, (den_c, num_c) = item
                Kc = np.polyval(num_c[::-1], zi[k]) * np.polyval(fn[::-1], zi[k]) / (np.polyval(den_c[::-1], zi[k]) * fd[k])
                gain = 1.0 / np.median(np.abs(Gj[:, k] * Kc))
                label = f"lead shape at {frd.freq_hz[k]:.4g} Hz crossover, order {den_c.size - 1}"
            den = np.convolve(param.fixed_den, den_c)
            num = np.zeros((frd.n_channels, param.order + 1))
            nj = np.convolve(fn, gain * num_c)
            num[j, : nj.size] = nj
            den_full = np.pad(den, (0, param.order + 1 - den.size))
            theta = param.theta_from_polynomials(den_full, num)
            if not np.all(np.isfinite(theta)) or not cand.stable(theta):
                continue
            lv = cand.levels(theta)
            wc = 0.0 if r_eff == 0 else om[item[0]]
            key = (0.0, -wc, max(lv)) if max(lv) < 1 - 2 * eps else (max(lv), 0.0, 0.0)
            if best is None or key < best_key:
                best, best_key = Start(theta, lv, f"{label} on channel {ch}"), key
    if best is None:
        raise InfeasibleError("no stabilising start was found: neither the plain form of the H-infinity constraints "
                              "nor a lead/roll-off search on the data stabilises every plant; give a stabilising "
                              "controller with --initial")
    return best
