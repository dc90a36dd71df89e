"""The SOC form equals the paper's LMI form (independent CVXPY formulation with 2x2 complex Hermitian
LMIs as PSD constraints), and the assembled pieces are what METHOD sections 2-5 say."""

from __future__ import annotations

import numpy as np
import pytest

from frdsynth.problem.assemble import DesignData, Evaluator, Reference, trapezoid_weights
from frdsynth.solvers.base import SolverSettings, get_backend

from _synth_shared import small_problem

cp = pytest.importorskip("cvxpy")


def lmi_optimum(frd, spec, param, spectra, reference):
    """The paper's formulation, written independently of frdsynth.problem."""
    l, n, N = frd.n_plants, frd.n_channels, frd.omega.size
    p = param.order
    zi = np.exp(-1j * frd.omega * frd.Ts)
    delta = (1 - zi) ** spec.poles_at_one
    y = cp.Variable(p)
    x = cp.Variable((n, p + 1))
    Zy = zi[:, None] ** np.arange(1, p + 1)
    Zx = zi[:, None] ** np.arange(p + 1)
    Y = 1 + Zy @ y
    X = [Zx @ x[j] for j in range(n)]
    eps = spec.margin

    def P(i, act):
        return cp.multiply(delta, Y) + sum(cp.multiply(delta * frd.response[i, j], X[j]) for j in act)

    def Pc(i, act):
        if reference is None:
            return np.ones(N)
        den, num = reference.param.polynomials(reference.theta)
        Yc = np.polyval(den[::-1], zi)
        return delta * Yc + sum(delta * frd.response[i, j] * np.polyval(num[j][::-1], zi) for j in act)

    def numer(m, ch, i, act):
        if m == "S":
            return cp.multiply(delta, Y)
        if m == "T":
            return sum(cp.multiply(delta * frd.response[i, j], X[j]) for j in act)
        j = frd.channel_names.index(ch)
        return cp.multiply(delta, X[j]) if m == "U" else cp.multiply(delta * frd.response[i, j], X[j])

    cons = []
    allc = tuple(range(n))
    for c in spec.hinf:
        act = allc if c.actuators is None else tuple(frd.channel_names.index(a) for a in c.actuators)
        W = c.weight.magnitude(frd.omega)
        for i in range(l):
            pc = Pc(i, act)
            u = np.conj(pc) / np.abs(pc)
            t = (1 - eps) * cp.real(cp.multiply(u, P(i, act)))
            v = cp.multiply(W, numer(c.map, c.channel, i, act))
            for k in range(N):
                cons.append(cp.bmat([[t[k], v[k]], [cp.conj(v[k]), t[k]]]) >> 0)
    w = trapezoid_weights(frd.omega) * frd.Ts / np.pi

    def h2_sum(term):
        act = allc if term.actuators is None else tuple(frd.channel_names.index(a) for a in term.actuators)
        D = spectra[term.spectrum].for_plants(l)
        G = cp.Variable((l, N))
        for i in range(l):
            pc = Pc(i, act)
            b = 2 * cp.real(cp.multiply(np.conj(pc), P(i, act))) - np.abs(pc) ** 2
            F = cp.multiply(D[i], numer(term.map, term.channel, i, act))
            for k in range(N):
                cons.append(cp.bmat([[G[i, k], F[k]], [cp.conj(F[k]), b[k]]]) >> 0)
        return G

    obj = sum(cp.sum(h2_sum(t) @ w) / l for t in spec.objective)
    for h in spec.h2:
        cons.append(sum(cp.sum(h2_sum(t) @ w) / l for t in h.terms) <= h.bound)
    # below the grid (data of the problem, taken from the assembly): the DC anchor P~(1) >= dc_floor and
    # the Re-condition at the extrapolated low-frequency points
    ev = Evaluator(frd, spec, param, spectra)
    dY = 0.0 if spec.poles_at_one else 1.0
    zl = ev.zi_low
    Yl = 1 + (zl[:, None] ** np.arange(1, p + 1)) @ y
    Xl = [(zl[:, None] ** np.arange(p + 1)) @ x[j] for j in range(n)]
    for act in sorted({allc if c.actuators is None else tuple(frd.channel_names.index(a) for a in c.actuators)
                       for c in spec.hinf}):
        for i in range(l):
            cons.append(dY * (1 + cp.sum(y)) + sum(ev.Gt_dc[i, j] * cp.sum(x[j]) for j in act) >= spec.dc_floor)
            Pl = cp.multiply(ev.delta_low, Yl) + sum(cp.multiply(ev.Gt_low[i, j], Xl[j]) for j in act)
            if reference is None:
                ul = np.ones(zl.size)
            else:
                ul = np.conj(ev.P_low_at(reference.theta, act, reference.param)[i])
                ul = ul / np.abs(ul)
            cons.append(cp.real(cp.multiply(ul, Pl)) >= 0)
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9)
    assert prob.status in ("optimal", "optimal_inaccurate"), prob.status
    return prob.value, np.concatenate([y.value, x.value.ravel()])


@pytest.mark.parametrize("seed", [0])
def test_soc_form_equals_lmi_form(seed):
    frd, spec, param, spectra = small_problem(n_plants=3, n_freq=20, seed=seed, order=3)
    dd = DesignData(frd, spec, param, spectra)
    backend = get_backend("clarabel")
    st = SolverSettings(tol_gap=1e-10, tol_feas=1e-10)
    # plain form
    sol = backend.solve(dd.problem(None), st)
    assert sol.status.ok
    ref_val, ref_theta = lmi_optimum(frd, spec, param, spectra, None)
    print("plain", sol.objective, ref_val)
    assert sol.objective == pytest.approx(ref_val, rel=1e-5)
    # phase-aligned form around the plain solution
    ref = Reference(param, sol.theta)
    sol2 = backend.solve(dd.problem(ref), st)
    assert sol2.status.ok
    ref_val2, _ = lmi_optimum(frd, spec, param, spectra, ref)
    print("aligned", sol2.objective, ref_val2)
    assert sol2.objective == pytest.approx(ref_val2, rel=1e-5)
    # the aligned step cannot be worse than the point it linearises at (METHOD section 5)
    assert sol2.objective <= dd.objective_at(sol.theta) * (1 + 1e-6)


def test_rigid_body_pieces():
    """With poles at z = 1, P~ = Delta (Y + G X) is finite on the grid and the maps are N/P~."""
    frd, spec, param, spectra = small_problem(rigid=True, n_freq=20, order=4)
    dd = DesignData(frd, spec, param, spectra)
    theta = np.random.default_rng(3).standard_normal(param.n_theta) * 0.1
    ctrl = param.controller(theta)
    K = ctrl.freq_response(frd.omega)
    L = np.einsum("ijk,jk->ik", frd.response, K)
    S = dd.map_at(theta, "S")
    np.testing.assert_allclose(S, 1 / (1 + L), rtol=1e-9)
    U = dd.map_at(theta, "U", "b")
    np.testing.assert_allclose(U, K[1][None] / (1 + L), rtol=1e-9)
    # affine tensors agree with the polynomial evaluation
    P0, Pt = dd.P_affine((0, 1))
    np.testing.assert_allclose(P0 + Pt @ theta, dd.P_at(theta, (0, 1)), rtol=1e-12, atol=1e-12)


def test_h2_term_matches_parseval():
    """||H||_2^2 = (Ts/pi) int_0^{pi/Ts} |H|^2: for H = 1 (S with X = 0) and a flat spectrum sigma,
    the term is sigma^2 (to the trapezoid rule over the grid's span)."""
    frd, spec, param, spectra = small_problem(n_freq=200)
    dd = DesignData(frd, spec, param, spectra)
    theta = np.zeros(param.n_theta)
    from frdsynth.spec import H2Term

    v = dd.term_values(theta, H2Term("S", "flat"))
    span = (frd.omega[-1] - frd.omega[0]) / (np.pi / frd.Ts)
    np.testing.assert_allclose(v, 0.3**2 * span, rtol=1e-12)
