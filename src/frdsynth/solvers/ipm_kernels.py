"""Compiled per-cone kernels of the structured interior-point method (numba).

Measured before this module existed: with every cone operation a few numpy calls on (d, K) arrays, an
iteration made about 200 passes over the cone data, and at N = 10000 (720k cones) that cost about 1 s an
iteration, more than the reduced-matrix work itself. Each kernel here is one pass over the cones.

Layout (``ipm_data``): the second-order cones are stored one after another ("cone-major"): cone k has
dimension ``dim[k]`` and rows ``off[k] .. off[k + 1]`` of every slack-sized vector. A cone's rows in the
constraint matrix are factored (``problem.cones.PolyRows``): row r of cone k is Re(C[r, beta] z^e) over the
theta blocks beta, with z the cone's evaluation point ``pt[k]``; C is already divided by the cone's scale.

Nesterov-Todd scaling of a pair (s, z) (CVXOPT's coneprog notes, ECOS): W = eta Wbar with
Wbar = [[w0, w1^T], [w1, I + w1 w1^T / (1 + w0)]], w^T J w = 1, J = diag(1, -1, ..., -1), so that
W z = W^{-1} s = lambda, and W^{-2} = eta^{-2} (2 (J w)(J w)^T - J).
"""

from __future__ import annotations

import contextlib
import math
import os
import threading

import numba
import numpy as np
from numba import njit, prange

_TINY = np.finfo(float).tiny
_JIT = dict(cache=True, nogil=True, error_model="numpy")
_PJIT = dict(cache=True, nogil=True, parallel=True, error_model="numpy")
# One explicit signature for the range kernels that the solver calls with (m, r) arrays of several memory
# layouts (C, F, and F sliced below the linear rows: 'A'): numba compiled one specialisation per layout,
# 3-4 of each kernel in a test run. The 'A' arrays take any layout; the others are the solver's own
# contiguous arrays. The parallel kernels pass their range kernels a signed chunk index (prange's is
# unsigned: one more specialisation each). A fresh process's first solves: 11.6-13.1 s -> 8.4-10.6 s.
_i8, _f8, _c16 = numba.int64, numba.float64, numba.complex128
_SIG_APPLY_W_INV_SQ = numba.void(_f8[::1], _f8[::1], _i8[::1], _f8[:, :], _f8[:, :], _i8, _i8, _i8)
_SIG_MATVEC = numba.void(_c16[:, ::1], _f8[::1], _i8[::1], _i8[::1], _i8[::1], _c16[:, :, ::1], _f8[:, ::1],
                         _f8[:, :], _i8, _i8, _i8)
_SIG_RMATVEC = numba.void(_c16[:, ::1], _f8[::1], _i8[::1], _i8[::1], _i8[::1], _f8[:, :], _c16[:, :, :, ::1],
                          _f8[:, ::1], _i8, _i8, _i8)
# (and the cone's W x, called with constant arguments: one specialisation per literal value otherwise)
_SIG_W_CONE = numba.void(_f8[::1], _f8, _i8, _i8, _f8[::1], _i8, _f8[::1], numba.boolean)
# Every kernel is a serial range kernel ``_x_range(..., t, lo, hi)`` over the cones lo..hi (chunk t) and
# a parallel one ``_x_par(..., T)`` that runs the T chunks on numba's threads (prange); kernels that
# accumulate per evaluation point give every chunk its own accumulator (leading axis ``nthreads()``) and
# the caller sums them. :func:`_over` calls the range kernel over all the cones on one thread (the small
# problems, :func:`kernel_threads`) and the parallel one otherwise, so that a process that only solves
# small problems never compiles a parallel kernel: their first compilation took 32 s of a fresh process's
# first design (order 8, 40 points; 26 s without them), once per installation (the cache). Python threads
# over the range kernels instead of prange were measured and not kept: the paper preset at N = 3000 took
# 26.0 s against 23.0 s.
# (the cores this process may use, at most numba's thread count: NUMBA_NUM_THREADS=1, as the fleet's workers
# have it, keeps every kernel serial)
_CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
_DEFAULT_THREADS = max(1, min(_CORES, numba.config.NUMBA_NUM_THREADS))
_local = threading.local()


def nthreads() -> int:
    """The kernels' thread count in this thread (:func:`kernel_threads`)."""
    return getattr(_local, "threads", _DEFAULT_THREADS)


@njit(**_JIT)
def _chunk(t, T, K):
    """Chunk t of T of range(K): (lo, hi)."""
    return (K * t) // T, (K * (t + 1)) // T


def _over(serial, parallel, K: int, T: int, *args):
    """``serial(*args, 0, 0, K)`` when T <= 1, else ``parallel(*args, T)``: one pass over range(K)."""
    if T <= 1:
        return serial(*args, 0, 0, K)
    return parallel(*args, T)


# Below this many cones a kernel call lasts tens of microseconds and a second thread costs about what it
# saves: the paper design at N = 300 (18k cones) took 2.7-3.4 s over five runs with two threads and
# 2.97-3.07 s with one. (Counted in cone rows, 100k, the default design's H2 steps, 170k rows in 18k
# cones, would run on two threads: 12.5-14.3 s against 14.8-17.2 s, but the first run after an install
# then compiles the parallel kernels too, 35 s more: not done. Python threads over the range kernels on
# chunks of equal rows, which need no compilation, measured 15.0-15.1 s against 13.7-15.8 s on one
# thread, interleaved: no gain.)
SERIAL_BELOW = 50_000


@contextlib.contextmanager
def kernel_threads(n_cones: int):
    """Run the kernels on one thread for small problems (``SERIAL_BELOW``), on all otherwise."""
    prev = nthreads()
    if n_cones < SERIAL_BELOW:
        _local.threads = 1
    try:
        yield
    finally:
        _local.threads = prev


@njit(**_JIT)
def _det(x, a, b):
    """x^T J x of x[a:b], as (x0 - |x1|)(x0 + |x1|)."""
    t = 0.0
    for i in range(a + 1, b):
        t += x[i] * x[i]
    n = math.sqrt(t)
    return (x[a] - n) * (x[a] + n)


@njit(_SIG_W_CONE, **_JIT)
def _w_cone(w, e, a, b, x, xa, out, inverse):
    """out[a:b] = W x (or W^{-1} x) for the cone on rows a..b, x read from x[xa : xa + b - a]:
    W x = e (w0 x0 + t, x1 + (t / (1 + w0) + x0) w1), W^{-1} x = (w0 x0 - t, x1 + (t / (1 + w0) - x0) w1) / e,
    t = w1 . x1."""
    w0 = w[a]
    t = 0.0
    for i in range(a + 1, b):
        t += w[i] * x[xa + i - a]
    x0 = x[xa]
    if inverse:
        out[a] = (w0 * x0 - t) / e
        c = t / (1.0 + w0) - x0
        for i in range(a + 1, b):
            out[i] = (x[xa + i - a] + c * w[i]) / e
    else:
        out[a] = (w0 * x0 + t) * e
        c = t / (1.0 + w0) + x0
        for i in range(a + 1, b):
            out[i] = (x[xa + i - a] + c * w[i]) * e


def nt_scaling(s, z, off, w, eta, lam, T):
    """NT scaling of every cone: fills w (m,), eta (K,), lam = W z (m,)."""
    _over(_nt_scaling_range, _nt_scaling_par, off.size - 1, T, s, z, off, w, eta, lam)


@njit(**_JIT)
def _nt_scaling_range(s, z, off, w, eta, lam, t, lo, hi):
    for k in range(lo, hi):
        a, b = off[k], off[k + 1]
        ds = max(_det(s, a, b), _TINY)
        dz = max(_det(z, a, b), _TINY)
        rs, rz = 1.0 / math.sqrt(ds), 1.0 / math.sqrt(dz)
        dot = 0.0
        for i in range(a, b):
            dot += (s[i] * rs) * (z[i] * rz)
        gam = math.sqrt(max(0.5 * (1.0 + dot), _TINY))
        f = 1.0 / (2.0 * gam)
        t = 0.0
        for i in range(a + 1, b):
            wi = (s[i] * rs - z[i] * rz) * f
            w[i] = wi
            t += wi * wi
        w0 = math.sqrt(1.0 + t)  # renormalised: w^T J w = 1 up to rounding
        w[a] = w0
        e = math.sqrt(math.sqrt(ds)) / math.sqrt(math.sqrt(dz))
        eta[k] = e
        _w_cone(w, e, a, b, z, a, lam, False)  # lam = W z


def apply_w_inv_sq(w, eta, off, v, out, T):
    """out = W^{-2} v = eta^{-2} (2 (J w)(J w)^T - J) v per cone; v, out (m, r)."""
    _over(_apply_w_inv_sq_range, _apply_w_inv_sq_par, off.size - 1, T, w, eta, off, v, out)


@njit(_SIG_APPLY_W_INV_SQ, **_JIT)
def _apply_w_inv_sq_range(w, eta, off, v, out, t, lo, hi):
    r = v.shape[1]
    for k in range(lo, hi):
        a, b = off[k], off[k + 1]
        w0 = w[a]
        e = eta[k]
        f = 1.0 / (e * e)
        for j in range(r):
            t = 0.0
            for i in range(a + 1, b):
                t += w[i] * v[i, j]
            x0 = v[a, j]
            q = 2.0 * f * (w0 * x0 - t)
            out[a, j] = w0 * q - f * x0
            for i in range(a + 1, b):
                out[i, j] = -w[i] * q + f * v[i, j]


@njit(**_JIT)
def min_eig(x, off):
    """min over cones of x0 - ||x1:|| (used once per solve)."""
    K = off.size - 1
    best = np.inf
    for k in range(K):
        a, b = off[k], off[k + 1]
        t = 0.0
        for i in range(a + 1, b):
            t += x[i] * x[i]
        e = x[a] - math.sqrt(t)
        if e < best:
            best = e
    return best


@njit(**_JIT)
def add_identity(v, off, alpha):
    """v += alpha e (e = (1, 0, ..., 0) per cone)."""
    K = off.size - 1
    for k in range(K):
        v[off[k]] += alpha


# ---- the constraint matrix in factored form ----------------------------------------------------------
def matvec(C, g, off, pt, gidx, phi, gam, out):
    """out[row, j] = Re(sum_beta C[row, beta] phi[pt_k, beta, j]) + g[row] gam[gidx_k, j] per cone row."""
    _over(_matvec_range, _matvec_par, off.size - 1, nthreads(), C, g, off, pt, gidx, phi, gam, out)


@njit(_SIG_MATVEC, **_JIT)
def _matvec_range(C, g, off, pt, gidx, phi, gam, out, t, lo, hi):
    nb = C.shape[1]
    r = phi.shape[2]
    for k in range(lo, hi):
        p = pt[k]
        gi = gidx[k]
        for j in range(r):
            for i in range(off[k], off[k + 1]):
                acc = 0.0
                for q in range(nb):
                    c = C[i, q]
                    f = phi[p, q, j]
                    acc += c.real * f.real - c.imag * f.imag
                if gi >= 0:
                    acc += g[i] * gam[gi, j]
                out[i, j] = acc


def rmatvec(C, g, off, pt, gidx, v, acc, out_gamma):
    """acc[t, pt_k, beta, j] += sum_rows C[row, beta] v[row, j] (t: the chunk's accumulator);
    out_gamma[gidx_k, j] = sum_rows g v."""
    _over(_rmatvec_range, _rmatvec_par, off.size - 1, acc.shape[0], C, g, off, pt, gidx, v, acc, out_gamma)


@njit(_SIG_RMATVEC, **_JIT)
def _rmatvec_range(C, g, off, pt, gidx, v, acc, out_gamma, t, lo, hi):
    nb = C.shape[1]
    r = v.shape[1]
    loc = np.empty(nb, np.complex128)
    for k in range(lo, hi):
        p = pt[k]
        gi = gidx[k]
        for j in range(r):
            for q in range(nb):
                loc[q] = 0.0
            sg = 0.0
            for i in range(off[k], off[k + 1]):
                x = v[i, j]
                for q in range(nb):
                    loc[q] += C[i, q] * x
                sg += g[i] * x
            for q in range(nb):
                acc[t, p, q, j] += loc[q]
            if gi >= 0:
                out_gamma[gi, j] = sg


def j_gram(C, off, pair1, pair2, JU, JV):
    """Per cone and block pair (u, v): JU = -sum_a J_a C_a,u C_a,v, JV = -sum_a J_a C_a,u conj(C_a,v)
    (constant over the iterations: the -J part of W^{-2} = eta^{-2} (2 (J w)(J w)^T - J))."""
    _over(_j_gram_range, _j_gram_par, off.size - 1, nthreads(), C, off, pair1, pair2, JU, JV)


@njit(**_JIT)
def _j_gram_range(C, off, pair1, pair2, JU, JV, t, lo, hi):
    npair = pair1.size
    for k in range(lo, hi):
        a0, b0 = off[k], off[k + 1]
        for s in range(npair):
            u, v = pair1[s], pair2[s]
            cu0, cv0 = C[a0, u], C[a0, v]
            ju = -cu0 * cv0
            jv = -cu0 * cv0.conjugate()
            for i in range(a0 + 1, b0):
                cu, cv = C[i, u], C[i, v]
                ju += cu * cv
                jv += cu * cv.conjugate()
            JU[k, s] = ju
            JV[k, s] = jv


def reduced_weights(C, g, off, pt, gidx, w, eta, delta, pair1, pair2, JU, JV, AU, AV, Bc, Dg):
    """Accumulate, per evaluation point, the factored pieces of sum_k G_k^T H_k G_k with the cone's
    gamma eliminated: H_k = W^{-2} - q q^T, q = W^{-2} g / sqrt(a + delta), a = g^T W^{-2} g.

    For the block pair (beta, beta') = (pair1[s], pair2[s]): AU[t, pt, s] += sum_ab H_ab C_a,beta C_b,beta'
    and AV[t, pt, s] += sum_ab H_ab C_a,beta conj(C_b,beta') (t: the chunk's accumulator), with the
    constant -J parts JU, JV from ``j_gram``. For a cone with gamma: Bc[k, beta] = sum_a (W^{-2} g)_a
    C_a,beta (its row of the coupling block B) and Dg[gidx_k] = a + delta."""
    _over(_reduced_weights_range, _reduced_weights_par, off.size - 1, AU.shape[0], C, g, off, pt, gidx, w, eta,
          delta, pair1, pair2, JU, JV, AU, AV, Bc, Dg)


@njit(**_JIT)
def _reduced_weights_range(C, g, off, pt, gidx, w, eta, delta, pair1, pair2, JU, JV, AU3, AV3, Bc, Dg, t, lo, hi):
    AU = AU3[t]
    AV = AV3[t]
    nb = C.shape[1]
    npair = pair1.size
    r1 = np.empty(nb, np.complex128)
    r2 = np.empty(nb, np.complex128)
    bw = np.empty(64)
    for k in range(lo, hi):
        a0, b0 = off[k], off[k + 1]
        d = b0 - a0
        if d > bw.size:
            bw = np.empty(d)
        p = pt[k]
        e = eta[k]
        al = 1.0 / (e * e)
        w0 = w[a0]
        # v = J w: r1 = v^T C
        for q in range(nb):
            acc = w0 * C[a0, q]
            for i in range(a0 + 1, b0):
                acc -= w[i] * C[i, q]
            r1[q] = acc
        gi = gidx[k]
        if gi >= 0:
            # bw = W^{-2} g, a = g^T W^{-2} g
            tt = w0 * g[a0]
            for i in range(a0 + 1, b0):
                tt -= w[i] * g[i]
            qv = 2.0 * al * tt
            bw[0] = w0 * qv - al * g[a0]
            for i in range(a0 + 1, b0):
                bw[i - a0] = -w[i] * qv + al * g[i]
            aa = 0.0
            for i in range(d):
                aa += g[a0 + i] * bw[i]
            Dg[gi] = aa + delta
            qs = 1.0 / math.sqrt(aa + delta)
            for q in range(nb):
                acc = 0.0j
                for i in range(d):
                    acc += bw[i] * C[a0 + i, q]
                Bc[k, q] = acc
                r2[q] = acc * qs
            for s in range(npair):
                u, v = pair1[s], pair2[s]
                AU[p, s] += al * (2.0 * r1[u] * r1[v] + JU[k, s]) - r2[u] * r2[v]
                AV[p, s] += al * (2.0 * r1[u] * r1[v].conjugate() + JV[k, s]) - r2[u] * r2[v].conjugate()
        else:
            for s in range(npair):
                u, v = pair1[s], pair2[s]
                AU[p, s] += al * (2.0 * r1[u] * r1[v] + JU[k, s])
                AV[p, s] += al * (2.0 * r1[u] * r1[v].conjugate() + JV[k, s])


def gamma_rows_matvec(Bc, pt, gidx, cones, phi, out, T):
    """out[gidx_k, j] = Re(sum_beta Bc[k, beta] phi[pt_k, beta, j]) for the cones k in ``cones`` (those
    with gamma)."""
    _over(_gamma_rows_matvec_range, _gamma_rows_matvec_par, cones.size, T, Bc, pt, gidx, cones, phi, out)


@njit(**_JIT)
def _gamma_rows_matvec_range(Bc, pt, gidx, cones, phi, out, t, lo, hi):
    nb = Bc.shape[1]
    r = phi.shape[2]
    for n in range(lo, hi):
        k = cones[n]
        gi = gidx[k]
        p = pt[k]
        for j in range(r):
            acc = 0.0
            for q in range(nb):
                c = Bc[k, q]
                f = phi[p, q, j]
                acc += c.real * f.real - c.imag * f.imag
            out[gi, j] = acc


def gamma_rows_rmatvec(Bc, pt, gidx, cones, v, acc):
    """acc[t, pt_k, beta, j] += Bc[k, beta] v[gidx_k, j] for the cones k in ``cones``."""
    _over(_gamma_rows_rmatvec_range, _gamma_rows_rmatvec_par, cones.size, acc.shape[0], Bc, pt, gidx, cones, v,
          acc)


@njit(**_JIT)
def _gamma_rows_rmatvec_range(Bc, pt, gidx, cones, v, acc, t, lo, hi):
    nb = Bc.shape[1]
    r = v.shape[1]
    for n in range(lo, hi):
        k = cones[n]
        gi = gidx[k]
        p = pt[k]
        for j in range(r):
            x = v[gi, j]
            for q in range(nb):
                acc[t, p, q, j] += Bc[k, q] * x


# ---- fused vector updates (one pass instead of a numpy temporary per operation) --------------------------
def lincomb(out, a, x, b, y, c, v):
    """out = a x + b y + c v, elementwise (any of them may alias out)."""
    _over(_lincomb_range, _lincomb_par, out.size, nthreads(), out, a, x, b, y, c, v)


@njit(**_JIT)
def _lincomb_range(out, a, x, b, y, c, v, t, lo, hi):
    for i in range(lo, hi):
        out[i] = a * x[i] + b * y[i] + c * v[i]


def all_finite(x) -> bool:
    return _over(_non_finite_range, _non_finite_par, x.size, nthreads(), x) == 0


@njit(**_JIT)
def _non_finite_range(x, t, lo, hi):
    bad = 0
    for i in range(lo, hi):
        if not np.isfinite(x[i]):
            bad += 1
    return bad


# ---- fused steps of the iteration ----------------------------------------------------------------------
@njit(**_JIT)
def _ray_step(x, dx, a, b, c):
    """_cone_step with det(x) = c given; inf at once when dx is in the cone (then x + alpha dx is
    interior for every alpha >= 0)."""
    aa = dx[a] * dx[a]
    bb = x[a] * dx[a]
    for i in range(a + 1, b):
        aa -= dx[i] * dx[i]
        bb -= x[i] * dx[i]
    if aa >= 0.0 and dx[a] >= 0.0:
        return np.inf
    alpha = np.inf
    disc = bb * bb - aa * c
    if aa != 0.0 and disc >= 0.0:
        sq = math.sqrt(disc)
        qq = -(bb + (sq if bb >= 0 else -sq))
        if qq != 0.0:
            r1 = qq / aa
            r2 = c / qq
            if r1 > 0 and r1 < alpha:
                alpha = r1
            if r2 > 0 and r2 < alpha:
                alpha = r2
    elif aa == 0.0 and bb < 0.0:
        alpha = min(alpha, -c / (2.0 * bb))
    if dx[a] < 0:
        alpha = min(alpha, -x[a] / dx[a])
    return alpha


@njit(**_JIT)
def _scaled_steps_range(w, eta, off, lam, dz, ds, dzt, dst, t, lo, hi):
    m = np.inf
    for k in range(lo, hi):
        a, b = off[k], off[k + 1]
        _w_cone(w, eta[k], a, b, dz, a, dzt, False)
        _w_cone(w, eta[k], a, b, ds, a, dst, True)
        dl = max(_det(lam, a, b), 0.0)
        al = min(_ray_step(lam, dst, a, b, dl), _ray_step(lam, dzt, a, b, dl))
        if al < m:
            m = al
    return m


def scaled_steps(w, eta, off, lam, dz, ds, dzt, dst, T):
    """dzt = W dz and dst = W^{-1} ds per cone, and the largest alpha (inf if unbounded) with
    lam + alpha dst and lam + alpha dzt in every cone: one pass for four."""
    return float(_over(_scaled_steps_range, _scaled_steps_par, off.size - 1, T, w, eta, off, lam, dz, ds, dzt,
                       dst))


@njit(**_JIT)
def _corrector_range(w, eta, off, lam, dst, dzt, sm, c1, fz, out, t, lo, hi):
    rc = np.empty(64)
    for k in range(lo, hi):
        a, b = off[k], off[k + 1]
        d = b - a
        if d > rc.size:
            rc = np.empty(d)
        # rc = -(lam o lam) - (dst o dzt) + sm e
        t0 = 0.0
        for i in range(a, b):
            t0 += lam[i] * lam[i] + dst[i] * dzt[i]
        rc[0] = -t0 + sm
        for i in range(a + 1, b):
            rc[i - a] = -(2.0 * lam[a] * lam[i]) - (dst[a] * dzt[i] + dzt[a] * dst[i])
        # u = lam \ rc
        t = 0.0
        for i in range(a + 1, b):
            t += lam[i] * rc[i - a]
        u0 = (lam[a] * rc[0] - t) / _det(lam, a, b)
        l0 = lam[a]
        for i in range(a + 1, b):
            rc[i - a] = (rc[i - a] - u0 * lam[i]) / l0
        rc[0] = u0
        # out = W u + c1 fz
        _w_cone(w, eta[k], a, b, rc, 0, out, False)
        for i in range(a, b):
            out[i] += c1 * fz[i]


def corrector_rhs(w, eta, off, lam, dst, dzt, sm, c1, fz, out, T):
    """out = W (lam \\ (-(lam o lam) - (dst o dzt) + sm e)) + c1 fz per cone (the combined step's r3)."""
    _over(_corrector_range, _corrector_par, off.size - 1, T, w, eta, off, lam, dst, dzt, sm, c1, fz, out)


# ---- the parallel kernels: the range kernels on T chunks, on numba's threads (see _over) ----------------
@njit(**_PJIT)
def _nt_scaling_par(s, z, off, w, eta, lam, T):
    K = off.size - 1
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        _nt_scaling_range(s, z, off, w, eta, lam, t, lo, hi)


@njit(**_PJIT)
def _apply_w_inv_sq_par(w, eta, off, v, out, T):
    K = off.size - 1
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        _apply_w_inv_sq_range(w, eta, off, v, out, t, lo, hi)


@njit(**_PJIT)
def _matvec_par(C, g, off, pt, gidx, phi, gam, out, T):
    K = off.size - 1
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        _matvec_range(C, g, off, pt, gidx, phi, gam, out, t, lo, hi)


@njit(**_PJIT)
def _rmatvec_par(C, g, off, pt, gidx, v, acc, out_gamma, T):
    K = off.size - 1
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        _rmatvec_range(C, g, off, pt, gidx, v, acc, out_gamma, t, lo, hi)


@njit(**_PJIT)
def _j_gram_par(C, off, pair1, pair2, JU, JV, T):
    K = off.size - 1
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        _j_gram_range(C, off, pair1, pair2, JU, JV, t, lo, hi)


@njit(**_PJIT)
def _reduced_weights_par(C, g, off, pt, gidx, w, eta, delta, pair1, pair2, JU, JV, AU, AV, Bc, Dg, T):
    K = off.size - 1
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        _reduced_weights_range(C, g, off, pt, gidx, w, eta, delta, pair1, pair2, JU, JV, AU, AV, Bc, Dg, t, lo,
                               hi)


@njit(**_PJIT)
def _gamma_rows_matvec_par(Bc, pt, gidx, cones, phi, out, T):
    K = cones.size
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        _gamma_rows_matvec_range(Bc, pt, gidx, cones, phi, out, t, lo, hi)


@njit(**_PJIT)
def _gamma_rows_rmatvec_par(Bc, pt, gidx, cones, v, acc, T):
    K = cones.size
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        _gamma_rows_rmatvec_range(Bc, pt, gidx, cones, v, acc, t, lo, hi)


@njit(**_PJIT)
def _lincomb_par(out, a, x, b, y, c, v, T):
    K = out.size
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        _lincomb_range(out, a, x, b, y, c, v, t, lo, hi)


@njit(**_PJIT)
def _non_finite_par(x, T):
    K = x.size
    bad = np.zeros(T, np.int64)
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        bad[t] = _non_finite_range(x, t, lo, hi)
    return bad.sum()


@njit(**_PJIT)
def _scaled_steps_par(w, eta, off, lam, dz, ds, dzt, dst, T):
    K = off.size - 1
    best = np.full(T, np.inf)
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        best[t] = _scaled_steps_range(w, eta, off, lam, dz, ds, dzt, dst, t, lo, hi)
    return best.min()


@njit(**_PJIT)
def _corrector_par(w, eta, off, lam, dst, dzt, sm, c1, fz, out, T):
    K = off.size - 1
    for u in prange(T):
        t = np.int64(u)
        lo, hi = _chunk(t, T, K)
        _corrector_range(w, eta, off, lam, dst, dzt, sm, c1, fz, out, t, lo, hi)
