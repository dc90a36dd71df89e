"""The benchmark's plant cases (SPEC section 4) and their continuous VCM and PZT plants (sections 2-3)
with their ZOH models.

Both plants are sums of second-order modes kappa_i / (s^2 + 2 zeta_i w_i s + w_i^2); the state space
has one 2x2 block [[0, 1], [-w^2, -2 zeta w]] per mode, so its ZOH discretisation is block-diagonal too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.linalg import expm

from .._threads import blas_threads
from ..errors import ValidationError
from . import params as P


@dataclass(frozen=True)
class Case:
    """One of the 9 plant cases: number 1..9, temperature ``"LT"|"RT"|"HT"``, PZT gain factor."""

    number: int
    temperature: str
    pzt_gain: float

    def __post_init__(self) -> None:
        if self.temperature not in P.TEMPERATURES:
            raise ValidationError(f"unknown temperature {self.temperature!r} (LT, RT or HT)")
        if not (np.isfinite(self.pzt_gain) and self.pzt_gain > 0):
            raise ValidationError(f"case {self.number}: PZT gain must be positive")

    @property
    def name(self) -> str:
        return f"case{self.number}"

    @property
    def scaling(self) -> P.Temperature:
        return P.TEMPERATURES[self.temperature]

    def vcm_plant(self) -> "ModalPlant":
        """P_cv of this case (:func:`vcm_plant`)."""
        return vcm_plant(self)

    def pzt_plant(self) -> "ModalPlant":
        """P_cp of this case (:func:`pzt_plant`)."""
        return pzt_plant(self)


@runtime_checkable
class PlantUnit(Protocol):
    """What the benchmark's models need of a plant case: a ``name`` and the continuous VCM and PZT plants
    (:class:`ModalPlant`). A :class:`Case` is one; so is a fleet drive (:mod:`frdsynth.fleet`)."""

    @property
    def name(self) -> str: ...

    def vcm_plant(self): ...

    def pzt_plant(self): ...


CASES: tuple[Case, ...] = tuple(
    Case(n + 1, t, g)
    for n, (g, t) in enumerate(
        (g, t) for g in (1.0, 1.05, 0.95) for t in ("LT", "RT", "HT")
    )
)


def resolve_cases(cases=None) -> tuple[PlantUnit, ...]:
    """``None`` -> all 9 cases; otherwise case numbers (1..9), :class:`Case` objects or other
    :class:`PlantUnit` objects (e.g. fleet drives, passed through), in order given."""
    if cases is None:
        return CASES
    if isinstance(cases, (int, np.integer, PlantUnit)):
        cases = [cases]
    out = []
    for c in cases:
        if isinstance(c, PlantUnit):
            out.append(c)
            continue
        try:
            n = int(c)
        except (TypeError, ValueError):
            raise ValidationError(f"unknown case {c!r} (cases are 1..9)") from None
        if n != c or not 1 <= n <= len(CASES):
            raise ValidationError(f"unknown case {c!r} (cases are 1..9)")
        out.append(CASES[n - 1])
    if not out:
        raise ValidationError("no cases selected")
    return tuple(out)


@dataclass(frozen=True)
class ModalPlant:
    """A continuous plant G(s) = sum_i b_i / (s^2 + 2 zeta_i w_i s + w_i^2); output in m.

    ``w`` (rad/s), ``zeta``, ``b`` (numerator of each mode, already scaled), all shape (modes,).
    """

    w: np.ndarray
    zeta: np.ndarray
    b: np.ndarray

    @property
    def n_states(self) -> int:
        return 2 * self.w.size

    def ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Continuous (A, B (n,1), C (1,n)), one 2x2 block per mode."""
        n = self.n_states
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        C = np.zeros((1, n))
        for i, (w, z, b) in enumerate(zip(self.w, self.zeta, self.b)):
            A[2 * i, 2 * i + 1] = 1.0
            A[2 * i + 1, 2 * i] = -w * w
            A[2 * i + 1, 2 * i + 1] = -2 * z * w
            B[2 * i + 1, 0] = b
            C[0, 2 * i] = 1.0
        return A, B, C

    def c2d(self, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ZOH model at sampling time ``T`` (s): (A_d, B_d, C), mode by mode (block-diagonal).

        The states are balanced: per mode (position, velocity / w) (velocity for the rigid body), which
        keeps the matrices' entries of order one; the output C is the same as :meth:`ss`'s.
        """
        _, _, C = self.ss()
        n = self.n_states
        Ad = np.zeros((n, n))
        Bd = np.zeros((n, 1))
        with blas_threads():  # 3 x 3 exponentials: BLAS threads made each 250 times slower on a busy machine
            self._c2d_modes(T, Ad, Bd)
        return Ad, Bd, C

    def _c2d_modes(self, T: float, Ad: np.ndarray, Bd: np.ndarray) -> None:
        for i, (w, z, b) in enumerate(zip(self.w, self.zeta, self.b)):
            # balanced coordinates (velocity / w) keep the exponential's norm near w T
            sc = w if w > 0 else 1.0
            M = np.zeros((3, 3))
            M[0, 1] = sc
            M[1, 0] = -w * w / sc
            M[1, 1] = -2 * z * w
            M[1, 2] = 1.0 / sc
            E = expm(M * T)
            s = slice(2 * i, 2 * i + 2)
            Ad[s, s] = E[:2, :2]
            Bd[s] = b * E[:2, 2:]

    def freq_response(self, omega) -> np.ndarray:
        """G(j omega), shape like ``omega`` (rad/s)."""
        s = 1j * np.asarray(omega, dtype=float)[..., None]
        return np.sum(self.b / (s * s + 2 * self.zeta * self.w * s + self.w**2), axis=-1)


def vcm_plant(case: Case) -> ModalPlant:
    """P_cv of ``case``: Kp sum kappa_i/(...), resonances scaled by the case's temperature."""
    t = case.scaling
    w = 2 * np.pi * P.VCM_FREQ_HZ * t.vcm_freq
    zeta = P.VCM_ZETA * t.vcm_zeta
    return ModalPlant(w, zeta, P.VCM_KP * P.VCM_KAPPA)


def pzt_plant(case: Case) -> ModalPlant:
    """P_cp of ``case``: DC gain normalised to 1 after the temperature scaling, times the case's gain."""
    t = case.scaling
    w = 2 * np.pi * P.PZT_FREQ_HZ * t.pzt_freq
    zeta = P.PZT_ZETA * t.pzt_zeta
    dc = abs(np.sum(P.PZT_KAPPA / w**2))
    return ModalPlant(w, zeta, case.pzt_gain * P.PZT_KAPPA / dc)


def continuous_vcm_response(omega, case: Case) -> np.ndarray:
    """P_cv(j omega) of ``case`` in m per unit input; ``omega`` in rad/s (> 0)."""
    return vcm_plant(case).freq_response(omega)


def continuous_pzt_response(omega, case: Case) -> np.ndarray:
    """P_cp(j omega) of ``case`` in m per unit input; ``omega`` in rad/s."""
    return pzt_plant(case).freq_response(omega)
