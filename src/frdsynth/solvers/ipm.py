"""A structured primal-dual interior-point backend for the synthesis SOCPs (METHOD section 10).

Algorithm: the homogeneous self-dual embedding of ECOS (Domahidi, Chu, Boyd 2013)

    [0]   [  0    G^T  c] [x]   [0]
    [s] = [ -G     0   h] [z] - [0],   s, z in K,  tau, kappa >= 0,
    [k]   [ -c^T -h^T  0] [t]

solved with Nesterov-Todd scaling and Mehrotra's predictor-corrector (sigma = (1 - alpha_aff)^3), a step of
0.99 of the distance to the boundary, computed in the scaled space (lambda + alpha W^{-1} ds in K). Each
step solves two Newton systems with one factorisation (``ipm_kkt``): the tau-direction system and the
affine system together, then the combined one. tau -> 0 with kappa > 0 yields an infeasibility
certificate. The problem is scaled first (``ipm_data``: the diagonal scaling of
``problem.scaling.compute_scaling``, the Clarabel adapter's); tolerances apply to the scaled problem as
in the Clarabel adapter.

Zero rows are linear rows with W = 0 (s = 0, z free); they, the nonnegative rows and the gamma entries in
no cone form a small dense border of the reduced system.
"""

from __future__ import annotations

import time

import numpy as np

from ..problem.cones import ConicProblem
from .base import Solution, SolverInfo, SolverSettings, Status, process_peak_rss_mb
from . import ipm_kernels as kr
from .ipm_data import StructuredData, build
from .ipm_kkt import KKTSystem
from .._threads import blas_threads

_STEP = 0.99
_REDUCED_TOL_FEAS = 1e-4
_REDUCED_TOL_GAP = 5e-5
_TOL_INFEAS = 1e-8


class _Iterate:
    """x (n,), s and z (m,) flat, tau, kappa; gx = G x kept up to date."""

    def __init__(self, x, s, z, tau, kappa, gx):
        self.x, self.s, self.z, self.tau, self.kappa, self.gx = x, s, z, tau, kappa, gx


class StructuredIPM:
    """The structured interior-point backend (module docstring); every solve starts cold (see
    ``_initial_point``). ``Solution.info`` has the final residuals, the setup time (scaling and layout),
    the size of the scaled problem, the process's peak resident memory, and in ``extra`` the number of
    cones, the bytes of the scaled data (``scaled_data_bytes``) and of the KKT workspace
    (``kkt_workspace_bytes``)."""

    name = "ipm"

    def solve(self, problem: ConicProblem, settings: SolverSettings) -> Solution:
        import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS so blas_threads finds it)

        t0 = time.perf_counter()
        with blas_threads(1), kr.kernel_threads(problem.n_cones):
            data = build(problem)
            t_setup = time.perf_counter() - t0
            # On a degenerate iterate (a slack or dual numerically on its cone's boundary, as on the way to
            # an infeasibility certificate) the scalings overflow and the Newton step turns non-finite;
            # _run checks every step length and the new iterate for that and stops with the last finite
            # iterate, so the floating-point warnings on the way are expected and silenced here.
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                status, it, niter, hist = _run(data, settings, t0)
            sol = _solution(problem, data, status, it, niter, hist, t0, t_setup, self.name)
        return sol


# ---- cone-vector helpers on the flat layout [linear rows, cone rows] -----------------------------------
class _Scaling:
    """NT scaling of the iterate: cones (w, eta), linear rows W^2 = s / z (0 on equality rows)."""

    def __init__(self, w, eta, wl2):
        self.w, self.eta, self.wl2 = w, eta, wl2


def _scalings(data: StructuredData, s: np.ndarray, z: np.ndarray):
    mL = data.m_lin
    lo = data.m_zero
    w = np.empty(data.m_soc)
    eta = np.empty(data.n_cones)
    lam = np.zeros(data.m)
    kr.nt_scaling(s[mL:], z[mL:], data.off, w, eta, lam[mL:], kr.nthreads())
    wl2 = np.zeros(mL)
    wl2[lo:] = s[lo:mL] / z[lo:mL]
    lam[lo:mL] = np.sqrt(s[lo:mL] * z[lo:mL])
    return _Scaling(w, eta, wl2), lam


def _identity(data) -> np.ndarray:
    e = np.zeros(data.m)
    e[data.m_zero : data.m_lin] = 1.0
    kr.add_identity(e[data.m_lin :], data.off, 1.0)
    return e


def _min_eig(data, v) -> float:
    lo, mL = data.m_zero, data.m_lin
    e = np.min(v[lo:mL], initial=np.inf)
    return min(e, kr.min_eig(v[mL:], data.off))


def _steps(data, sc: _Scaling, lam, dz, ds):
    """(W dz, W^{-1} ds, largest alpha keeping lam + alpha of each in the cone), zero on equality rows."""
    lo, mL = data.m_zero, data.m_lin
    dzt, dst = np.empty_like(dz), np.empty_like(ds)
    dzt[:lo] = 0.0
    dst[:lo] = 0.0
    f = np.sqrt(sc.wl2[lo:])
    dzt[lo:mL] = dz[lo:mL] * f
    dst[lo:mL] = ds[lo:mL] / f
    a = min(nonneg_max_step(lam[lo:mL], dzt[lo:mL]), nonneg_max_step(lam[lo:mL], dst[lo:mL]))
    a = min(a, kr.scaled_steps(sc.w, sc.eta, data.off, lam[mL:], dz[mL:], ds[mL:], dzt[mL:], dst[mL:],
                               kr.nthreads()))
    return dzt, dst, a


def _corrector(data, sc: _Scaling, lam, dst, dzt, sm, c1, fz):
    """W (lam \\ (-(lam o lam) - (dst o dzt) + sm e)) + c1 fz; c1 fz alone on equality rows."""
    lo, mL = data.m_zero, data.m_lin
    out = np.empty_like(fz)
    out[:lo] = c1 * fz[:lo]
    ll = lam[lo:mL]
    rc = -ll * ll - dst[lo:mL] * dzt[lo:mL] + sm
    out[lo:mL] = rc / ll * np.sqrt(sc.wl2[lo:]) + c1 * fz[lo:mL]
    kr.corrector_rhs(sc.w, sc.eta, data.off, lam[mL:], dst[mL:], dzt[mL:], sm, c1, fz[mL:], out[mL:],
                     kr.nthreads())
    return out


def nonneg_max_step(x: np.ndarray, dx: np.ndarray) -> float:
    neg = dx < 0
    if not np.any(neg):
        return np.inf
    return float(np.min(-x[neg] / dx[neg]))


def _shift_into_cone(data, v) -> np.ndarray:
    """ECOS's initial shift: v + (1 + a) e with a = -min eigenvalue, when v is not interior."""
    a = -_min_eig(data, v)
    v = v.copy()
    if a >= 0:
        v += (1.0 + a) * _identity(data)
    v[: data.m_zero] = 0.0
    return v


# ---- the iteration --------------------------------------------------------------------------------------
def _initial_point(data: StructuredData, kkt: KKTSystem, h: np.ndarray) -> _Iterate:
    """ECOS's cold start: least-squares primal and dual points (W = I), shifted into the cone.

    A previous primal point as warm start was measured on the paper's second H2 step (N = 300): 26
    iterations cold; 24-28 from the previous step's or even this problem's own optimum, with the slacks
    lifted per cone to margins 1e-3..1 or shifted as here. Without a matching dual point the iterate is
    badly centred and the gain is nil, so there is no warm start."""
    w = np.zeros(data.m_soc)
    w[data.off[:-1]] = 1.0
    wl2 = np.ones(data.m_lin)
    wl2[: data.m_zero] = 0.0
    kkt.factor(w, np.ones(data.n_cones), wl2)
    n = data.n
    r1 = np.zeros((n, 2))
    r1[:, 1] = -data.c
    r3 = np.zeros((data.m, 2))
    r3[:, 0] = -h
    dx, dz, gdx = kkt.solve(r1, r3)
    x = dx[:, 0].copy()
    gx = gdx[:, 0].copy()
    s = _shift_into_cone(data, h - gx)
    z = _shift_into_cone(data, dz[:, 1])
    z[: data.m_zero] = dz[: data.m_zero, 1]
    return _Iterate(x, s, z, 1.0, 1.0, gx)


def _norm_inf(v) -> float:
    return float(np.abs(v).max(initial=0.0))


def _run(data: StructuredData, settings: SolverSettings, t0: float):
    log = settings.log if (settings.verbose and settings.log is not None) else None
    kkt = KKTSystem(data)
    h = data.h_flat()
    c = data.c
    nu = data.degree
    mz = data.m_zero
    ineq = slice(mz, data.m)
    it = _initial_point(data, kkt, h)
    hist = {"pres": np.inf, "dres": np.inf, "gap": np.inf, "pcost": np.nan, "dcost": np.nan, "step": 0.0}
    norm_h, norm_c = _norm_inf(h), _norm_inf(c)
    status = Status.MAX_ITERATIONS
    if log:
        log(f"{'iter':>4} {'pcost':>13} {'dcost':>13} {'gap':>9} {'pres':>9} {'dres':>9} {'k/t':>9} {'step':>6} {'time':>7}")
    k = 0
    m = data.m
    lc = kr.lincomb
    for k in range(settings.max_iter + 1):
        x, s, z, tau, kappa = it.x, it.s, it.z, it.tau, it.kappa
        sc, lam = _scalings(data, s, z)
        # residuals of the embedding
        fz = np.empty(m)
        lc(fz, -1.0, it.gx, tau, h, -1.0, s)  # F_z = -G x + h tau - s; zero on a feasible point
        kkt.factor(sc.w, sc.eta, sc.wl2)
        # columns: W^{-2} r3a (affine r3 = -F_z + W xi_a = G x - h tau, xi_a = -lambda), W^{-2} h, z
        w2 = np.empty((m, 3), order="F")
        r3a = np.empty(m)
        lc(r3a, 1.0, it.gx, -tau, h, 0.0, h)
        w2[:, 0] = r3a
        w2[:, 1] = h
        w2[:, :2] = kkt.w_inv_sq(w2[:, :2])
        w2[:, 2] = z
        gt = data.rmatvec(w2)
        gtz = gt[:, 2].copy()  # G^T z, all rows (the first two columns are zero on the linear rows)
        fx = gtz + c * tau
        cx, hz = float(c @ x), float(h @ z)
        ftau = -cx - hz - kappa
        # termination, in the scaled problem
        nx, ns, nz = _norm_inf(x) / tau, _norm_inf(s) / tau, _norm_inf(z) / tau
        pres = _norm_inf(fz) / tau / max(1.0, norm_h + nx + ns)
        dres = _norm_inf(fx) / tau / max(1.0, norm_c + nx + nz)
        pcost, dcost = cx / tau, -hz / tau
        gap = abs(pcost - dcost)
        gap_rel = gap / max(1.0, min(abs(pcost), abs(dcost)))
        hist.update(pres=pres, dres=dres, gap=gap_rel, pcost=pcost, dcost=dcost)
        if log:
            log(
                f"{k:4d} {pcost:13.6e} {dcost:13.6e} {gap_rel:9.2e} {pres:9.2e} {dres:9.2e} {kappa / tau:9.2e} "
                f"{hist['step']:6.3f} {time.perf_counter() - t0:7.2f}"
            )
        if pres <= settings.tol_feas and dres <= settings.tol_feas and min(gap, gap_rel) <= settings.tol_gap:
            status = Status.OPTIMAL
            break
        zn = max(nz * tau, 1e-300)
        if hz < 0 and -hz / zn > _TOL_INFEAS and _norm_inf(gtz) / zn <= _TOL_INFEAS * (-hz / zn):
            status = Status.PRIMAL_INFEASIBLE
            break
        xn = max(nx * tau, 1e-300)
        if cx < 0 and -cx / xn > _TOL_INFEAS and _norm_inf(it.gx + s) / xn <= _TOL_INFEAS * (-cx / xn):
            status = Status.DUAL_INFEASIBLE
            break
        if k == settings.max_iter:
            status = Status.MAX_ITERATIONS
            break

        # tau-direction and affine systems, one pass
        # columns: the affine system (r3a), the tau direction (h)
        r1 = np.empty((data.n, 2))
        r1[:, 0] = -fx
        r1[:, 1] = c
        r3_lin = np.stack([r3a[: data.m_lin], h[: data.m_lin]], axis=1)
        d_x, d_z, g_dx = kkt.solve(r1, None, pre=gt[:, :2], w2r3=w2[:, :2], r3_lin=r3_lin)
        qx, qz, gq = d_x[:, 1], d_z[:, 1], g_dx[:, 1]
        denom = float(c @ qx + h @ qz) + kappa / tau

        def combine(px, pz, gp, r4):
            dtau = (r4 + float(c @ px + h @ pz)) / denom
            lc(pz, 1.0, pz, -dtau, qz, 0.0, qz)
            lc(gp, 1.0, gp, -dtau, gq, 0.0, gq)
            return px - dtau * qx, pz, gp, dtau

        rk_a = -tau * kappa
        dxa, dza, gdxa, dtau_a = combine(d_x[:, 0], d_z[:, 0], g_dx[:, 0], -ftau + rk_a / tau)
        dkap_a = (rk_a - kappa * dtau_a) / tau
        # ds from the linearised primal rows themselves keeps the primal residual exact (W W^{-1} would not)
        ds_a = np.empty(m)
        lc(ds_a, 1.0, fz, -1.0, gdxa, dtau_a, h)
        ds_a[:mz] = 0.0
        dzt_a, dst_a, amax_a = _steps(data, sc, lam, dza, ds_a)
        alpha_a = min(amax_a, 1.0)
        if dtau_a < 0:
            alpha_a = min(alpha_a, -tau / dtau_a)
        if dkap_a < 0:
            alpha_a = min(alpha_a, -kappa / dkap_a)
        if not (np.isfinite(alpha_a) and alpha_a >= 0):
            status = _stalled(hist)
            break
        mu = (float(s[ineq] @ z[ineq]) + tau * kappa) / (nu + 1)
        sigma = (1.0 - alpha_a) ** 3

        # combined predictor-corrector step
        r3c = _corrector(data, sc, lam, dst_a, dzt_a, sigma * mu, -(1.0 - sigma), fz)
        r1c = -(1.0 - sigma) * fx
        rk = -tau * kappa - dtau_a * dkap_a + sigma * mu
        d_x, d_z, g_dx = kkt.solve(r1c[:, None], r3c[:, None])
        dx, dz, gdx, dtau = combine(d_x[:, 0], d_z[:, 0], g_dx[:, 0], -(1.0 - sigma) * ftau + rk / tau)
        dkap = (rk - kappa * dtau) / tau
        ds = np.empty(m)
        lc(ds, 1.0 - sigma, fz, -1.0, gdx, dtau, h)
        ds[:mz] = 0.0
        _, _, amax = _steps(data, sc, lam, dz, ds)
        if dtau < 0:
            amax = min(amax, -tau / dtau)
        if dkap < 0:
            amax = min(amax, -kappa / dkap)
        alpha = min(1.0, _STEP * amax)
        if not np.isfinite(alpha) or alpha < 1e-10:
            status = _stalled(hist)
            break
        ns_, nz_, ngx = np.empty(m), np.empty(m), np.empty(m)
        lc(ns_, 1.0, s, alpha, ds, 0.0, ds)
        lc(nz_, 1.0, z, alpha, dz, 0.0, dz)
        lc(ngx, 1.0, it.gx, alpha, gdx, 0.0, gdx)
        new = _Iterate(x + alpha * dx, ns_, nz_, tau + alpha * dtau, kappa + alpha * dkap, ngx)
        if not (np.all(np.isfinite(new.x)) and kr.all_finite(new.z) and np.isfinite(new.tau)):
            # keep the last finite iterate; it may be good enough
            status = _stalled(hist)
            break
        it = new
        hist["step"] = alpha
    hist["kkt_workspace_bytes"] = kkt.workspace_bytes
    return status, it, k, hist


def _stalled(hist) -> Status:
    if hist["pres"] <= _REDUCED_TOL_FEAS and hist["dres"] <= _REDUCED_TOL_FEAS and hist["gap"] <= _REDUCED_TOL_GAP:
        return Status.ALMOST_OPTIMAL
    return Status.NUMERICAL_ERROR


def _solution(problem, data, status, it, niter, hist, t0, t_setup, name) -> Solution:
    if status == Status.MAX_ITERATIONS and hist["pres"] <= _REDUCED_TOL_FEAS and hist["dres"] <= _REDUCED_TOL_FEAS and hist["gap"] <= _REDUCED_TOL_GAP:
        status = Status.ALMOST_OPTIMAL
    nt = data.n_theta
    scale = it.tau if not status.infeasible else 1.0
    xs = it.x / scale
    theta, gamma = data.scaling.unscale_primal(xs[:nt], xs[nt:])
    z = it.z / scale
    if status == Status.PRIMAL_INFEASIBLE:
        z = z / max(-float(data.h_flat() @ it.z), 1e-300)
    dual_soc: list[np.ndarray] = [np.zeros((b.count, b.dim)) for b in problem.soc]
    mL = data.m_lin
    for i, c0, cnt in data.soc_members:
        d = problem.soc[i].dim
        a, b = data.off[c0], data.off[c0 + cnt]
        dual_soc[i] = z[mL + a : mL + b].reshape(cnt, d)
    dual_linear: list[np.ndarray] = [np.zeros(b.rows) for b in problem.linear]
    for i, a, cnt in data.lin_members:
        dual_linear[i] = z[a : a + cnt] / data.scaling.row_scale[i]
    dual_soc = data.scaling.unscale_dual_soc(tuple(dual_soc))
    obj = problem.objective(theta, gamma) if status.ok else float("nan")
    info = SolverInfo(
        primal_residual=float(hist["pres"]),
        dual_residual=float(hist["dres"]),
        relative_gap=float(hist["gap"]),
        setup_time_s=t_setup,
        rows=data.m,
        cols=data.n,
        peak_rss_mb=process_peak_rss_mb(),
        extra={"cones": data.n_cones, "scaled_data_bytes": data.nbytes,
               "kkt_workspace_bytes": hist.get("kkt_workspace_bytes", 0)},
    )
    return Solution(
        status=status,
        theta=theta,
        gamma=gamma,
        objective=obj,
        iterations=niter,
        solve_time_s=time.perf_counter() - t0,
        solver=name,
        dual_soc=dual_soc,
        dual_linear=tuple(dual_linear),
        info=info,
    )
