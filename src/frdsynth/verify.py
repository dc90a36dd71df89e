"""Independent checks of a designed controller (METHOD section 3).

The design enforces its conditions on the design grid only. Here they are re-checked:

* the H-infinity bounds on a grid (at least 20 times denser than the design grid when the caller can
  provide one, e.g. from models);
* closed-loop stability, either from state-space models through a caller-supplied function, or from the
  winding number of P~ = Delta (Y + G X) around 0 on the dense grid (P~ is analytic outside the unit disc
  when G is stable apart from the known poles at z = 1, so no encirclement and no zero on the circle means
  no closed-loop pole outside the disc).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from .frd import FRD
from .parametrization import Parametrization
from .problem.assemble import Evaluator
from .spec import Spec


@dataclass(frozen=True)
class Check:
    name: str
    passed: bool
    detail: str


@dataclass(frozen=True)
class Verification:
    checks: tuple[Check, ...]

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(c.passed for c in self.checks)

    def failures(self) -> list[Check]:
        return [c for c in self.checks if not c.passed]

    def summary(self) -> str:
        return "; ".join(f"{c.name}: {'pass' if c.passed else 'FAIL'} ({c.detail})" for c in self.checks)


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


def verify_design(
    theta: np.ndarray,
    spec: Spec,
    param: Parametrization,
    *,
    dense_frd: FRD,
    design_points: int,
    state_space_check: Callable[[object], list[Check]] | None = None,
) -> Verification:
    """Re-check the H-infinity bounds and stability of the controller ``param.controller(theta)``.

    Parameters
    ----------
    dense_frd : the plants on the verification grid (ideally >= 20 x the design grid).
    design_points : size of the design grid (reported next to the verification grid's).
    state_space_check : optional; returns stability checks from state-space models.
    """
    checks: list[Check] = []
    ratio = dense_frd.omega.size / max(design_points, 1)
    hinf_only = replace(spec, objective=(), h2=())
    dd = Evaluator(dense_frd, hinf_only, param, {})
    for g in dd.group_values(theta):
        checks.append(Check(
            g.name,
            g.worst < 1.0,
            f"max |W M| = {g.worst:.4f} at {g.where_hz:.0f} Hz on {dense_frd.omega.size} points "
            f"({ratio:.0f}x the design grid)",
        ))
    controller = param.controller(theta)
    if state_space_check is not None:
        checks.extend(state_space_check(controller))
    else:
        subsets = sorted({dd.subset(c.actuators) for c in spec.hinf})
        at_nyq = abs(dense_frd.omega[-1] - np.pi / dense_frd.Ts) < 1e-9 * dense_frd.omega[-1]
        for A in subsets:
            P = np.concatenate([dd.P_low_at(theta, A), dd.P_at(theta, A)], axis=1)
            P0, Pt = dd.P_dc_affine(A)
            w = winding_numbers(P, p_dc=P0 + Pt @ theta, at_nyquist=at_nyq)
            pmin = np.min(np.abs(P), axis=1) / np.max(np.abs(P), axis=1)
            ok = bool(np.all(np.abs(w) < 0.5) and np.all(pmin > 1e-9))
            names = "+".join(dense_frd.channel_names[j] for j in A)
            checks.append(Check(
                f"stability [{names}] (winding number)",
                ok,
                f"winding numbers {np.round(w, 2).tolist()} on {dense_frd.omega.size} points "
                f"and {dd.low_omega.size} extrapolated below {dense_frd.freq_hz[0]:.3g} Hz",
            ))
    return Verification(tuple(checks))
