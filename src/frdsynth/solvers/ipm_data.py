"""The scaled problem in the layout the structured interior-point method works on.

The diagonal scaling is the one of ``problem.scaling.equilibrate`` (same passes, same formulas), computed
from per-cone column sums, and it is never applied to the big (K, d, n_theta) arrays: the solver keeps
the problem's own G of every SOC block and applies the column scaling d_theta and the cone scaling sigma
on the fly (a scaled copy is 0.8-1.6 GB at N = 10000). Each SOC block is one cone group. Cone vectors are
stored component-major, (d, K) per group, so per-cone operations are a few contiguous length-K array
operations. The slack and dual vectors are flat arrays in the row order

    [zero rows, nonnegative rows, SOC group 1 (d_1 * K_1, component-major), SOC group 2, ...]

and the decision vector is x = (theta, gamma), scaled (x = d * x'), as in ConicProblem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..problem.cones import ConicProblem


def _safe(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, 1.0)


@dataclass
class ConeGroup:
    """The cones of one SOC block. ``G`` (K, d, n_theta) is the block's own, unscaled array: the scaled
    cone k is G_k diag(d_theta) / sig_k. ``h`` and ``g`` (d, K) are scaled; ``gidx`` (K,) the gamma
    entry of each cone (0 with a zero ``g`` column where the cone has none); ``has_gamma`` (K,);
    ``offset`` the position of the group in the flat slack vector; ``block`` its index in problem.soc."""

    dim: int
    G: np.ndarray
    sig: np.ndarray
    h: np.ndarray
    g: np.ndarray
    gidx: np.ndarray
    has_gamma: np.ndarray
    offset: int
    block: int

    @property
    def count(self) -> int:
        return self.G.shape[0]

    @property
    def rows(self) -> int:
        return self.count * self.dim


@dataclass
class StructuredData:
    """The scaled problem. ``c`` (n,); ``groups``; linear rows ``L_theta`` (m_L, n_theta) dense and
    ``L_gamma`` (m_L, n_gamma) CSR, right-hand side ``h_lin``, the first ``m_zero`` of them equalities;
    ``free`` (n_gamma,) marks gamma entries in no cone. ``d_theta``, ``d_gamma``, the groups' ``sig``,
    ``row_scale``, ``obj_scale`` map back to the original problem (see ``problem.scaling``)."""

    n_theta: int
    n_gamma: int
    c: np.ndarray
    groups: list[ConeGroup]
    L_theta: np.ndarray
    L_gamma: sp.csr_matrix
    h_lin: np.ndarray
    m_zero: int
    free: np.ndarray
    d_theta: np.ndarray
    d_gamma: np.ndarray
    row_scale: np.ndarray
    lin_members: list[tuple[int, int, int]]
    obj_scale: float

    @property
    def n(self) -> int:
        return self.n_theta + self.n_gamma

    @property
    def m_lin(self) -> int:
        return self.h_lin.size

    @property
    def m(self) -> int:
        return self.m_lin + sum(gr.rows for gr in self.groups)

    @property
    def degree(self) -> int:
        """Barrier degree: one per nonnegative row and per second-order cone."""
        return self.m_lin - self.m_zero + sum(gr.count for gr in self.groups)

    @property
    def nbytes(self) -> int:
        """Bytes this object allocated (the cone coefficient arrays G are the problem's, shared)."""
        return sum(gr.h.nbytes + gr.g.nbytes + gr.sig.nbytes for gr in self.groups)

    def h_flat(self) -> np.ndarray:
        return np.concatenate([self.h_lin] + [gr.h.ravel() for gr in self.groups])

    def cone_view(self, v: np.ndarray, gr: ConeGroup) -> np.ndarray:
        """The rows of group ``gr`` of a flat (m, ...) array as (d, K, ...), a view."""
        return v[self.m_lin + gr.offset : self.m_lin + gr.offset + gr.rows].reshape(
            (gr.dim, gr.count) + v.shape[1:]
        )

    # ---- the scaled constraint matrix (s = h - G x): products with columns of vectors ----------------
    def matvec(self, x: np.ndarray) -> np.ndarray:
        """G x for x (n, r); returns (m, r)."""
        nt, mL = self.n_theta, self.m_lin
        out = np.empty((self.m, x.shape[1]))
        th, ga = self.d_theta[:, None] * x[:nt], x[nt:]
        if mL:
            out[:mL] = self.L_theta @ x[:nt] + self.L_gamma @ ga
        for gr in self.groups:
            y = (gr.G.reshape(gr.rows, nt) @ th).reshape(gr.count, gr.dim, -1)
            v = self.cone_view(out, gr)
            np.divide(y.transpose(1, 0, 2), gr.sig[None, :, None], out=v)
            if gr.has_gamma.any():
                v += gr.g[:, :, None] * ga[gr.gidx][None, :, :]
        return out

    def rmatvec(self, z: np.ndarray) -> np.ndarray:
        """G^T z for z (m, r); returns (n, r)."""
        nt, mL = self.n_theta, self.m_lin
        out = np.zeros((self.n, z.shape[1]))
        if mL:
            out[:nt] += self.L_theta.T @ z[:mL]
            out[nt:] += self.L_gamma.T @ z[:mL]
        acc = np.zeros((nt, z.shape[1]))
        for gr in self.groups:
            zc = self.cone_view(z, gr)
            zk = np.ascontiguousarray((zc / gr.sig[None, :, None]).transpose(1, 0, 2))
            acc += gr.G.reshape(gr.rows, nt).T @ zk.reshape(gr.rows, -1)
            self.add_gamma_part(out[nt:], gr, zc)
        out[:nt] += self.d_theta[:, None] * acc
        return out

    @staticmethod
    def add_gamma_part(out_gamma: np.ndarray, gr: ConeGroup, zc: np.ndarray) -> None:
        """out_gamma[gidx] += g . z per cone (each gamma entry is in at most one cone)."""
        if not gr.has_gamma.any():
            return
        w = np.einsum("dk,dkr->kr", gr.g, zc)
        idx = gr.gidx[gr.has_gamma]
        out_gamma[idx] += w[gr.has_gamma]


def build(problem: ConicProblem, *, passes: int = 3) -> StructuredData:
    """Scale ``problem`` like ``equilibrate`` and merge its SOC blocks by dimension."""
    nt, ng = problem.n_theta, problem.n_gamma
    soc = [b for b in problem.soc]
    lin_order = [i for i, b in enumerate(problem.linear) if b.kind == "zero" and b.rows] + [
        i for i, b in enumerate(problem.linear) if b.kind == "nonneg" and b.rows
    ]
    lin = [problem.linear[i] for i in lin_order]
    # per-cone column sums of squares: the row and column norms of every scaled version follow from these
    Q = [np.einsum("kdn,kdn->kn", b.G, b.G) for b in soc]
    gq = [np.einsum("kd,kd->k", b.g, b.g) if b.g is not None else None for b in soc]
    Lt = [np.asarray(b.G_theta, dtype=float) for b in lin]
    Lg = [sp.csr_matrix(b.G_gamma, dtype=float) for b in lin]
    d_theta, d_gamma = np.ones(nt), np.ones(ng)
    sig = [np.ones(b.count) for b in soc]
    rho = [np.ones(b.rows) for b in lin]
    for _ in range(passes):
        for i, b in enumerate(soc):
            size2 = (Q[i] @ d_theta**2) / sig[i] ** 2 / b.dim
            if gq[i] is not None:
                size2 = size2 + gq[i] * d_gamma[b.gamma_index] ** 2 / sig[i] ** 2 / b.dim
            sig[i] = sig[i] * _safe(np.sqrt(size2))
        for i in range(len(lin)):
            rt = Lt[i] * d_theta[None, :] / rho[i][:, None]
            rg = sp.diags(1 / rho[i]) @ Lg[i] @ sp.diags(d_gamma)
            size = np.sqrt(np.sum(rt**2, axis=1) + np.asarray(rg.multiply(rg).sum(axis=1)).ravel())
            rho[i] = rho[i] * _safe(size)
        col_t, cnt_t, col_g = np.zeros(nt), 0, np.zeros(ng)
        for i, b in enumerate(soc):
            col_t += (Q[i] / sig[i][:, None] ** 2).sum(axis=0) * d_theta**2
            cnt_t += b.count * b.dim
            if gq[i] is not None:
                np.add.at(col_g, b.gamma_index, gq[i] * d_gamma[b.gamma_index] ** 2 / sig[i] ** 2)
        for i in range(len(lin)):
            rt = Lt[i] * d_theta[None, :] / rho[i][:, None]
            rg = sp.diags(1 / rho[i]) @ Lg[i] @ sp.diags(d_gamma)
            col_t += np.sum(rt**2, axis=0)
            cnt_t += lin[i].rows
            col_g += np.asarray(rg.multiply(rg).sum(axis=0)).ravel()
        d_theta = d_theta / _safe(np.sqrt(col_t / max(cnt_t, 1)))
        d_gamma = d_gamma / _safe(np.sqrt(col_g))
    del Q
    c = np.concatenate([problem.c_theta * d_theta, problem.c_gamma * d_gamma])
    cmax = np.abs(c).max(initial=0.0)
    obj_scale = 1.0 / cmax if cmax > 0 else 1.0
    c = c * obj_scale

    # linear rows, equalities first
    if lin:
        L_theta = np.vstack([Lt[i] * d_theta[None, :] / rho[i][:, None] for i in range(len(lin))])
        L_gamma = sp.vstack(
            [sp.diags(1 / rho[i]) @ Lg[i] @ sp.diags(d_gamma) for i in range(len(lin))], format="csr"
        )
        h_lin = np.concatenate([b.h / rho[i] for i, b in enumerate(lin)])
        row_scale = np.concatenate(rho)
    else:
        L_theta, L_gamma = np.zeros((0, nt)), sp.csr_matrix((0, ng))
        h_lin, row_scale = np.zeros(0), np.zeros(0)
    m_zero = sum(b.rows for b in lin if b.kind == "zero")
    lin_members, off = [], 0
    for i, b in zip(lin_order, lin):
        lin_members.append((i, off, b.rows))
        off += b.rows

    # one cone group per SOC block; G stays the problem's own array
    groups, offset = [], 0
    in_cone = np.zeros(ng, dtype=bool)
    for i, b in enumerate(soc):
        if not b.count:
            continue
        K, dim = b.count, b.dim
        G = np.ascontiguousarray(b.G, dtype=float)
        h = np.ascontiguousarray((b.h / sig[i][:, None]).T)
        g = np.zeros((dim, K))
        gidx = np.zeros(K, dtype=np.int64)
        has = np.zeros(K, dtype=bool)
        if b.g is not None:
            g[...] = (b.g * (d_gamma[b.gamma_index] / sig[i])[:, None]).T
            gidx[...] = b.gamma_index
            has[...] = np.any(b.g != 0, axis=1)
        in_cone[gidx[has]] = True
        groups.append(ConeGroup(dim, G, sig[i], h, g, gidx, has, offset, i))
        offset += K * dim
    return StructuredData(
        n_theta=nt,
        n_gamma=ng,
        c=c,
        groups=groups,
        L_theta=L_theta,
        L_gamma=L_gamma,
        h_lin=h_lin,
        m_zero=m_zero,
        free=~in_cone,
        d_theta=d_theta,
        d_gamma=d_gamma,
        row_scale=row_scale,
        lin_members=lin_members,
        obj_scale=obj_scale,
    )
