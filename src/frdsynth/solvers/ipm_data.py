"""The scaled problem in the layout the structured interior-point method works on.

The SOC blocks of a ConicProblem are merged into one group per cone dimension (d = 3 and d = 4 in the
synthesis), scaled once while they are copied, so the solver holds exactly one scaled copy of the big
coefficient arrays. Within a group everything is stored component-major, G as (d, K, n_theta) and cone
vectors as (d, K): every per-cone operation is then a handful of contiguous length-K array operations
(the cone-major (K, d) layout made them strided and about twice as slow). The slack and dual vectors are
flat arrays in the row order

    [zero rows, nonnegative rows, SOC group 1 (d_1 * K_1, component-major), SOC group 2, ...]

and the decision vector is x = (theta, gamma) as in ConicProblem. The diagonal scaling is the one of
``problem.scaling.equilibrate`` (same passes, same formulas), computed from per-cone column sums instead of
intermediate scaled copies, because at N = 10000 every copy of G is 0.8-1.5 GB.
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
    """All cones of one dimension. ``G`` (d, K, n_theta), ``h`` and ``g`` (d, K) scaled; ``gidx`` (K,)
    the gamma entry of each cone (0 with a zero ``g`` row where the cone has none); ``has_gamma`` (K,);
    ``offset`` the position of the group in the flat slack vector; ``members`` the (block index, first
    cone, count) of every original block merged into it."""

    dim: int
    G: np.ndarray
    h: np.ndarray
    g: np.ndarray
    gidx: np.ndarray
    has_gamma: np.ndarray
    offset: int
    members: list[tuple[int, int, int]]

    @property
    def count(self) -> int:
        return self.G.shape[1]

    @property
    def rows(self) -> int:
        return self.count * self.dim


@dataclass
class StructuredData:
    """The scaled problem. ``c`` (n,); ``groups``; linear rows ``L_theta`` (m_L, n_theta) dense and
    ``L_gamma`` (m_L, n_gamma) CSR, right-hand side ``h_lin``, the first ``m_zero`` of them equalities;
    ``free`` (n_gamma,) marks gamma entries in no cone. ``d_theta``, ``d_gamma``, ``cone_scale``,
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
    cone_scale: list[np.ndarray]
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
        return sum(gr.G.nbytes + gr.h.nbytes + gr.g.nbytes for gr in self.groups)

    def h_flat(self) -> np.ndarray:
        return np.concatenate([self.h_lin] + [gr.h.ravel() for gr in self.groups])

    def cone_view(self, v: np.ndarray, gr: ConeGroup) -> np.ndarray:
        """The rows of group ``gr`` of a flat (m, ...) array as (d, K, ...), a view."""
        return v[self.m_lin + gr.offset : self.m_lin + gr.offset + gr.rows].reshape(
            (gr.dim, gr.count) + v.shape[1:]
        )

    # ---- the constraint matrix (s = h - G x): products with columns of vectors -------------------
    def matvec(self, x: np.ndarray) -> np.ndarray:
        """G x for x (n, r); returns (m, r)."""
        nt = self.n_theta
        out = np.empty((self.m, x.shape[1]))
        th, ga = x[:nt], x[nt:]
        if self.m_lin:
            out[: self.m_lin] = self.L_theta @ th + self.L_gamma @ ga
        for gr in self.groups:
            v = self.cone_view(out, gr)
            v[...] = (gr.G.reshape(gr.rows, nt) @ th).reshape(gr.dim, gr.count, -1)
            if gr.has_gamma.any():
                v += gr.g[:, :, None] * ga[gr.gidx][None, :, :]
        return out

    def rmatvec(self, z: np.ndarray) -> np.ndarray:
        """G^T z for z (m, r); returns (n, r)."""
        nt = self.n_theta
        out = np.zeros((self.n, z.shape[1]))
        if self.m_lin:
            zl = z[: self.m_lin]
            out[:nt] += self.L_theta.T @ zl
            out[nt:] += self.L_gamma.T @ zl
        for gr in self.groups:
            zc = self.cone_view(z, gr)
            out[:nt] += gr.G.reshape(gr.rows, nt).T @ zc.reshape(gr.rows, -1)
            self.add_gamma_part(out[nt:], gr, zc)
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

    # SOC groups, one scaled copy
    groups, offset = [], 0
    in_cone = np.zeros(ng, dtype=bool)
    for dim in sorted({b.dim for b in soc if b.count}):
        idx = [i for i, b in enumerate(soc) if b.dim == dim and b.count]
        K = sum(soc[i].count for i in idx)
        G = np.empty((dim, K, nt))
        h = np.empty((dim, K))
        g = np.zeros((dim, K))
        gidx = np.zeros(K, dtype=np.int64)
        has = np.zeros(K, dtype=bool)
        members, a = [], 0
        for i in idx:
            b = soc[i]
            e = a + b.count
            for j in range(dim):
                np.multiply(b.G[:, j, :], d_theta[None, :], out=G[j, a:e])
                G[j, a:e] /= sig[i][:, None]
            h[:, a:e] = (b.h / sig[i][:, None]).T
            if b.g is not None:
                g[:, a:e] = (b.g * (d_gamma[b.gamma_index] / sig[i])[:, None]).T
                gidx[a:e] = b.gamma_index
                has[a:e] = np.any(b.g != 0, axis=1)
            members.append((i, a, b.count))
            a = e
        in_cone[gidx[has]] = True
        groups.append(ConeGroup(dim, G, h, g, gidx, has, offset, members))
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
        cone_scale=sig,
        row_scale=row_scale,
        lin_members=lin_members,
        obj_scale=obj_scale,
    )
