"""Slow-rate (TS) models of the actuator paths hold -> F_m (TS/2) -> ZOH plant, and the benchmark FRD.

With (A, B, C) the TS/2 model of F_m followed by the plant, the map u_d[k] -> y_d[k] = y_c(k TS) is
A_s = A^2, B_s = B + A B, C_s = C (SPEC section 1): exact at the sampling instants.
State order of every path: [F_m states, plant states]; the plant state at slow instant k is the
fast-rate plant state at fast step 20 k, the F_m state the one at half-step 2 k.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .._threads import blas_threads
from ..frd import FRD
from . import params as P
from .filters import DiscreteSS, fm_pzt, fm_vcm
from .plants import Case, PlantUnit, resolve_cases
from .plants import ModalPlant

CHANNELS = ("vcm", "pzt")
# benchmark_frd on two threads above this many responses x points (the paper preset's dense model grid at
# N = 3000, 63 018 points x 18 responses: 1.3 s on one thread)
PARALLEL_ABOVE = 200_000
FRD_THREADS = 2


@dataclass(frozen=True)
class LiftedPath:
    """One actuator path of one case.

    Attributes
    ----------
    fm : DiscreteSS
        The multi-rate filter at TS/2.
    Ap_fast, Bp_fast, Cp : ndarray
        The ZOH plant at TS/20 (block-diagonal, one 2x2 block per mode).
    As, Bs, Cs : ndarray
        Slow-rate model (n, n), (n, 1), (1, n), n = F_m states + plant states.
    M_fast, N_fast : ndarray (20, n), (20, 1)
        Plant output at the fast instants k TS + m TS/20, m = 0..19, from the slow state and u_d[k].
    """

    fm: DiscreteSS
    Ap_fast: np.ndarray
    Bp_fast: np.ndarray
    Cp: np.ndarray
    As: np.ndarray
    Bs: np.ndarray
    Cs: np.ndarray
    M_fast: np.ndarray
    N_fast: np.ndarray

    @property
    def n_states(self) -> int:
        return self.As.shape[0]

    @property
    def n_filter(self) -> int:
        return self.fm.A.shape[0]

    @classmethod
    def build(cls, fm: DiscreteSS, plant: ModalPlant) -> "LiftedPath":
        Apf, Bpf, Cp = plant.c2d(P.TS_FAST)
        nf, npl = fm.A.shape[0], Apf.shape[0]
        half = P.MR_P // P.MR_F
        # powers and input sums of the fast plant over m = 0..half steps
        pows = [np.eye(npl)]
        gams = [np.zeros((npl, 1))]
        for _ in range(half):
            gams.append(Apf @ gams[-1] + Bpf)
            pows.append(Apf @ pows[-1])
        Ap_h, Bp_h = pows[half], gams[half]
        n = nf + npl
        A = np.zeros((n, n))
        A[:nf, :nf] = fm.A
        A[nf:, :nf] = Bp_h @ fm.C
        A[nf:, nf:] = Ap_h
        B = np.vstack([fm.B, Bp_h @ fm.D])
        C = np.hstack([np.zeros((1, nf)), Cp])
        As = A @ A
        Bs = B + A @ B
        # intra-sample outputs: plant input v0 = Cf xf + Df u over the first half period,
        # v1 = Cf (Af xf + Bf u) + Df u over the second
        V0x = np.hstack([fm.C, np.zeros((1, npl))])
        V0u = fm.D
        V1x = np.hstack([fm.C @ fm.A, np.zeros((1, npl))])
        V1u = fm.C @ fm.B + fm.D
        Xp = np.hstack([np.zeros((npl, nf)), np.eye(npl)])
        M = np.zeros((P.MR_P, n))
        N = np.zeros((P.MR_P, 1))
        mid_x = Ap_h @ Xp + Bp_h @ V0x  # plant state at m = half
        mid_u = Bp_h @ V0u
        for m in range(P.MR_P):
            if m <= half:
                sx = pows[m] @ Xp + gams[m] @ V0x
                su = gams[m] @ V0u
            else:
                j = m - half
                sx = pows[j] @ mid_x + gams[j] @ V1x
                su = pows[j] @ mid_u + gams[j] @ V1u
            M[m] = (Cp @ sx).ravel()
            N[m] = (Cp @ su).ravel()
        return cls(fm, Apf, Bpf, Cp, As, Bs, C, M, N)

    def filter_states(self, z: np.ndarray) -> np.ndarray:
        """(z I - A_f)^-1 B_f of the filter part of the slow model at the points ``z``, (nf, N): it depends
        on the filter only, so the cases that share it can share this."""
        nf = self.n_filter
        lam, V = np.linalg.eig(self.As[:nf, :nf])
        vb = np.linalg.solve(V, self.Bs[:nf, 0])
        return V @ (vb[:, None] / (z[None, :] - lam[:, None]))

    def freq_response(self, omega, *, xf: np.ndarray | None = None) -> np.ndarray:
        """C_s (zI - A_s)^-1 B_s at z = exp(j omega TS), shape (N,); ``omega`` (rad/s, > 0); ``xf``: the
        filter states :meth:`filter_states` at these points, when already known."""
        return self.responses(omega, (), xf=xf)[0]

    def fast_responses(self, omega, offsets, *, xf: np.ndarray | None = None) -> np.ndarray:
        """The responses u_d[k] -> y_c(k TS + m TS/20) of the fast offsets ``m`` in ``offsets`` (0..19),
        (len(offsets), N): M_fast[m] (zI - A_s)^-1 B_s + N_fast[m], exact (offset 0 is
        :meth:`freq_response`)."""
        return self.responses(omega, offsets, xf=xf)[1]

    def responses(self, omega, offsets, *, xf: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(:meth:`freq_response`, :meth:`fast_responses`) at once: the plant states solved once for both
        (no offsets: the second is empty)."""
        omega = np.asarray(omega, dtype=float).ravel()
        if xf is None:
            xf = self.filter_states(np.exp(1j * omega * P.TS))
        x1, x2 = self._plant_states(omega, xf)
        nf = self.n_filter
        cp = self.Cs[0, nf:]
        slow = cp[0::2] @ x1 + cp[1::2] @ x2
        M = self.M_fast[list(offsets)]
        Mp = M[:, nf:]
        return slow, M[:, :nf] @ xf + Mp[:, 0::2] @ x1 + Mp[:, 1::2] @ x2 + self.N_fast[list(offsets)]

    def _plant_states(self, omega, xf) -> tuple[np.ndarray, np.ndarray]:
        """The plant part of (zI - A_s)^-1 B_s, its two states per mode (modes, N) each.

        Exploits the structure: A_s is block lower-triangular (filter, plant), the filter part is
        diagonalisable, the plant part is block-diagonal 2x2 (so the VCM's Jordan block at z = 1 is
        handled in closed form).
        """
        omega = np.asarray(omega, dtype=float).ravel()
        z = np.exp(1j * omega * P.TS)
        nf = self.n_filter
        if xf is None:
            xf = self.filter_states(z)
        M = self.As[nf:, :nf]
        r = (M @ xf.real + self.Bs[nf:, :]) + 1j * (M @ xf.imag)  # (npl, N): two real products, not complex
        Ap2 = self.As[nf:, nf:]
        r1, r2 = r[0::2], r[1::2]
        a = np.diagonal(Ap2)[0::2][:, None]
        d = np.diagonal(Ap2)[1::2][:, None]
        b = np.diagonal(Ap2, 1)[0::2][:, None]
        c = np.diagonal(Ap2, -1)[0::2][:, None]
        det = (z - a) * (z - d) - b * c
        return ((z - d) * r1 + b * r2) / det, (c * r1 + (z - a) * r2) / det


@lru_cache(maxsize=None)
def _fms() -> tuple[DiscreteSS, DiscreteSS]:
    return fm_vcm(), fm_pzt()


def lifted_paths(case: PlantUnit) -> tuple[LiftedPath, LiftedPath]:
    """(VCM, PZT) slow-rate paths of ``case``: a :class:`Case` or another plant unit (a fleet drive).

    Cached: the 9 benchmark cases for good, other units in a bounded LRU cache (a fleet has thousands).
    """
    return (_case_paths if isinstance(case, Case) else _unit_paths)(case)


def _build_paths(unit: PlantUnit) -> tuple[LiftedPath, LiftedPath]:
    fv, fp = _fms()
    return LiftedPath.build(fv, unit.vcm_plant()), LiftedPath.build(fp, unit.pzt_plant())


_case_paths = lru_cache(maxsize=None)(_build_paths)
_unit_paths = lru_cache(maxsize=64)(_build_paths)


def design_grid(n_points: int) -> np.ndarray:
    """``omega_k = k (pi/TS) / n_points``, k = 1..n_points, in rad/s (up to 25.2 kHz, 0 excluded)."""
    n = int(n_points)
    if n < 2:
        from ..errors import ValidationError

        raise ValidationError("the design grid needs at least 2 points")
    return np.arange(1, n + 1) * (np.pi / P.TS) / n


def fast_offsets(intersample: int) -> tuple[int, ...]:
    """The fast offsets m (position y_c(k TS + m TS/20)) of ``intersample`` instants a period, equally
    spaced from m = 0 (the sampling instant): (0,) for 1, (0, 2, 4, .., 18) for 10, every one for 20."""
    n = int(intersample)
    if not 1 <= n <= P.MR_P or P.MR_P % n:
        from ..errors import ValidationError

        raise ValidationError(f"--intersample must divide {P.MR_P} (1, 2, 4, 5, 10 or 20 instants a period; got {intersample})")
    return tuple(range(0, P.MR_P, P.MR_P // n))


def fast_output(m: int) -> str:
    """The name of the performance output y_c(k TS + m TS/20) in a benchmark FRD's outputs."""
    return f"fast{m}"


def benchmark_frd(omega, cases=None, *, intersample: int = 1) -> FRD:
    """Slow-rate responses u_vcm -> y_d and u_pzt -> y_d of each case, exact at the sampling instants.

    Parameters
    ----------
    omega : (N,) float
        rad/s, strictly increasing in (0, pi/TS].
    cases : iterable of int, Case or other plant units (e.g. fleet drives), optional
        Default all 9.
    intersample : int
        Instants a period (:func:`fast_offsets`) whose position the FRD carries as performance outputs
        (:attr:`frdsynth.frd.FRD.outputs`) besides the sampled one: ``fast{m}`` for each offset m > 0,
        exp(-j omega m TS/20) times the exact response u_d[k] -> y_c(k TS + m TS/20)
        (:meth:`LiftedPath.fast_responses`). The factor of unit modulus makes a disturbance d that
        reaches y_c as it reaches y_d (below the slow Nyquist frequency: d(t + tau) ~ exp(j omega tau) d)
        enter that output as the sampled one, so z = d + sum_j G_zj u_j is exp(-j omega tau) y_c(t + tau).
        Default 1: none.

    Returns
    -------
    FRD
        ``response`` (cases, 2, N) in m per unit controller output; channels ("vcm", "pzt"),
        plants named by the units' ``name`` ("case1".."case9", drive ids); Ts = TS.
    """
    offsets = [m for m in fast_offsets(intersample) if m]
    cs = resolve_cases(cases)
    omega = np.asarray(omega, dtype=float)
    resp = np.empty((len(cs), 2, omega.size), dtype=complex)
    z = np.exp(1j * omega.ravel() * P.TS)
    # every case's path j has the same multi-rate filter F_m, so the filter states are computed once
    xf = [lifted_paths(cs[0])[j].filter_states(z) for j in range(2)] if cs else []
    paths = [lifted_paths(c) for c in cs]

    fast = np.empty((len(offsets), len(cs), 2, omega.size), dtype=complex)
    shift = np.exp(-1j * np.outer(offsets, omega.ravel()) * P.TS_FAST)

    def one(ij):
        i, j = ij
        resp[i, j], f = paths[i][j].responses(omega, offsets, xf=xf[j])
        fast[:, i, j] = shift * f

    pairs = [(i, j) for i in range(len(cs)) for j in range(2)]
    if omega.size * len(pairs) < PARALLEL_ABOVE:
        for ij in pairs:
            one(ij)
    else:  # (numpy's elementwise products and matrix products release the GIL: both cores)
        with blas_threads(), ThreadPoolExecutor(max_workers=FRD_THREADS) as pool:
            list(pool.map(one, pairs))
    outputs = {fast_output(m): fast[k] for k, m in enumerate(offsets)} or None
    return FRD(omega, resp, P.TS, tuple(c.name for c in cs), CHANNELS, outputs=outputs)
