"""The scaled problem in the layout the structured interior-point method works on.

Cones: all second-order cones of the problem one after another (cone-major), cone k with dimension
``dim[k]`` on rows ``off[k] .. off[k + 1]`` of the cone part of every slack-sized vector. Slack and dual
vectors are flat: ``[zero rows, nonnegative rows, cone rows]``; the decision vector is x = (theta, gamma),
scaled (x = d * x').

The cone rows are kept factored (``problem.cones.PolyRows``): row r of cone k is
Re(C[r, beta] z_k^(power_beta + j)) on column j of theta block beta, z_k the cone's evaluation point. G x
is then a polynomial evaluation at the points followed by nb complex products per row, G^T v an
accumulation per point followed by power sums, and no (rows x n_theta) array is ever formed: the solver's
work per cone does not grow with the controller order. A problem with dense SOC blocks (the conformance
problems, anything not from the synthesis) is put in the same form with one block per theta column and a
single point z = 1.

The diagonal scaling is ``problem.scaling.compute_scaling``'s, the one the Clarabel adapter applies
(computed from the factored rows when the problem has them); here it is applied to this layout: C, h and
g divided by the cone scales, theta and gamma columns scaled by ``d_theta`` (in ``phi`` / ``from_points``:
d_theta does not fit the factored form) and ``d_gamma``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..problem.cones import ConicProblem
from ..problem.scaling import Scaling, compute_scaling, factored_rows
from . import ipm_kernels as kr


@dataclass
class StructuredData:
    """The scaled problem (module docstring).

    Cones: ``off`` (K + 1,), ``pt`` (K,) point index, ``C`` (m_soc, nb) complex (divided by the cone
    scale ``sig``), ``h_soc``, ``g_soc`` (m_soc,), ``gidx`` (K,) gamma entry or -1. Points ``z`` (P,);
    theta blocks ``b_start``, ``b_len``, ``b_pow``; ``Z`` (P, E) the powers z^e for e = ``e_min`` ..
    Linear rows ``L_theta`` (m_L, n_theta) dense, ``L_gamma`` CSR, ``h_lin``, the first ``m_zero`` of
    them equalities; ``free`` marks gamma entries in no cone. ``scaling`` (``problem.scaling.Scaling``)
    maps back to the original problem; ``d_theta``, ``d_gamma`` are its arrays, ``sig`` (K,) its cone
    scales in this layout's order. ``lin_members`` / ``soc_members``: (block index in the problem, first
    row / cone here, rows / cones) per non-empty block."""

    n_theta: int
    n_gamma: int
    c: np.ndarray
    off: np.ndarray
    pt: np.ndarray
    C: np.ndarray
    h_soc: np.ndarray
    g_soc: np.ndarray
    gidx: np.ndarray
    sig: np.ndarray
    z: np.ndarray
    b_start: np.ndarray
    b_len: np.ndarray
    b_pow: np.ndarray
    Z: np.ndarray
    e_min: int
    L_theta: np.ndarray
    L_gamma: sp.csr_matrix
    h_lin: np.ndarray
    m_zero: int
    free: np.ndarray
    d_theta: np.ndarray
    d_gamma: np.ndarray
    lin_members: list
    soc_members: list
    scaling: Scaling

    def __post_init__(self) -> None:
        self.L_gammaT = sp.csr_matrix(self.L_gamma.T)

    @property
    def n(self) -> int:
        return self.n_theta + self.n_gamma

    @property
    def n_cones(self) -> int:
        return self.off.size - 1

    @property
    def nb(self) -> int:
        return self.b_start.size

    @property
    def m_lin(self) -> int:
        return self.h_lin.size

    @property
    def m_soc(self) -> int:
        return self.h_soc.size

    @property
    def m(self) -> int:
        return self.m_lin + self.m_soc

    @property
    def degree(self) -> int:
        """Barrier degree: one per nonnegative row and per second-order cone."""
        return self.m_lin - self.m_zero + self.n_cones

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.C, self.h_soc, self.g_soc, self.off, self.pt, self.gidx, self.sig, self.Z))

    def h_flat(self) -> np.ndarray:
        return np.concatenate([self.h_lin, self.h_soc])

    def powers(self, b: int) -> np.ndarray:
        """(P, len_b) the monomials of theta block b at the points."""
        lo = self.b_pow[b] - self.e_min
        return self.Z[:, lo : lo + self.b_len[b]]

    # ---- theta <-> values at the points ---------------------------------------------------------------
    def phi(self, th: np.ndarray) -> np.ndarray:
        """(P, nb, r): every block's polynomial (scaled theta columns th (n_theta, r)) at the points."""
        th = self.d_theta[:, None] * th
        out = np.empty((self.z.size, self.nb, th.shape[1]), complex)
        for b in range(self.nb):
            s = self.b_start[b]
            out[:, b, :] = self.powers(b) @ th[s : s + self.b_len[b]]
        return out

    def from_points(self, acc: np.ndarray) -> np.ndarray:
        """(n_theta, r): theta_j of block b = d_j Re(sum_points acc[p, b] z_p^(power_b + j))."""
        out = np.empty((self.n_theta, acc.shape[2]))
        for b in range(self.nb):
            s = self.b_start[b]
            out[s : s + self.b_len[b]] = np.real(self.powers(b).T @ acc[:, b, :])
        return self.d_theta[:, None] * out

    # ---- the scaled constraint matrix (s = h - G x) --------------------------------------------------
    def matvec(self, x: np.ndarray, order: str = "C") -> np.ndarray:
        """G x for x (n, r); returns (m, r) in memory ``order``."""
        nt, mL = self.n_theta, self.m_lin
        out = np.empty((self.m, x.shape[1]), order=order)
        if mL:
            out[:mL] = self.L_theta @ x[:nt] + self.L_gamma @ x[nt:]
        kr.matvec(self.C, self.g_soc, self.off, self.pt, self.gidx, self.phi(x[:nt]),
                  np.ascontiguousarray(x[nt:]), out[mL:])
        return out

    def rmatvec(self, v: np.ndarray) -> np.ndarray:
        """G^T v for v (m, r); returns (n, r)."""
        nt, mL = self.n_theta, self.m_lin
        r = v.shape[1]
        out = np.zeros((self.n, r))
        if mL:
            out[:nt] += self.L_theta.T @ v[:mL]
            out[nt:] += self.L_gammaT @ v[:mL]
        acc = np.zeros((kr.nthreads(), self.z.size, self.nb, r), complex)
        og = np.zeros((self.n_gamma, r))
        kr.rmatvec(self.C, self.g_soc, self.off, self.pt, self.gidx, v[mL:], acc, og)
        out[:nt] += self.from_points(acc.sum(axis=0))
        out[nt:] += og
        return out


def _factored_blocks(problem: ConicProblem):
    """(theta_blocks, [(z, point, C (K, d, nb))] per SOC block) for the solver's layout."""
    socs = [b for b in problem.soc if b.count]
    if factored_rows(problem):
        return problem.theta_blocks, [(b.poly.z, b.poly.point, b.poly.C) for b in socs]
    nt = problem.n_theta
    one = np.ones(1, complex)
    return (tuple((i, 1, 0) for i in range(nt)),
            [(one, np.zeros(b.count, np.int64), b.G.astype(complex)) for b in socs])


def build(problem: ConicProblem, *, passes: int = 3) -> StructuredData:
    """Scale ``problem`` (``problem.scaling.compute_scaling``, as the Clarabel adapter does) and lay it
    out for the solver (module docstring)."""
    nt, ng = problem.n_theta, problem.n_gamma
    blocks, parts = _factored_blocks(problem)
    socs = [(i, b) for i, b in enumerate(problem.soc) if b.count]
    b_start = np.array([b[0] for b in blocks], np.int64)
    b_len = np.array([b[1] for b in blocks], np.int64)
    b_pow = np.array([b[2] for b in blocks], np.int64)
    zpts, zoff, Z, e_min = _points(parts, b_len, b_pow)
    dims, off, pt, C, h_raw, g_raw, gidx = _cone_layout(parts, socs, zoff, len(blocks))
    cone_of_row = np.repeat(np.arange(dims.size), dims)
    gsafe = np.where(gidx >= 0, gidx, 0)

    scaling = compute_scaling(problem, passes=passes)
    d_theta, d_gamma = scaling.d_theta, scaling.d_gamma
    sig = np.concatenate([scaling.cone_scale[i] for i, _ in socs]) if socs else np.ones(0)
    c = np.concatenate([problem.c_theta * d_theta, problem.c_gamma * d_gamma]) * scaling.objective_scale
    L_theta, L_gamma, h_lin, m_zero, lin_members = _linear_rows(problem, scaling)
    soc_members, o = [], 0
    for i, b in socs:
        soc_members.append((i, o, b.count))
        o += b.count

    sig_row = sig[cone_of_row]
    C /= sig_row[:, None]  # C is _cone_layout's own concatenation
    h_soc = h_raw / sig_row
    g_soc = (g_raw * d_gamma[np.repeat(gsafe, dims)] * (np.repeat(gidx, dims) >= 0) / sig_row) if ng else np.zeros_like(h_soc)
    in_cone = np.zeros(ng, dtype=bool)
    in_cone[gidx[gidx >= 0]] = True
    return StructuredData(
        n_theta=nt, n_gamma=ng, c=c, off=off, pt=pt, C=C, h_soc=h_soc, g_soc=g_soc, gidx=gidx, sig=sig,
        z=zpts, b_start=b_start, b_len=b_len, b_pow=b_pow, Z=Z, e_min=e_min,
        L_theta=L_theta, L_gamma=L_gamma, h_lin=h_lin, m_zero=m_zero, free=~in_cone,
        d_theta=d_theta, d_gamma=d_gamma, lin_members=lin_members,
        soc_members=soc_members, scaling=scaling,
    )


def _points(parts, b_len: np.ndarray, b_pow: np.ndarray):
    """The global points (blocks sharing a grid share its array), each grid's offset among them, and the
    table Z of their powers e_min .. 2 max(b_pow + b_len - 1)."""
    zs, zoff, P = [], {}, 0
    for z, _, _ in parts:
        if id(z) not in zoff:
            zoff[id(z)] = P
            zs.append(np.asarray(z, complex))
            P += z.size
    zpts = np.concatenate(zs) if zs else np.ones(1, complex)
    pmax = int((b_pow + b_len - 1).max(initial=0))
    pmin = int(b_pow.min(initial=0))
    e_min, e_max = pmin - pmax, 2 * pmax
    with np.errstate(all="ignore"):
        Z = zpts[:, None] ** np.arange(e_min, e_max + 1)[None, :]
    return zpts, zoff, Z, e_min


def _cone_layout(parts, socs, zoff: dict, nb: int):
    """The flat layout of the second-order cones: dimensions, row offsets, each row's point, its
    coefficients on the factored blocks, the raw h and g, and each cone's gamma index (-1: none)."""
    if not socs:
        z0 = np.zeros(0, np.int64)
        return z0, np.zeros(1, np.int64), z0, np.zeros((0, nb), complex), np.zeros(0), np.zeros(0), z0
    dims = np.concatenate([np.full(b.count, b.dim, np.int64) for _, b in socs])
    off = np.zeros(dims.size + 1, np.int64)
    np.cumsum(dims, out=off[1:])
    pt = np.concatenate([zoff[id(z)] + np.asarray(p, np.int64) for z, p, _ in parts])
    C = np.concatenate([c.reshape(-1, nb) for _, _, c in parts])
    h_raw = np.concatenate([b.h.reshape(-1) for _, b in socs])
    g_raw = np.concatenate([(b.g if b.g is not None else np.zeros_like(b.h)).reshape(-1) for _, b in socs])
    gidx = np.asarray(np.concatenate([b.gamma_index if b.g is not None else np.full(b.count, -1) for _, b in socs]),
                      np.int64)
    has = np.add.reduceat((g_raw != 0).astype(np.int64), off[:-1]) > 0 if dims.size else np.zeros(0, bool)
    return dims, off, pt, C, h_raw, g_raw, np.where(has, gidx, -1)


def _linear_rows(problem: ConicProblem, scaling):
    """The scaled linear rows, equalities first: dense theta part, sparse gamma part, h, the number of
    equalities and (block, first row, rows) per block."""
    d_theta, d_gamma = scaling.d_theta, scaling.d_gamma
    lin_order = [i for i, b in enumerate(problem.linear) if b.kind == "zero" and b.rows] + [
        i for i, b in enumerate(problem.linear) if b.kind == "nonneg" and b.rows
    ]
    lin = [problem.linear[i] for i in lin_order]
    rho = [scaling.row_scale[i] for i in lin_order]
    Lt = [np.asarray(b.G_theta, dtype=float) for b in lin]
    Lg = [sp.csr_matrix(b.G_gamma, dtype=float) for b in lin]
    Lrow = [np.repeat(np.arange(b.rows), np.diff(m.indptr)) for b, m in zip(lin, Lg)]

    def lg_scaled(i):
        """data of diag(1/rho) Lg[i] diag(d_gamma) (same sparsity), without scipy's diagonal products."""
        return Lg[i].data / rho[i][Lrow[i]] * d_gamma[Lg[i].indices]

    if lin:
        L_theta = np.vstack([Lt[i] * d_theta[None, :] / rho[i][:, None] for i in range(len(lin))])
        L_gamma = sp.vstack(
            [sp.csr_matrix((lg_scaled(i), Lg[i].indices, Lg[i].indptr), shape=Lg[i].shape)
             for i in range(len(lin))], format="csr"
        )
        h_lin = np.concatenate([b.h / rho[i] for i, b in enumerate(lin)])
    else:
        L_theta, L_gamma = np.zeros((0, problem.n_theta)), sp.csr_matrix((0, problem.n_gamma))
        h_lin = np.zeros(0)
    m_zero = sum(b.rows for b in lin if b.kind == "zero")
    lin_members, o = [], 0
    for i, b in zip(lin_order, lin):
        lin_members.append((i, o, b.rows))
        o += b.rows
    return L_theta, L_gamma, h_lin, m_zero, lin_members
