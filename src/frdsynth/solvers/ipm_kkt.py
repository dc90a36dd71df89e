"""The Newton system of the structured interior-point method.

With the NT scalings fixed, every step solves

    G^T dz            = r1          (n rows)
    -G dx + W^2 dz    = r3          (m rows; W = 0 on equality rows)

Cone rows are eliminated first, dz_c = W_c^{-2} (r3_c + G_c dx), leaving H dx + G_L^T dz_L = r1 - G_c^T
W_c^{-2} r3_c with H = G_c^T W_c^{-2} G_c and the few linear rows kept as a border. H has arrow structure:
a dense theta block, a diagonal gamma block (each gamma entry in at most one cone) and one theta column per
gamma entry. Eliminating gamma cone by cone turns cone k's contribution to the theta block into
X_k^T X_k with X_k = (I - beta_k ghat ghat^T) W_k^{-1} G_k, ghat = W_k^{-1} g_k: the scalar Schur
complement written as a symmetric square root so the theta block is one SYRK over a (sum K d, n_theta)
array, accumulated in chunks of cones (no (K, d, n, n) array is ever formed). What remains is a dense
system in (theta, gamma entries in no cone, linear-row duals) of a few dozen to a few hundred unknowns,
factorised by LU. A static regularisation delta (primal +delta, equality rows -delta) keeps it
nonsingular; iterative refinement on the reduced system removes its bias.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg.blas import dsyrk

from .ipm_cones import NTScaling
from .ipm_data import StructuredData

_CHUNK_BYTES = 2**20  # per-chunk temporaries stay in cache (measured: 1-2 MB best, 8 MB 40 % slower)


class _GroupFactors:
    """Per-cone d x d matrices A_k, (K, d, d), with X_k = (I - beta ghat ghat^T) W^{-1} G'_k = A_k G_k
    diag(d_theta) for one group, G'_k = G_k diag(d_theta) / sig_k the scaled cone:

        A_k = diag(c0) + c1 Ju^T - bg v^T,

    W^{-1} = (-J + Ju Ju^T / (1 + w_0)) / eta, Ju = J (w + e); c0 = -J / (eta sig), c1 = Ju / (eta sig
    (1 + w_0)); ghat = W^{-1} g, v = W^{-1} ghat / sig, bg = beta ghat. ``V`` (K, 1, d) holds v^T, whose
    product with G_k is the theta column of the cone's gamma entry (before diag(d_theta)). X_k and that
    column are then one batched matrix product each (``np.matmul`` over cones: 10x faster than d
    multiply-adds of (K, n_theta) arrays, measured)."""

    def __init__(self, gr, sc: NTScaling, delta: float) -> None:
        K, d = gr.count, gr.dim
        w0 = sc.w[0]
        f = 1.0 / (sc.eta * gr.sig)
        Ju = -sc.w
        Ju[0] = 1.0 + w0
        c1 = Ju * (f / (1.0 + w0))
        A = np.multiply(c1.T[:, :, None], Ju.T[:, None, :])
        diag = A.reshape(K, d * d)[:, :: d + 1]
        diag[:, 0] -= f
        diag[:, 1:] += f[:, None]
        self.with_gamma = bool(gr.has_gamma.any())
        if self.with_gamma:
            ghat = sc.apply_inv(gr.g)
            self.a = np.einsum("dk,dk->k", ghat, ghat)
            with np.errstate(divide="ignore", invalid="ignore"):
                beta = np.where(self.a > 0, (1.0 - np.sqrt(delta / (self.a + delta))) / self.a, 0.0)
            vT = np.ascontiguousarray((sc.apply_inv(ghat) / gr.sig).T)
            bg = beta * ghat
            A -= np.multiply(bg.T[:, :, None], vT[:, None, :])
            self.V = vT[:, None, :]
        self.A = A

class KKTSystem:
    """Factorise once per iteration (``factor``), then ``solve`` for any number of right-hand sides."""

    def __init__(self, data: StructuredData, *, delta: float = 1e-9, refine_steps: int = 1) -> None:
        self.data = data
        self.delta = delta
        self.refine_steps = refine_steps
        nt, ng = data.n_theta, data.n_gamma
        self.B = np.zeros((ng, nt))
        self.Dg = np.ones(ng)
        self.free_idx = np.flatnonzero(data.free)
        self.cone_gamma = ~data.free
        maxdim = max((gr.dim for gr in data.groups), default=1)
        self.chunk = max(128, _CHUNK_BYTES // (8 * maxdim * max(nt, 1)))
        self._X = np.empty(self.chunk * maxdim * nt)
        self._b = np.empty(self.chunk * nt)
        # groups whose cones all carry gamma entries g0, g0 + 1, ...: their rows of B are written in place
        self._gamma_range = {}
        for gr in data.groups:
            if gr.count and gr.has_gamma.all() and np.array_equal(gr.gidx, gr.gidx[0] + np.arange(gr.count)):
                self._gamma_range[id(gr)] = int(gr.gidx[0])
        self.scalings: list[NTScaling] = []
        self.wl2 = np.zeros(data.m_lin)

    @property
    def workspace_bytes(self) -> int:
        return self.B.nbytes + self._X.nbytes + self._b.nbytes

    # ------------------------------------------------------------------------------------------------
    def _chunk(self, S, gr, f: _GroupFactors, lo: int, hi: int, lc, out):
        """Add chunk [lo, hi) of group ``gr`` to S (Xraw^T Xraw), B and ``out`` (Graw^T lc)."""
        nt, d, k = self.data.n_theta, gr.dim, hi - lo
        Gc = gr.G[lo:hi]
        X = self._X[: d * k * nt].reshape(k, d, nt)
        np.matmul(f.A[lo:hi], Gc, out=X)
        S = dsyrk(1.0, X.reshape(k * d, nt).T, beta=1.0, c=S, trans=0, lower=0, overwrite_c=1)
        if f.with_gamma:
            g0 = self._gamma_range.get(id(gr))
            if g0 is not None:  # the group's gamma entries are one contiguous range: write B in place
                np.einsum("kd,kdn->kn", f.V[lo:hi, 0], Gc, out=self.B[g0 + lo : g0 + hi])
            else:
                b = self._b[: k * nt].reshape(k, nt)
                np.einsum("kd,kdn->kn", f.V[lo:hi, 0], Gc, out=b)
                has = gr.has_gamma[lo:hi]
                self.B[gr.gidx[lo:hi][has]] = b[has]
        if lc is not None:
            out += Gc.reshape(k * d, nt).T @ lc[lo:hi].reshape(k * d, -1)
        return S

    def factor(self, scalings: list[NTScaling], wl2: np.ndarray, left: np.ndarray | None = None) -> np.ndarray | None:
        """Form and factorise the reduced matrix for cone scalings ``scalings`` (one per group) and
        linear-row W^2 diagonal ``wl2`` (0 on equality rows). If ``left`` (m, r) is given, return
        G^T left (n, r), computed in the same pass over the cone data."""
        data, delta = self.data, self.delta
        nt = data.n_theta
        self.scalings, self.wl2 = scalings, wl2
        S = np.zeros((nt, nt), order="F")
        out = None if left is None else np.zeros((data.n, left.shape[1]))
        acc = None if left is None else np.zeros((nt, left.shape[1]))
        for gr, sc in zip(data.groups, scalings):
            f = _GroupFactors(gr, sc, delta)
            lc = None
            if left is not None:
                # cone-major copy of left / sig, to meet G's (K, d, n) rows
                lc = np.ascontiguousarray((data.cone_view(left, gr) / gr.sig[None, :, None]).transpose(1, 0, 2))
            for lo in range(0, gr.count, self.chunk):
                S = self._chunk(S, gr, f, lo, min(gr.count, lo + self.chunk), lc, acc)
            if f.with_gamma:
                self.Dg[gr.gidx[gr.has_gamma]] = f.a[gr.has_gamma] + delta
            if left is not None:
                data.add_gamma_part(out[nt:], gr, data.cone_view(left, gr))
        if left is not None:
            out[:nt] += data.d_theta[:, None] * acc
            if data.m_lin:
                out[:nt] += data.L_theta.T @ left[: data.m_lin]
                out[nt:] += data.L_gamma.T @ left[: data.m_lin]
        self.B *= data.d_theta  # rows were written unscaled (Xraw); rows of no cone stay zero
        S = np.triu(S) + np.triu(S, 1).T
        S *= np.outer(data.d_theta, data.d_theta)
        self.Dg[data.free] = 1.0
        self.Dinv = np.where(self.cone_gamma, 1.0 / self.Dg, 0.0)
        self._assemble(S)
        return out

    def _assemble(self, S: np.ndarray) -> None:
        data, delta = self.data, self.delta
        nt, f, mL = data.n_theta, self.free_idx.size, data.m_lin
        nd = nt + f + mL
        M = np.zeros((nd, nd))
        M[:nt, :nt] = S + delta * np.eye(nt)
        M[nt : nt + f, nt : nt + f] = delta * np.eye(f)
        if mL:
            T = sp.csr_matrix(data.L_gamma @ sp.diags(self.Dinv))
            self.T = T
            TB = np.asarray(T @ self.B)
            ML = data.L_theta - TB
            M[nt + f :, :nt] = ML
            M[:nt, nt + f :] = ML.T
            Lf = data.L_gamma[:, self.free_idx].toarray()
            M[nt + f :, nt : nt + f] = Lf
            M[nt : nt + f, nt + f :] = Lf.T
            reg = self.wl2.copy()
            reg[: data.m_zero] += delta
            M[nt + f :, nt + f :] = -np.diag(reg) - (T @ data.L_gamma.T).toarray()
        self.M = M
        self.lu = sla.lu_factor(M, check_finite=False)
        # the diagonal difference between the regularised and the true reduced matrices
        self.reg_primal = delta
        self.reg_lin = np.zeros(mL)
        self.reg_lin[: data.m_zero] = delta

    # ------------------------------------------------------------------------------------------------
    def _solve_reg(self, rx: np.ndarray, rl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        data = self.data
        nt, f = data.n_theta, self.free_idx.size
        rt, rg = rx[:nt], rx[nt:]
        dr = self.Dinv[:, None] * rg
        rhs = np.concatenate([rt - self.B.T @ dr, rg[self.free_idx], rl - (self.T @ rg if data.m_lin else rl)])
        sol = sla.lu_solve(self.lu, rhs, check_finite=False)
        dth, dzl = sol[:nt], sol[nt + f :]
        back = rg - self.B @ dth
        if data.m_lin:
            back -= data.L_gamma.T @ dzl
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

    def solve(self, r1: np.ndarray, r3: np.ndarray, *, pre: np.ndarray | None = None):
        """Solve the Newton system for r1 (n, r), r3 (m, r). ``pre`` = G_c^T W_c^{-2} r3_c if already
        known (cone rows only). Returns dx (n, r), dz (m, r) and G dx (m, r)."""
        data = self.data
        mL = data.m_lin
        w2r3 = np.zeros_like(r3)
        for gr, sc in zip(data.groups, self.scalings):
            data.cone_view(w2r3, gr)[...] = sc.apply_inv_sq(data.cone_view(r3, gr))
        if pre is None:
            pre = self.rmatvec(w2r3)
        dx, dzl = self.solve_reduced(r1 - pre, -r3[:mL])
        gdx = self.matvec(dx)
        dz = w2r3
        dz[:mL] = dzl
        for gr, sc in zip(data.groups, self.scalings):
            data.cone_view(dz, gr)[...] += sc.apply_inv_sq(data.cone_view(gdx, gr))
        return dx, dz, gdx

    def matvec(self, x: np.ndarray) -> np.ndarray:
        return self.data.matvec(x)

    def rmatvec(self, z: np.ndarray) -> np.ndarray:
        return self.data.rmatvec(z)
