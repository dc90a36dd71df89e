"""The Newton systems of the structured IPM: arrow elimination onto a small dense system.

With x = (theta, gamma) and W the NT scaling, the Newton system is

    [ 0   G^T ] [dx]   [r1]
    [ G  -W^2 ] [dz] = [r3].

dz = W^{-2} (G dx - r3) on the cone rows leaves H dx + G_L^T dz_L = r1 + G_c^T W_c^{-2} r3_c with
H = G_c^T W_c^{-2} G_c and the linear rows G_L dx - W_L^2 dz_L = r3_L bordering it. Every gamma entry sits
in at most one cone, so the gamma block of H is diagonal (Dg = a_k + delta, a_k = g_k^T W_k^{-2} g_k) and
is eliminated cone by cone: the theta block becomes sum_k G_k^T H_k G_k with
H_k = W_k^{-2} - q_k q_k^T, q_k = W_k^{-2} g_k / sqrt(a_k + delta) (zero for cones without gamma), and
the coupling B (one row q_k' = (W_k^{-2} g_k)^T G_k per gamma) stays as an operator.

In the factored form of the cone rows (``ipm_data``) sum_k G_k^T H_k G_k needs no (rows x n_theta)
array: per cone, the kernel ``reduced_weights`` adds to its evaluation point the numbers
U = sum_ab H_ab C_a C_b and V = sum_ab H_ab C_a conj(C_b) of every pair of theta blocks; then, with
Re(x) Re(y) = Re(x y + x conj(y)) / 2 and |z| = 1,

    entry (start_u + i, start_v + j) = Re( sum_p U_p z_p^(e_u + e_v) + V_p z_p^(e_u - e_v) ) / 2,

e_u = power_u + i, e_v = power_v + j: two power sums over the points. The work per cone is a few dozen
complex products, independent of the controller order, against (rows x n_theta^2) for a dense SYRK.

What remains is a dense symmetric system in (theta, free gamma, linear rows), with a small
regularisation delta on the primal diagonal and -delta on the equality rows, factorised by LU and
corrected by iterative refinement against the unregularised matrix.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from . import ipm_kernels as kr
from .ipm_data import StructuredData


class KKTSystem:
    """Factorise once per iteration (``factor``), then ``solve`` for any number of right-hand sides."""

    def __init__(self, data: StructuredData, *, delta: float = 1e-9, refine_steps: int = 1) -> None:
        self.data = data
        self.delta = delta
        self.refine_steps = refine_steps
        nb, P = data.nb, data.z.size
        iu = np.triu_indices(nb)
        self.pair1, self.pair2 = iu[0].astype(np.int64), iu[1].astype(np.int64)
        npair = self.pair1.size
        self.AU = np.zeros((kr.nthreads(), P, npair), complex)
        self.AV = np.zeros((kr.nthreads(), P, npair), complex)
        self.Bc = np.zeros((data.n_cones, nb), complex)
        self.JU = np.empty((data.n_cones, npair), complex)
        self.JV = np.empty((data.n_cones, npair), complex)
        kr.j_gram(data.C, data.off, self.pair1, self.pair2, self.JU, self.JV)
        self.Dg = np.ones(data.n_gamma)
        self.free_idx = np.flatnonzero(data.free)
        # the linear rows' gamma part, dense on the rows and gamma entries it touches (few rows: the H2
        # constraints' sums, one row each; scipy's sparse products cost more in overhead than in work here)
        Lg = sp.csr_matrix(data.L_gamma)
        self.lg_cols = np.unique(Lg.indices)
        self.lg_rows = np.flatnonzero(np.diff(Lg.indptr) > 0)
        self.Lgd = Lg[self.lg_rows][:, self.lg_cols].toarray()
        self.Lf = Lg[:, self.free_idx].toarray()
        self.gcones = np.flatnonzero(data.gidx >= 0)
        self.cone_gamma = ~data.free
        # index tables of the power sums, per block pair
        self._pair_idx = []
        for u, v in zip(self.pair1, self.pair2):
            i = np.arange(data.b_len[u])[:, None]
            j = np.arange(data.b_len[v])[None, :]
            eu = data.b_pow[u] + data.b_pow[v] + i + j - data.e_min
            ev = data.b_pow[u] - data.b_pow[v] + i - j - data.e_min
            self._pair_idx.append((eu, ev))
        self.w = np.zeros(data.m_soc)
        self.eta = np.ones(data.n_cones)
        self.wl2 = np.zeros(data.m_lin)

    @property
    def workspace_bytes(self) -> int:
        return self.AU.nbytes + self.AV.nbytes + self.Bc.nbytes + self.JU.nbytes + self.JV.nbytes

    # ------------------------------------------------------------------------------------------------
    def factor(self, w: np.ndarray, eta: np.ndarray, wl2: np.ndarray) -> None:
        """Form and factorise the reduced matrix for the cone scalings (w, eta) and the linear rows'
        W^2 diagonal ``wl2`` (0 on equality rows)."""
        data, delta = self.data, self.delta
        self.w, self.eta, self.wl2 = w, eta, wl2
        self.AU.fill(0.0)
        self.AV.fill(0.0)
        self.Dg.fill(1.0)
        kr.reduced_weights(data.C, data.g_soc, data.off, data.pt, data.gidx, w, eta, delta,
                           self.pair1, self.pair2, self.JU, self.JV, self.AU, self.AV, self.Bc, self.Dg)
        mU = self.AU.sum(axis=0).T @ data.Z  # (npair, E)
        mV = self.AV.sum(axis=0).T @ data.Z
        nt = data.n_theta
        S = np.empty((nt, nt))
        for t, (u, v) in enumerate(zip(self.pair1, self.pair2)):
            eu, ev = self._pair_idx[t]
            blk = 0.5 * np.real(mU[t][eu] + mV[t][ev])
            su, sv = data.b_start[u], data.b_start[v]
            S[su : su + data.b_len[u], sv : sv + data.b_len[v]] = blk
            if u != v:
                S[sv : sv + data.b_len[v], su : su + data.b_len[u]] = blk.T
        S *= np.outer(data.d_theta, data.d_theta)
        self.Dg[data.free] = 1.0
        self.Dinv = np.where(self.cone_gamma, 1.0 / self.Dg, 0.0)
        self._assemble(S)

    # ---- the coupling block B (n_gamma x n_theta) as an operator ----------------------------------------
    def B_times(self, th: np.ndarray) -> np.ndarray:
        out = np.zeros((self.data.n_gamma, th.shape[1]))
        kr.gamma_rows_matvec(self.Bc, self.data.pt, self.data.gidx, self.gcones, self.data.phi(th), out,
                             kr.nthreads())
        return out

    def BT_times(self, v: np.ndarray) -> np.ndarray:
        data = self.data
        acc = np.zeros((kr.nthreads(), data.z.size, data.nb, v.shape[1]), complex)
        kr.gamma_rows_rmatvec(self.Bc, data.pt, data.gidx, self.gcones, v, acc)
        return data.from_points(acc.sum(axis=0))

    def _assemble(self, S: np.ndarray) -> None:
        data, delta = self.data, self.delta
        nt, f, mL = data.n_theta, self.free_idx.size, data.m_lin
        nd = nt + f + mL
        M = np.zeros((nd, nd))
        M[:nt, :nt] = S + delta * np.eye(nt)
        M[nt : nt + f, nt : nt + f] = delta * np.eye(f)
        if mL:
            Td = self.Lgd * self.Dinv[self.lg_cols][None, :]  # (the rows lg_rows)
            self.Td = Td
            TB = np.zeros((mL, nt))
            rows = self.lg_rows
            if rows.size:
                V = np.zeros((data.n_gamma, rows.size))
                V[self.lg_cols] = Td.T
                TB[rows] = self.BT_times(V).T
            ML = data.L_theta - TB
            M[nt + f :, :nt] = ML
            M[:nt, nt + f :] = ML.T
            M[nt + f :, nt : nt + f] = self.Lf
            M[nt : nt + f, nt + f :] = self.Lf.T
            reg = self.wl2.copy()
            reg[: data.m_zero] += delta
            M[nt + f :, nt + f :] = -np.diag(reg)
            M[nt + f + rows[:, None], nt + f + rows[None, :]] -= Td @ self.Lgd.T
        self.M = M
        self.lu = sla.lu_factor(M, check_finite=False)
        self.reg_primal = delta
        self.reg_lin = np.zeros(mL)
        self.reg_lin[: data.m_zero] = delta

    # ------------------------------------------------------------------------------------------------
    def _solve_reg(self, rx: np.ndarray, rl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        data = self.data
        nt, f = data.n_theta, self.free_idx.size
        rt, rg = rx[:nt], rx[nt:]
        dr = self.Dinv[:, None] * rg
        rll = rl.copy()
        if self.lg_rows.size:
            rll[self.lg_rows] -= self.Td @ rg[self.lg_cols]
        rhs = np.concatenate([rt - self.BT_times(dr), rg[self.free_idx], rll])
        sol = sla.lu_solve(self.lu, rhs, check_finite=False)
        dth, dzl = sol[:nt], sol[nt + f :]
        back = rg - self.B_times(dth)
        if self.lg_rows.size:
            back[self.lg_cols] -= self.Lgd.T @ dzl[self.lg_rows]
        dga = self.Dinv[:, None] * back
        dga[self.free_idx] = sol[nt : nt + f]
        return np.concatenate([dth, dga]), dzl

    def solve_reduced(self, rx: np.ndarray, rl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dx, dz_L) with H dx + G_L^T dz_L = rx, G_L dx - W_L^2 dz_L = rl; rx (n, r), rl (m_L, r).

        Iterative refinement against the unregularised matrix: after an exact solve with the
        regularised one, the residual is diag(delta, -delta) times the last correction."""
        dx, dzl = self._solve_reg(rx, rl)
        ex, el = dx, dzl
        for _ in range(self.refine_steps):
            ex, el = self._solve_reg(self.reg_primal * ex, -self.reg_lin[:, None] * el)
            dx += ex
            dzl += el
            if np.abs(ex).max(initial=0.0) <= 1e-12 * np.abs(dx).max(initial=0.0):
                break
        return dx, dzl

    def w_inv_sq(self, v: np.ndarray) -> np.ndarray:
        """W^{-2} v on the cone rows of a flat (m, r) array (same memory order); zero on the linear rows."""
        mL = self.data.m_lin
        out = np.empty_like(v)
        out[:mL] = 0.0
        kr.apply_w_inv_sq(self.w, self.eta, self.data.off, v[mL:], out[mL:], kr.nthreads())
        return out

    def solve(self, r1: np.ndarray, r3: np.ndarray | None, *, pre: np.ndarray | None = None,
              w2r3: np.ndarray | None = None, r3_lin: np.ndarray | None = None):
        """Solve the Newton system for r1 (n, r), r3 (m, r). ``pre`` = G_c^T W_c^{-2} r3_c and ``w2r3`` =
        W_c^{-2} r3_c (zero on the linear rows) if already known; then r3 may be None and only its
        linear rows ``r3_lin`` are given. Returns dx (n, r), dz (m, r) and G dx (m, r), the last two
        column-major (each column contiguous)."""
        data = self.data
        mL = data.m_lin
        if w2r3 is None:
            w2r3 = self.w_inv_sq(r3)
        if r3_lin is None:
            r3_lin = r3[:mL]
        if pre is None:
            pre = data.rmatvec(w2r3)
        dx, dzl = self.solve_reduced(r1 - pre, -r3_lin)
        gdx = data.matvec(dx, order="F")
        dz = self.w_inv_sq(gdx)
        dz += w2r3
        dz[:mL] = dzl
        return dx, dz, gdx
