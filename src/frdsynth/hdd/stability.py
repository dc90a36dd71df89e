"""The slow-rate (TS) closed loop of a controller with the lifted F_m + plant paths of one case, and the
stability checks of its eigenvalues.

e[k] = r[k] - y_d[k], u[k] = C_c x_c[k] + D_c e[k] (feed-through within the sampling instant), y_d the
sum of both paths' outputs. State order: [controller, VCM path, PZT path].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._threads import blas_threads
from ..controller import Controller
from ..errors import ValidationError
from ..verify import Check
from ..verify.statespace import eigenvalue_check
from . import params as P
from .lifting import CHANNELS, lifted_paths
from .plants import PlantUnit, resolve_cases

# the acting channels of the two loops every stability check covers: both actuators, and the PZT failed
DSA = CHANNELS
VCM_ONLY = ("vcm",)
LOOPS = (("DSA", DSA, False), ("VCM only", VCM_ONLY, True))  # (label, acting channels, vcm_only)


@dataclass(frozen=True)
class SlowClosedLoop:
    """x[k+1] = A x[k] + B r[k] with r = d_RRO - (disturbance at the sampled output).

    ``C_yc``, ``D_yc`` (20, n), (20, 1): the head position's controlled part y_c^u at k TS + m TS/20;
    ``C_ycp``, ``D_ycp``: the PZT output y_cp at the same instants; ``C_u``, ``D_u`` (2, ...): u_d[k].
    """

    A: np.ndarray
    B: np.ndarray
    C_yc: np.ndarray
    D_yc: np.ndarray
    C_ycp: np.ndarray
    D_ycp: np.ndarray
    C_u: np.ndarray
    D_u: np.ndarray

    def pole_radius(self) -> float:
        """The largest closed-loop eigenvalue radius (one BLAS thread: a small dense problem)."""
        with blas_threads():
            return float(np.max(np.abs(np.linalg.eigvals(self.A))))


def controller_ss(controller: Controller):
    """(A, B, C (2, n), D (2, 1)) of ``controller`` with rows ordered (vcm, pzt); checks Ts and channels."""
    if not isinstance(controller, Controller):
        raise ValidationError("expected a frdsynth Controller")
    if abs(controller.Ts - P.TS) > 1e-9 * P.TS:
        raise ValidationError(
            f"controller Ts is {controller.Ts:.9g} s; the benchmark needs Ts = 1/50400 s ({P.TS:.9g})"
        )
    if controller.n_channels != 2:
        raise ValidationError(f"the benchmark needs 2 channels (vcm, pzt); the controller has {controller.n_channels}")
    A, B, C, D = controller.ss()
    names = controller.channel_names
    if set(names) == {"vcm", "pzt"} and names != ("vcm", "pzt"):
        C, D = C[::-1], D[::-1]
    return A, B, C, D


def slow_closed_loop(controller: Controller, case: PlantUnit, *, vcm_only: bool = False) -> SlowClosedLoop:
    """The closed loop of ``controller`` and ``case`` (a Case or a fleet drive) at TS; ``vcm_only``
    removes the PZT path (its plant output is zero), keeping all controller states."""
    Ac, Bc, Cc, Dc = controller_ss(controller)
    vcm, pzt = lifted_paths(case)
    paths = [vcm] if vcm_only else [vcm, pzt]
    nc = Ac.shape[0]
    sizes = [nc] + [p.n_states for p in paths]
    n = sum(sizes)
    off = np.cumsum([0] + sizes)
    Cy = np.zeros((1, n))
    for i, p in enumerate(paths):
        Cy[:, off[i + 1]:off[i + 2]] = p.Cs
    Kz = -Dc @ Cy
    Kz[:, :nc] += Cc
    Kr = Dc
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    A[:nc, :nc] = Ac
    A[:nc] -= Bc @ Cy
    B[:nc] = Bc
    C_yc = np.zeros((P.MR_P, n))
    D_yc = np.zeros((P.MR_P, 1))
    C_ycp = np.zeros((P.MR_P, n))
    D_ycp = np.zeros((P.MR_P, 1))
    for i, p in enumerate(paths):
        s = slice(off[i + 1], off[i + 2])
        A[s, s] = p.As
        A[s] += p.Bs @ Kz[i:i + 1]
        B[s] = p.Bs @ Kr[i:i + 1]
        cy = np.zeros((P.MR_P, n))
        cy[:, s] = p.M_fast
        cy += p.N_fast @ Kz[i:i + 1]
        dy = p.N_fast @ Kr[i:i + 1]
        C_yc += cy
        D_yc += dy
        if i == 1:
            C_ycp, D_ycp = cy, dy
    return SlowClosedLoop(A, B, C_yc, D_yc, C_ycp, D_ycp, Kz, Kr)


def closed_loop_poles(controller: Controller, case, *, vcm_only: bool = False) -> np.ndarray:
    """Eigenvalues (z-plane) of the slow-rate closed loop of ``controller`` with ``case`` (number, Case
    or fleet drive)."""
    (c,) = resolve_cases([case])
    return np.linalg.eigvals(slow_closed_loop(controller, c, vcm_only=vcm_only).A)


def pole_radius(controller: Controller, case, *, vcm_only: bool = False) -> float:
    """Largest closed-loop eigenvalue radius of the slow-rate loop of ``controller`` with ``case``."""
    (c,) = resolve_cases([case])
    return slow_closed_loop(controller, c, vcm_only=vcm_only).pole_radius()


def is_stable(controller: Controller, case, *, vcm_only: bool = False) -> bool:
    """True when every closed-loop eigenvalue lies strictly inside the unit circle."""
    return pole_radius(controller, case, vcm_only=vcm_only) < 1.0


def state_space_checks(controller: Controller, units, *, names, what: str, models: str,
                       evidence: dict | None = None) -> list[Check]:
    """Closed-loop eigenvalues of the slow-rate loop of ``controller`` with every unit (cases or fleet
    drives, named ``names`` in the details), DSA and VCM only (PZT failed): one
    :func:`frdsynth.verify.statespace.eigenvalue_check` per loop (``what``, ``models``, ``evidence``: as
    there)."""
    return [eigenvalue_check([pole_radius(controller, u, vcm_only=vcm_only) for u in units], names, label=label,
                             what=what, models=models, actuators=acts, evidence=evidence)
            for label, acts, vcm_only in LOOPS]
