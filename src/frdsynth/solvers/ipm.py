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

The loop reads as Clarabel's: residuals -> termination -> predictor -> corrector -> update, each a named
step, with one typed record per iteration (:class:`IterationLog`). It stops early when the residuals stop
falling (``STALL_ITERATIONS`` iterations without halving the worst of them): a stalled solve returns what
it has (almost optimal, or a numerical error the caller may hand to another backend) instead of running
to the iteration limit.

A start (``solve(..., start=theta)``: the previous solution of a nearly identical problem, as the working
set and the refinement produce them) replaces the cold start: the slacks gamma that make theta feasible
for every cone that has one, s = h - G x lifted into the cones' interior where theta breaks them, and z on
the central path at ``WARM_MU`` (z = mu s^-1 per cone, tau = 1, kappa = mu).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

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
STALL_ITERATIONS = 25
WARM_MU = 1e-2
WARM_MARGIN = 1e-2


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

    def solve(self, problem: ConicProblem, settings: SolverSettings, *, start: np.ndarray | None = None) -> Solution:
        t0 = time.perf_counter()
        with blas_threads(), kr.kernel_threads(problem.n_cones):
            data = build(problem)
            t_setup = time.perf_counter() - t0
            # On a degenerate iterate (a slack or dual numerically on its cone's boundary, as on the way to
            # an infeasibility certificate) the scalings overflow and the Newton step turns non-finite;
            # _run checks every step length and the new iterate for that and stops with the last finite
            # iterate, so the floating-point warnings on the way are expected and silenced here.
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                status, it, niter, hist = _run(data, settings, t0, start)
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


def _warm_point(data: StructuredData, h: np.ndarray, theta: np.ndarray) -> _Iterate:
    """A start from the controller ``theta`` (module docstring): per cone with a slack gamma, the gamma
    where s(gamma) = r + gamma q (r = h - G theta, q its gamma column) leaves the cone's boundary (the larger
    root of det s(gamma) = 0; a linear equation for the rotated cones, whose q is lightlike), widened by
    ``WARM_MARGIN``; the slacks then lifted into the interior where theta breaks a cone; z on the central
    path at ``WARM_MU``."""
    nt, ng, mL = data.n_theta, data.n_gamma, data.m_lin
    x = np.zeros(data.n)
    x[:nt] = theta / data.d_theta
    r = h - data.matvec(x[:, None])[:, 0]
    if ng:
        # per cone: A gamma^2 + B gamma + C = det(r + gamma q), q = -g
        off, rc = data.off, r[mL:]
        q = -data.g_soc
        first = off[:-1]
        has = data.gidx >= 0

        def jdot(a, b):
            return a[first] * b[first] - (np.add.reduceat(a * b, first) - a[first] * b[first])

        A, B, C = jdot(q, q), 2 * jdot(rc, q), jdot(rc, rc)
        with np.errstate(divide="ignore", invalid="ignore"):
            disc = np.sqrt(np.maximum(B * B - 4 * A * C, 0.0))
            root = np.where(np.abs(A) > 1e-12 * (np.abs(B) + 1e-300), (-B + disc) / (2 * A), -C / B)
        root = np.nan_to_num(root, nan=0.0, posinf=0.0, neginf=0.0)
        gam = np.zeros(ng)
        g_here = data.gidx[has]
        gam[g_here] = np.maximum(root[has], 0.0) * (1 + WARM_MARGIN) + WARM_MARGIN
        x[nt:] = gam
    gx = data.matvec(x[:, None])[:, 0]
    s = h - gx
    s[: data.m_zero] = 0.0
    lo = data.m_zero
    s[lo:mL] = np.maximum(s[lo:mL], WARM_MARGIN)
    # cones theta breaks (or grazes): their first entry lifted to a margin above the rest's norm
    first = data.off[:-1]
    sc = s[mL:]
    rest = np.sqrt(np.maximum(np.add.reduceat(sc * sc, first) - sc[first] ** 2, 0.0))
    sc[first] = np.maximum(sc[first], rest * (1 + WARM_MARGIN) + WARM_MARGIN)
    z = np.zeros(data.m)
    z[lo:mL] = WARM_MU / s[lo:mL]
    det = sc[first] ** 2 - rest**2
    inv = -sc / np.repeat(det, np.diff(data.off))  # mu J s / det(s): -s on the tail, s0 at the head
    inv[first] = sc[first] / det
    z[mL:] = WARM_MU * inv
    return _Iterate(x, s, z, 1.0, WARM_MU, gx)


def _norm_inf(v) -> float:
    return float(np.abs(v).max(initial=0.0))


@dataclass(frozen=True)
class IterationLog:
    """One interior-point iteration in the scaled problem: primal and dual objective, the relative gap and
    residuals, kappa/tau, the step length of the previous iteration, the time since the solve began (s)."""

    k: int
    pcost: float
    dcost: float
    gap: float
    pres: float
    dres: float
    kappa_tau: float
    step: float
    time_s: float


@dataclass
class _Residuals:
    """The embedding's residuals at an iterate and what termination needs of them."""

    fz: np.ndarray  # -G x + h tau - s
    fx: np.ndarray  # G^T z + c tau
    ftau: float
    gtz: np.ndarray
    cx: float
    hz: float
    pres: float
    dres: float
    pcost: float
    dcost: float
    gap: float  # absolute
    gap_rel: float


class _Loop:
    """The state of one solve: the data, the factorisation, the current iterate and its log."""

    def __init__(self, data: StructuredData, settings: SolverSettings, t0: float, start: np.ndarray | None):
        self.data, self.settings, self.t0 = data, settings, t0
        self.kkt = KKTSystem(data)
        self.h = data.h_flat()
        self.c = data.c
        self.norm_h, self.norm_c = _norm_inf(self.h), _norm_inf(self.c)
        self.it = _initial_point(data, self.kkt, self.h) if start is None else _warm_point(data, self.h, start)
        self.log: list[IterationLog] = []
        self.step = 0.0
        self.w2 = self.gt = self.r3a = None

    # ---- 1. residuals ------------------------------------------------------------------------------
    def residuals(self) -> _Residuals:
        data, it, h, c, m = self.data, self.it, self.h, self.c, self.data.m
        lc = kr.lincomb
        self.sc, self.lam = _scalings(data, it.s, it.z)
        fz = np.empty(m)
        lc(fz, -1.0, it.gx, it.tau, h, -1.0, it.s)  # F_z = -G x + h tau - s; zero on a feasible point
        self.kkt.factor(self.sc.w, self.sc.eta, self.sc.wl2)
        # columns: W^{-2} r3a (affine r3 = -F_z + W xi_a = G x - h tau, xi_a = -lambda), W^{-2} h, z
        w2 = np.empty((m, 3), order="F")
        r3a = np.empty(m)
        lc(r3a, 1.0, it.gx, -it.tau, h, 0.0, h)
        w2[:, 0] = r3a
        w2[:, 1] = h
        w2[:, :2] = self.kkt.w_inv_sq(w2[:, :2])
        w2[:, 2] = it.z
        gt = data.rmatvec(w2)
        self.w2, self.gt, self.r3a = w2, gt, r3a
        gtz = gt[:, 2].copy()  # G^T z, all rows (the first two columns are zero on the linear rows)
        fx = gtz + c * it.tau
        cx, hz = float(c @ it.x), float(h @ it.z)
        tau = it.tau
        nx, ns, nz = _norm_inf(it.x) / tau, _norm_inf(it.s) / tau, _norm_inf(it.z) / tau
        pcost, dcost = cx / tau, -hz / tau
        gap = abs(pcost - dcost)
        return _Residuals(fz, fx, -cx - hz - it.kappa, gtz, cx, hz,
                          _norm_inf(fz) / tau / max(1.0, self.norm_h + nx + ns),
                          _norm_inf(fx) / tau / max(1.0, self.norm_c + nx + nz),
                          pcost, dcost, gap, gap / max(1.0, min(abs(pcost), abs(dcost))))

    # ---- 2. termination ----------------------------------------------------------------------------
    def termination(self, res: _Residuals, k: int) -> Status | None:
        it, st = self.it, self.settings
        if res.pres <= st.tol_feas and res.dres <= st.tol_feas and min(res.gap, res.gap_rel) <= st.tol_gap:
            return Status.OPTIMAL
        zn = max(_norm_inf(it.z), 1e-300)
        if res.hz < 0 and -res.hz / zn > _TOL_INFEAS and _norm_inf(res.gtz) / zn <= _TOL_INFEAS * (-res.hz / zn):
            return Status.PRIMAL_INFEASIBLE
        xn = max(_norm_inf(it.x), 1e-300)
        if res.cx < 0 and -res.cx / xn > _TOL_INFEAS and _norm_inf(it.gx + it.s) / xn <= _TOL_INFEAS * (-res.cx / xn):
            return Status.DUAL_INFEASIBLE
        if k == st.max_iter:
            return Status.MAX_ITERATIONS
        if self.stalled():
            return _stalled(self.log[-1])
        return None

    def stalled(self) -> bool:
        """No halving of the worst residual over the last ``STALL_ITERATIONS`` iterations."""
        if len(self.log) <= STALL_ITERATIONS:
            return False

        def worst(e):
            return max(e.pres, e.dres, e.gap)

        return worst(self.log[-1]) > 0.5 * min(worst(e) for e in self.log[-STALL_ITERATIONS - 1: -STALL_ITERATIONS])

    # ---- 3. predictor: the tau direction and the affine step, one pass ---------------------------------
    def predictor(self, res: _Residuals):
        data, it, kkt, h, c = self.data, self.it, self.kkt, self.h, self.c
        lc = kr.lincomb
        r1 = np.empty((data.n, 2))
        r1[:, 0] = -res.fx
        r1[:, 1] = c
        r3_lin = np.stack([self.r3a[: data.m_lin], h[: data.m_lin]], axis=1)
        d_x, d_z, g_dx = kkt.solve(r1, None, pre=self.gt[:, :2], w2r3=self.w2[:, :2], r3_lin=r3_lin)
        self.q = (d_x[:, 1], d_z[:, 1], g_dx[:, 1])
        qx, qz, _ = self.q
        self.denom = float(c @ qx + h @ qz) + it.kappa / it.tau
        rk_a = -it.tau * it.kappa
        dxa, dza, gdxa, dtau_a = self.combine(d_x[:, 0], d_z[:, 0], g_dx[:, 0], -res.ftau + rk_a / it.tau)
        dkap_a = (rk_a - it.kappa * dtau_a) / it.tau
        # ds from the linearised primal rows themselves keeps the primal residual exact (W W^{-1} would not)
        ds_a = np.empty(data.m)
        lc(ds_a, 1.0, res.fz, -1.0, gdxa, dtau_a, h)
        ds_a[: data.m_zero] = 0.0
        dzt_a, dst_a, amax_a = _steps(data, self.sc, self.lam, dza, ds_a)
        alpha_a = min(amax_a, 1.0)
        if dtau_a < 0:
            alpha_a = min(alpha_a, -it.tau / dtau_a)
        if dkap_a < 0:
            alpha_a = min(alpha_a, -it.kappa / dkap_a)
        return alpha_a, dtau_a, dkap_a, dzt_a, dst_a

    def combine(self, px, pz, gp, r4):
        """Eliminate the tau direction: the full direction for the right-hand side r4 of the tau row."""
        qx, qz, gq = self.q
        lc = kr.lincomb
        dtau = (r4 + float(self.c @ px + self.h @ pz)) / self.denom
        lc(pz, 1.0, pz, -dtau, qz, 0.0, qz)
        lc(gp, 1.0, gp, -dtau, gq, 0.0, gq)
        return px - dtau * qx, pz, gp, dtau

    # ---- 4. corrector: the combined predictor-corrector direction and its step length -----------------
    def corrector(self, res: _Residuals, alpha_a, dtau_a, dkap_a, dzt_a, dst_a):
        data, it, h = self.data, self.it, self.h
        ineq = slice(data.m_zero, data.m)
        mu = (float(it.s[ineq] @ it.z[ineq]) + it.tau * it.kappa) / (data.degree + 1)
        sigma = (1.0 - alpha_a) ** 3
        r3c = _corrector(data, self.sc, self.lam, dst_a, dzt_a, sigma * mu, -(1.0 - sigma), res.fz)
        r1c = -(1.0 - sigma) * res.fx
        rk = -it.tau * it.kappa - dtau_a * dkap_a + sigma * mu
        d_x, d_z, g_dx = self.kkt.solve(r1c[:, None], r3c[:, None])
        dx, dz, gdx, dtau = self.combine(d_x[:, 0], d_z[:, 0], g_dx[:, 0], -(1.0 - sigma) * res.ftau + rk / it.tau)
        dkap = (rk - it.kappa * dtau) / it.tau
        ds = np.empty(data.m)
        kr.lincomb(ds, 1.0 - sigma, res.fz, -1.0, gdx, dtau, h)
        ds[: data.m_zero] = 0.0
        _, _, amax = _steps(data, self.sc, self.lam, dz, ds)
        if dtau < 0:
            amax = min(amax, -it.tau / dtau)
        if dkap < 0:
            amax = min(amax, -it.kappa / dkap)
        return min(1.0, _STEP * amax), (dx, ds, dz, gdx, dtau, dkap)

    # ---- 5. update ---------------------------------------------------------------------------------
    def update(self, alpha: float, direction) -> bool:
        """Take the step; False (and the iterate kept) when it would not be finite."""
        dx, ds, dz, gdx, dtau, dkap = direction
        it, m, lc = self.it, self.data.m, kr.lincomb
        ns_, nz_, ngx = np.empty(m), np.empty(m), np.empty(m)
        lc(ns_, 1.0, it.s, alpha, ds, 0.0, ds)
        lc(nz_, 1.0, it.z, alpha, dz, 0.0, dz)
        lc(ngx, 1.0, it.gx, alpha, gdx, 0.0, gdx)
        new = _Iterate(it.x + alpha * dx, ns_, nz_, it.tau + alpha * dtau, it.kappa + alpha * dkap, ngx)
        if not (np.all(np.isfinite(new.x)) and kr.all_finite(new.z) and np.isfinite(new.tau)):
            return False
        self.it, self.step = new, alpha
        return True

    def record(self, k: int, res: _Residuals) -> None:
        e = IterationLog(k, res.pcost, res.dcost, res.gap_rel, res.pres, res.dres, self.it.kappa / self.it.tau,
                         self.step, time.perf_counter() - self.t0)
        self.log.append(e)
        log = self.settings.log if self.settings.verbose else None
        if log is not None:
            if k == 0:
                log(f"{'iter':>4} {'pcost':>13} {'dcost':>13} {'gap':>9} {'pres':>9} {'dres':>9} {'k/t':>9} "
                    f"{'step':>6} {'time':>7}")
            log(f"{k:4d} {e.pcost:13.6e} {e.dcost:13.6e} {e.gap:9.2e} {e.pres:9.2e} {e.dres:9.2e} "
                f"{e.kappa_tau:9.2e} {e.step:6.3f} {e.time_s:7.2f}")


def _run(data: StructuredData, settings: SolverSettings, t0: float, start: np.ndarray | None = None):
    """The iteration: residuals -> termination -> predictor -> corrector -> update."""
    loop = _Loop(data, settings, t0, start)
    status, k = Status.MAX_ITERATIONS, 0
    for k in range(settings.max_iter + 1):
        res = loop.residuals()
        loop.record(k, res)
        status = loop.termination(res, k)
        if status is not None:
            break
        alpha_a, dtau_a, dkap_a, dzt_a, dst_a = loop.predictor(res)
        if not (np.isfinite(alpha_a) and alpha_a >= 0):
            status = _stalled(loop.log[-1])
            break
        alpha, direction = loop.corrector(res, alpha_a, dtau_a, dkap_a, dzt_a, dst_a)
        if not np.isfinite(alpha) or alpha < 1e-10 or not loop.update(alpha, direction):
            # keep the last finite iterate; it may be good enough
            status = _stalled(loop.log[-1])
            break
    last = loop.log[-1]
    hist = {"pres": last.pres, "dres": last.dres, "gap": last.gap, "kkt_workspace_bytes": loop.kkt.workspace_bytes,
            "stalled": loop.stalled(), "log": loop.log}
    return status, loop.it, k, hist


def _stalled(last: IterationLog) -> Status:
    if last.pres <= _REDUCED_TOL_FEAS and last.dres <= _REDUCED_TOL_FEAS and last.gap <= _REDUCED_TOL_GAP:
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
               "kkt_workspace_bytes": hist.get("kkt_workspace_bytes", 0), "stalled": bool(hist.get("stalled"))},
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
