"""Diagonal scaling of a ConicProblem, solver-neutral: one computation for every backend.

Every cone is divided by a positive number (which leaves the cone membership unchanged), every linear row
by another, every variable is replaced by a scaled one (x = d * x'), and the objective is divided by its
largest entry. Generic interior-point equilibration fails on the raw synthesis data (METHOD section 9:
NumericalError at iteration 1), because the rows of different cones differ by many orders of magnitude;
after this scaling every cone row block and every column has unit size.

``compute_scaling`` finds the scaling; ``equilibrate`` applies it to the problem (the Clarabel adapter's
input) and ``solvers.ipm_data.build`` to the structured interior-point method's own layout.

The passes (three by default), each on the problem as scaled so far: 1. every cone is divided by the root
mean square of its coefficients (theta and gamma columns) over its rows, every linear row by its norm;
2. every theta column by its root mean square over all cone and linear rows, every gamma column by its
norm. Only sums of squares enter: with Q[k, i] = sum_a G[k, a, i]^2 the size of cone k of dimension d is
sqrt((sum_i Q[k, i] d_i^2 + q_k d_gamma^2) / d) / sigma_k (q_k = sum_a g[k, a]^2), and column i has the
sum of squares d_i^2 sum_k Q[k, i] / sigma_k^2. Q comes from the dense G or, when the cone rows are
factored (``cones.PolyRows``: G[k, a, start_b + j] = Re(C[k, a, b] z_k^(power_b + j)), |z_k| = 1), from
A[k, b] = sum_a |C[k, a, b]|^2 and B[k, b] = sum_a C[k, a, b]^2 as Q[k, start_b + j] =
(A[k, b] + Re(B[k, b] z_k^(2 (power_b + j)))) / 2, contracted with d^2 per point without forming Q or G.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from ..errors import ValidationError
from .cones import ConicProblem, SOCBlock


@dataclass(frozen=True)
class Scaling:
    """x = d * x' with ``d_theta`` (n_theta,), ``d_gamma`` (n_gamma,); cone k of SOC block b divided by
    ``cone_scale[b][k]``, row r of linear block b by ``row_scale[b][r]`` (one array per block of the
    problem, in its order); the scaled objective is ``objective_scale`` * (c * d)."""

    d_theta: np.ndarray
    d_gamma: np.ndarray
    cone_scale: tuple[np.ndarray, ...]
    row_scale: tuple[np.ndarray, ...]
    objective_scale: float

    def unscale_primal(self, theta_s: np.ndarray, gamma_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return theta_s * self.d_theta, gamma_s * self.d_gamma

    def unscale_dual_soc(self, z: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
        # s = sigma * s'  and  z' . s' = z . s  give  z = z' / sigma
        return tuple(zb / sc[:, None] for zb, sc in zip(z, self.cone_scale))


def _safe(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, 1.0)


def factored_rows(problem: ConicProblem) -> bool:
    """Whether every (non-empty) SOC block of ``problem`` has its rows in factored form."""
    return problem.theta_blocks is not None and all(b.poly is not None for b in problem.soc if b.count)


def _row_sums(a: np.ndarray, count: int, dim: int) -> np.ndarray:
    """Sums over each cone's ``dim`` consecutive rows of ``a`` (count * dim, ...)."""
    return np.add.reduceat(a, np.arange(count) * dim, axis=0)


class _DenseCones:
    """The cone part of the sums of squares from the dense G: Q (K, n_theta)."""

    def __init__(self, socs: list[SOCBlock], n_theta: int) -> None:
        self.Q = np.concatenate([_row_sums((b.G**2).reshape(b.count * b.dim, n_theta), b.count, b.dim)
                                 for b in socs]) if socs else np.zeros((0, n_theta))

    def size2(self, d2: np.ndarray) -> np.ndarray:
        """(K,) sum_i Q[k, i] d_i^2."""
        return self.Q @ d2

    def col(self, w: np.ndarray, d2: np.ndarray) -> np.ndarray:
        """(n_theta,) d_i^2 sum_k w_k Q[k, i]."""
        return (w @ self.Q) * d2


class _FactoredCones:
    """The cone part of the sums of squares from the factored rows (module docstring): A, B (K, nb) and
    z^(2 e) for every theta column at every distinct point (blocks sharing a grid share its points)."""

    def __init__(self, socs: list[SOCBlock], theta_blocks: tuple[tuple[int, int, int], ...]) -> None:
        self.blocks = theta_blocks
        nb = len(theta_blocks)
        zs, zoff, P = [], {}, 0
        for b in socs:
            if id(b.poly.z) not in zoff:
                zoff[id(b.poly.z)] = P
                zs.append(np.asarray(b.poly.z, complex))
                P += b.poly.z.size
        zpts = np.concatenate(zs) if zs else np.ones(1, complex)
        self.P = zpts.size
        self.pt = np.concatenate([zoff[id(b.poly.z)] + np.asarray(b.poly.point, np.int64) for b in socs]) \
            if socs else np.zeros(0, np.int64)
        C = [b.poly.C.reshape(b.count * b.dim, nb) for b in socs]
        self.A = np.concatenate([_row_sums(c.real**2 + c.imag**2, b.count, b.dim) for c, b in zip(C, socs)]) \
            if socs else np.zeros((0, nb))
        self.B = np.concatenate([_row_sums(c * c, b.count, b.dim) for c, b in zip(C, socs)]) \
            if socs else np.zeros((0, nb), complex)
        self.Z2 = [zpts[:, None] ** (2 * (power + np.arange(length)))[None, :] for _, length, power in theta_blocks]

    def size2(self, d2: np.ndarray) -> np.ndarray:
        out = np.zeros(self.A.shape[0])
        for b, (s, ln, _) in enumerate(self.blocks):
            Eb = self.Z2[b] @ d2[s : s + ln]  # (P,)
            out += 0.5 * (self.A[:, b] * d2[s : s + ln].sum() + np.real(self.B[:, b] * Eb[self.pt]))
        return out

    def col(self, w: np.ndarray, d2: np.ndarray) -> np.ndarray:
        out = np.zeros(d2.size)
        for b, (s, ln, _) in enumerate(self.blocks):
            Bp = np.bincount(self.pt, weights=self.B[:, b].real * w, minlength=self.P) + 1j * np.bincount(
                self.pt, weights=self.B[:, b].imag * w, minlength=self.P)
            out[s : s + ln] += 0.5 * (float(self.A[:, b] @ w) + np.real(Bp @ self.Z2[b])) * d2[s : s + ln]
        return out


def compute_scaling(problem: ConicProblem, *, passes: int = 3, factored: bool | None = None) -> Scaling:
    """The scaling of ``problem`` (module docstring), computed without scaling any of its data.

    Parameters
    ----------
    problem : the conic problem.
    passes : number of (cone and row, column) normalisation passes.
    factored : compute the cone sums of squares from the factored rows (True), from the dense G (False;
        forms G for factored blocks), or from the factored rows whenever every SOC block has them (None).
        The two agree to rounding.
    """
    nt, ng = problem.n_theta, problem.n_gamma
    socs = [b for b in problem.soc if b.count]
    if factored is None:
        factored = factored_rows(problem)
    elif factored and not factored_rows(problem):
        raise ValidationError("factored scaling: the problem has SOC blocks without factored rows")
    cones = _FactoredCones(socs, problem.theta_blocks) if factored else _DenseCones(socs, nt)
    counts = [b.count for b in problem.soc]
    dim = np.concatenate([np.full(b.count, float(b.dim)) for b in socs]) if socs else np.zeros(0)
    gq = np.concatenate([_row_sums((b.g**2).reshape(-1), b.count, b.dim) if b.g is not None else np.zeros(b.count)
                         for b in socs]) if socs else np.zeros(0)
    gidx = np.concatenate([b.gamma_index if b.g is not None else np.full(b.count, -1) for b in socs]) \
        if socs else np.zeros(0, np.int64)
    gidx = np.asarray(gidx, np.int64)
    has_g = gidx >= 0
    gsafe = np.where(has_g, gidx, 0)

    # linear rows in the standard form's order (equalities first): only the order of the column sums
    order = [i for kind in ("zero", "nonneg") for i, b in enumerate(problem.linear) if b.kind == kind and b.rows]
    Lt = [np.asarray(problem.linear[i].G_theta, dtype=float) for i in order]
    Lg = [sp.csr_matrix(problem.linear[i].G_gamma, dtype=float) for i in order]
    Lrow = [np.repeat(np.arange(m.shape[0]), np.diff(m.indptr)) for m in Lg]

    d_theta, d_gamma = np.ones(nt), np.ones(ng)
    sig = np.ones(dim.size)
    rho = [np.ones(m.shape[0]) for m in Lg]

    def lg_scaled(i):
        """data of diag(1/rho) Lg[i] diag(d_gamma) (same sparsity), without scipy's diagonal products."""
        return Lg[i].data / rho[i][Lrow[i]] * d_gamma[Lg[i].indices]

    for _ in range(passes):
        # 1. every cone and every linear row to unit size
        d2 = d_theta**2
        dg_k = d_gamma[gsafe] * has_g if ng else np.zeros(dim.size)
        size2 = cones.size2(d2) / sig**2 / dim + gq * dg_k**2 / sig**2 / dim
        sig = sig * _safe(np.sqrt(size2))
        for i in range(len(order)):
            rt = Lt[i] * d_theta[None, :] / rho[i][:, None]
            rg2 = np.bincount(Lrow[i], weights=lg_scaled(i) ** 2, minlength=rho[i].size)
            rho[i] = rho[i] * _safe(np.sqrt(np.sum(rt**2, axis=1) + rg2))
        # 2. every column to unit size (theta: root mean square over all rows; gamma: norm)
        col_t = cones.col(1.0 / sig**2, d2)
        cnt_t = int(dim.sum())
        col_g = np.zeros(ng)
        np.add.at(col_g, gidx[has_g], gq[has_g] * d_gamma[gidx[has_g]] ** 2 / sig[has_g] ** 2)
        for i in range(len(order)):
            rt = Lt[i] * d_theta[None, :] / rho[i][:, None]
            col_t += np.sum(rt**2, axis=0)
            cnt_t += rho[i].size
            col_g += np.bincount(Lg[i].indices, weights=lg_scaled(i) ** 2, minlength=ng)
        d_theta = d_theta / _safe(np.sqrt(col_t / max(cnt_t, 1)))
        d_gamma = d_gamma / _safe(np.sqrt(col_g))
    # 3. an objective of unit size
    cmax = max(np.abs(problem.c_theta * d_theta).max(initial=0.0), np.abs(problem.c_gamma * d_gamma).max(initial=0.0))
    row_scale = [np.ones(b.rows) for b in problem.linear]
    for i, r in zip(order, rho):
        row_scale[i] = r
    return Scaling(
        d_theta=d_theta,
        d_gamma=d_gamma,
        cone_scale=tuple(np.split(sig, np.cumsum(counts)[:-1])) if counts else (),
        row_scale=tuple(row_scale),
        objective_scale=1.0 / cmax if cmax > 0 else 1.0,
    )


def equilibrate(problem: ConicProblem, *, passes: int = 3) -> tuple[ConicProblem, Scaling]:
    """A scaled copy of ``problem`` (dense G) and the scaling (``compute_scaling``) that maps its
    solution back."""
    s = compute_scaling(problem, passes=passes)
    dt, dg = s.d_theta, s.d_gamma
    soc = tuple(
        b.replace(G=b.G * dt[None, None, :] / sc[:, None, None], h=b.h / sc[:, None],
                  g=None if b.g is None else b.g * dg[b.gamma_index][:, None] / sc[:, None])
        for b, sc in zip(problem.soc, s.cone_scale)
    )
    lin = tuple(
        replace(b, G_theta=b.G_theta * dt[None, :] / r[:, None],
                G_gamma=sp.csr_matrix(sp.diags(1 / r) @ b.G_gamma @ sp.diags(dg)), h=b.h / r)
        for b, r in zip(problem.linear, s.row_scale)
    )
    c_theta = problem.c_theta * dt * s.objective_scale
    c_gamma = problem.c_gamma * dg * s.objective_scale
    return ConicProblem(c_theta, c_gamma, soc, lin, problem.theta_names), s
