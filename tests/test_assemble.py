"""The SOC form equals the paper's LMI form (independent CVXPY formulation with 2x2 complex Hermitian
LMIs as PSD constraints), and the assembled pieces are what METHOD sections 2-5 say."""

from __future__ import annotations

import numpy as np
import pytest

from frdsynth.analysis import trapezoid_weights
from frdsynth.maps import Evaluator, Reference
from frdsynth.problem.assemble import DesignData
from frdsynth.solvers.base import SolverSettings, Status, get_backend

from _synth_shared import small_problem

cp = pytest.importorskip("cvxpy")

# gap and feasibility tolerance of every solve in the equivalence test (both forms, both steps)
TOL = 1e-8


def _hermitian_2x2(a, v, b):
    """The 2x2 LMIs [[a_k, v_k], [conj v_k, b_k]] >= 0 for every k (a, b real, v complex, length N). The
    entries are first named by variables equal to them: indexing the expression trees themselves made CVXPY
    copy a whole tree per entry (its canonicalisation took 10-20 s of the test; now under 2 s)."""
    names = []
    for e in (a, v, b):
        w = cp.Variable(e.shape, complex=e.is_complex())
        names.append(w)
        yield w == e
    a, v, b = names
    for k in range(a.shape[0]):
        yield cp.bmat([[a[k], v[k]], [cp.conj(v[k]), b[k]]]) >> 0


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

    def numer(m, ch, i, act, output=None):
        # to a performance output z = d + sum_j G_zj u_j: S = (Y + sum_j (G_j - G_zj) X_j)/P, T and Y_j with G_z
        Gz = frd.response if output is None else frd.outputs[output]
        if m == "S":
            return cp.multiply(delta, Y) + sum(cp.multiply(delta * (frd.response[i, j] - Gz[i, j]), X[j]) for j in act)
        if m == "T":
            return sum(cp.multiply(delta * Gz[i, j], X[j]) for j in act)
        j = frd.channel_names.index(ch)
        return cp.multiply(delta, X[j]) if m == "U" else cp.multiply(delta * Gz[i, j], X[j])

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
            cons.extend(_hermitian_2x2(t, v, t))
    w = trapezoid_weights(frd.omega) * frd.Ts / np.pi

    def h2_sum(term):
        act = allc if term.actuators is None else tuple(frd.channel_names.index(a) for a in term.actuators)
        D = np.sqrt(term.scale) * spectra[term.spectrum].for_plants(l)
        G = cp.Variable((l, N))
        for i in range(l):
            pc = Pc(i, act)
            b = 2 * cp.real(cp.multiply(np.conj(pc), P(i, act))) - np.abs(pc) ** 2
            F = cp.multiply(D[i], numer(term.map, term.channel, i, act, term.output))
            cons.extend(_hermitian_2x2(G[i], F, b))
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
    prob.solve(solver="CLARABEL", tol_gap_abs=TOL, tol_gap_rel=TOL, tol_feas=TOL)
    assert prob.status == "optimal", prob.status
    return prob.value, np.concatenate([y.value, x.value.ravel()])


def objective_hessian(prob, theta):
    """Hessian in theta of the SOC problem's objective with every objective gamma at its least value.

    On the boundary of an H2 cone s = a - g gamma (a = h - G theta, g^T J g = 0 with J = diag(1, -1, ..))
    the terms in gamma^2 cancel, so gamma = q / (2 l) with q = a^T J a and l = g^T J a (l affine in theta).
    """
    H = np.zeros((prob.n_theta, prob.n_theta))
    for blk in prob.soc:
        if blk.gamma_index is None or not prob.c_gamma[blk.gamma_index].any():
            continue
        J = np.r_[1.0, -np.ones(blk.dim - 1)]
        G, g = blk.G, blk.g
        assert np.allclose(np.sum(J * g * g, axis=1), 0.0), blk.name
        a = blk.h - np.einsum("kdn,n->kd", G, theta)
        q, l = np.sum(J * a * a, axis=1)[:, None, None], np.sum(J * g * a, axis=1)[:, None, None]
        dq = -2 * np.einsum("kdn,kd->kn", G, J * a)
        dl = -np.einsum("kdn,kd->kn", G, J * g)
        d2q = 2 * np.einsum("kdn,d,kdm->knm", G, J, G)
        dq_dl = dq[:, :, None] * dl[:, None, :]
        d2 = d2q / l - (dq_dl + dq_dl.transpose(0, 2, 1)) / l**2 + 2 * q * dl[:, :, None] * dl[:, None, :] / l**3
        H += np.einsum("k,knm->nm", prob.c_gamma[blk.gamma_index] / 2, d2)
    return H


@pytest.mark.parametrize("seed, n_plants, n_freq", [
    (0, 2, 8),  # one small instance in the default run
    pytest.param(0, 3, 20, marks=pytest.mark.slow),
    pytest.param(1, 3, 20, marks=pytest.mark.slow),
])
def test_soc_form_equals_lmi_form(seed, n_plants, n_freq):
    """Both forms have one optimum: the objectives agree to rel 1e-6, the controllers in the metric the
    objective defines.

    At these optima only the objective's own cones are active, so theta minimises a smooth convex f
    (every gamma at its least value); its Hessian H is positive definite (theta is unique) but has a
    condition number of about 1e7 (eigenvalues 2e-8 .. 0.3 for seeds 0..5). A solve stopped at gap and
    feasibility TOL leaves f within eps = TOL max(1, |f|) of the optimum, so ||theta - theta*||_H <=
    sqrt(2 eps) for each form and 0.5 ||dtheta||_H^2 <= 4 eps between them (measured: <= 3.1e-9 for
    eps = 1e-8, seeds 0..5). A Euclidean tolerance justified the same way would be sqrt(8 eps / lambda_min)
    ~ 2 along the weakest direction (|theta| ~ 5..10; measured |dtheta| up to 0.41): too loose to fail.
    """
    frd, spec, param, spectra = small_problem(n_plants=n_plants, n_freq=n_freq, seed=seed, order=3)
    dd = DesignData(frd, spec, param, spectra)
    backend = get_backend("clarabel")
    st = SolverSettings(tol_gap=TOL, tol_feas=TOL)
    # plain form, then the phase-aligned form around the plain solution
    reference = None
    for step in ("plain", "aligned"):
        prob = dd.problem(reference)
        sol = backend.solve(prob, st)
        assert sol.status == Status.OPTIMAL, step
        ref_val, ref_theta = lmi_optimum(frd, spec, param, spectra, reference)
        assert sol.objective == pytest.approx(ref_val, rel=1e-6), step
        eps = TOL * max(1.0, abs(ref_val))
        d = ref_theta - sol.theta
        assert 0.5 * d @ objective_hessian(prob, sol.theta) @ d <= 4 * eps, step
        if reference is not None:
            # the aligned step cannot be worse than the point it linearises at (METHOD section 5)
            assert sol.objective <= dd.objective_at(reference.theta) * (1 + 1e-6)
        reference = Reference(param, sol.theta)


def test_outputs_and_shared_numerators_equal_lmi_form():
    """H2 terms to a performance output (FRD.outputs), several on one numerator (the assembly shares one
    pair of cone rows between them), with scales: the SOC optimum equals the LMI form's, which keeps one
    slack per term (tolerance as in :func:`test_soc_form_equals_lmi_form`)."""
    from dataclasses import replace

    from frdsynth.frd import FRD
    from frdsynth.spec import H2Term

    frd, spec, param, spectra = small_problem(n_plants=2, n_freq=8, seed=2, order=3)
    zi = np.exp(-1j * frd.omega * frd.Ts)
    gz = frd.response * (1 + 0.4 * zi)[None, None, :] - 0.1 * zi  # another output, e.g. between samples
    frd = FRD(frd.omega, frd.response, frd.Ts, frd.plant_names, frd.channel_names, outputs={"z": gz})
    spec = replace(spec, objective=(
        H2Term("S", "lowpass", scale=0.5), H2Term("S", "flat", scale=0.5), H2Term("T", "flat", scale=0.5),
        H2Term("S", "lowpass", scale=0.5, output="z"), H2Term("S", "flat", scale=0.5, output="z"),
        H2Term("T", "flat", scale=0.5, output="z")))
    dd = DesignData(frd, spec, param, spectra)
    prob = dd.problem(None)
    # one pair of rows per numerator (S, T, S@z, T@z) besides the cone's two
    assert max(b.dim for b in prob.soc if b.name.startswith("H2 objective")) == 2 + 2 * 4
    sol = get_backend("clarabel").solve(prob, SolverSettings(tol_gap=TOL, tol_feas=TOL))
    assert sol.status == Status.OPTIMAL
    ref_val, ref_theta = lmi_optimum(frd, spec, param, spectra, None)
    assert sol.objective == pytest.approx(ref_val, rel=1e-6)
    # the true objective of the solution is what the evaluator computes for the output's maps
    ev = Evaluator(frd, spec, param, spectra)
    K = param.controller(sol.theta).freq_response(frd.omega)
    L = np.einsum("ijk,jk->ik", frd.response, K)
    Lz = np.einsum("ijk,jk->ik", gz, K)
    Sz = (1 + L - Lz) / (1 + L)
    np.testing.assert_allclose(ev.map_at(sol.theta, "S", output="z"), Sz, rtol=1e-9)
    np.testing.assert_allclose(ev.map_at(sol.theta, "T", output="z"), Lz / (1 + L), rtol=1e-9)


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
