"""Conformance suite: every solver backend on small problems with known optima, infeasible and unbounded
problems, and random problems with the synthesis structure (the IPM against Clarabel)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from _synthetic import random_synthesis_problem
from frdsynth.problem.cones import ConicProblem, LinearBlock, SOCBlock
from frdsynth.solvers.base import SolverInfo, SolverSettings, Status, get_backend

BACKENDS = ["clarabel", "ipm"]
SETTINGS = SolverSettings()


def _lin(name, Gt, h, kind="nonneg", n_gamma=0):
    Gt = np.atleast_2d(np.asarray(Gt, float))
    return LinearBlock(name, Gt, sp.csr_matrix((Gt.shape[0], n_gamma)), np.asarray(h, float), kind)


def _soc(name, G, h, gamma_index=None, g=None):
    return SOCBlock(name, np.asarray(G, float), np.asarray(h, float), gamma_index, g)


def _solve(backend, problem):
    return get_backend(backend).solve(problem, SETTINGS)


# ---- small problems with closed-form optima -------------------------------------------------------
def lp():
    """min x1 + x2  s.t.  x1 >= 1, x2 >= 2: optimum 3 at (1, 2)."""
    return ConicProblem(np.array([1.0, 1.0]), np.zeros(0), (), (_lin("lb", -np.eye(2), [-1, -2]),)), 3.0, [1, 2]


def least_squares():
    """min t  s.t.  ||A x - b|| <= t: optimum the least-squares residual."""
    rng = np.random.default_rng(3)
    A, b = rng.standard_normal((6, 2)), rng.standard_normal(6)
    G = np.zeros((1, 7, 3))
    G[0, 0, 2] = -1.0
    G[0, 1:, :2] = A
    h = np.concatenate([[0.0], b])[None, :]
    x, res, *_ = np.linalg.lstsq(A, b, rcond=None)
    t = np.linalg.norm(A @ x - b)
    return ConicProblem(np.array([0.0, 0.0, 1.0]), np.zeros(0), (_soc("ls", G, h),)), t, [*x, t]


def disc():
    """min -x2  s.t.  ||(x1 - 0.5, x2)|| <= 1 (a 3-cone): optimum -1 at (0.5, 1)."""
    G = np.array([[[0.0, 0.0], [-1.0, 0.0], [0.0, -1.0]]])
    h = np.array([[1.0, -0.5, 0.0]])
    return ConicProblem(np.array([0.0, -1.0]), np.zeros(0), (_soc("disc", G, h),)), -1.0, [0.5, 1.0]


def _two_h2_cones():
    """Gamma_i >= theta_i^2, i = 1, 2: the H2 4-cones ||(2 theta_i, Gamma_i - 1)|| <= Gamma_i + 1 (b = 1)."""
    G = np.zeros((2, 4, 2))
    G[0, 1, 0] = -2.0
    G[1, 1, 1] = -2.0
    h = np.tile([1.0, 0.0, 0.0, -1.0], (2, 1))
    g = np.tile([-1.0, 0.0, 0.0, -1.0], (2, 1))
    return (_soc("h2", G, h, np.array([0, 1]), g),)


def h2_pair():
    """min G1 + G2  s.t.  G_i >= theta_i^2 (the H2 4-cone with b = 1), theta_1 + theta_2 = 2 (a zero
    row), theta_1 <= 5: optimum 2 at theta = (1, 1), Gamma = (1, 1)."""
    soc = _two_h2_cones()
    lin = (_lin("sum", [[1.0, 1.0]], [2.0], "zero", 2), _lin("ub", [[1.0, 0.0]], [5.0], "nonneg", 2))
    return ConicProblem(np.zeros(2), np.ones(2), soc, lin), 2.0, [1.0, 1.0]


def averaged_h2():
    """Gamma entries coupled by one row, one gamma in no cone: min G1 + G2 + 3 G3 - t1 - t2 s.t.
    G_i >= t_i^2 (4-cones), G1 + G2 + G3 >= 1, G3 >= 0. With t_i = sqrt(G_i) the cost is
    sum (G_i - sqrt(G_i)) + 3 G3; the row is active, G3 = 0 (its price 3 exceeds the marginal cost
    1 - 1/(2 sqrt(1/2)) of G_i), so G_i = 1/2, t_i = sqrt(1/2), optimum 1 - sqrt(2)."""
    soc = _two_h2_cones()
    row = LinearBlock("avg", np.zeros((1, 2)), sp.csr_matrix([[-1.0, -1.0, -1.0]]), np.array([-1.0]))
    pos = LinearBlock("g3", np.zeros((1, 2)), sp.csr_matrix([[0.0, 0.0, -1.0]]), np.array([0.0]))
    r = np.sqrt(0.5)
    return ConicProblem(-np.ones(2), np.array([1.0, 1.0, 3.0]), soc, (row, pos)), 1 - np.sqrt(2), [r, r]


KNOWN = [lp, least_squares, disc, h2_pair, averaged_h2]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("make", KNOWN, ids=lambda f: f.__name__)
def test_known_optimum(backend, make):
    problem, opt, theta = make()
    sol = _solve(backend, problem)
    assert sol.status == Status.OPTIMAL
    assert sol.objective == pytest.approx(opt, rel=1e-6, abs=1e-7)
    # theta is fixed by a quadratic objective in some of these: accurate to about sqrt(tol_gap)
    np.testing.assert_allclose(sol.theta, theta, rtol=2e-4, atol=2e-4)
    assert len(sol.dual_soc) == len(problem.soc)
    for blk, z in zip(problem.soc, sol.dual_soc):
        assert z.shape == (blk.count, blk.dim)


def primal_infeasible_lp():
    """x >= 1 and x <= 0."""
    return ConicProblem(np.array([1.0]), np.zeros(0), (), (_lin("box", [[-1.0], [1.0]], [-1.0, 0.0]),))


def primal_infeasible_soc():
    """||x|| <= 1 and x_1 >= 2."""
    G = np.array([[[0.0, 0.0], [-1.0, 0.0], [0.0, -1.0]]])
    soc = (_soc("ball", G, np.array([[1.0, 0.0, 0.0]])),)
    return ConicProblem(np.array([1.0, 1.0]), np.zeros(0), soc, (_lin("lb", [[-1.0, 0.0]], [-2.0]),))


def dual_infeasible_soc():
    """min -x_1  s.t.  |x_2| <= x_1: unbounded."""
    G = np.array([[[-1.0, 0.0], [0.0, -1.0]]])
    soc = (_soc("cone", G, np.zeros((1, 2))),)
    return ConicProblem(np.array([-1.0, 0.0]), np.zeros(0), soc)


def dual_infeasible_lp():
    """min -x_1 - x_2  s.t.  x >= 0, x_1 <= 1: unbounded in x_2."""
    return ConicProblem(np.array([-1.0, -1.0]), np.zeros(0), (),
                        (_lin("box", [[-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]], [0.0, 0.0, 1.0]),))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    "make, expected",
    [
        (primal_infeasible_lp, Status.PRIMAL_INFEASIBLE),
        (primal_infeasible_soc, Status.PRIMAL_INFEASIBLE),
        (dual_infeasible_soc, Status.DUAL_INFEASIBLE),
        (dual_infeasible_lp, Status.DUAL_INFEASIBLE),
    ],
    ids=["infeasible-lp", "infeasible-soc", "unbounded-soc", "unbounded-lp"],
)
def test_infeasibility_status(backend, make, expected):
    sol = _solve(backend, make())
    assert sol.status == expected


def test_primal_certificate():
    """The IPM's duals for a primal-infeasible problem form a certificate, in original units:
    z in K*, G^T z = 0, h^T z < 0."""
    problem = primal_infeasible_soc()
    sol = _solve("ipm", problem)
    assert sol.status == Status.PRIMAL_INFEASIBLE
    blk, z = problem.soc[0], sol.dual_soc[0]
    lin, y = problem.linear[0], sol.dual_linear[0]
    assert np.all(z[:, 0] >= np.linalg.norm(z[:, 1:], axis=1) * (1 - 1e-9))
    assert np.all(y >= 0)
    gtz = np.einsum("kdn,kd->n", blk.G, z) + lin.G_theta.T @ y
    hz = float(np.sum(blk.h * z) + lin.h @ y)
    assert hz < 0
    assert np.abs(gtz).max() <= 1e-7 * abs(hz)


# ---- random problems with the synthesis structure ----------------------------------------------------
@pytest.fixture(scope="module")
def structured_pairs():
    cases = [
        dict(n_theta=6, n_hinf=300, n_h2=100, seed=0, h2_terms=2),
        dict(n_theta=12, n_hinf=800, n_h2=300, seed=1, h2_terms=3),
        dict(n_theta=20, n_hinf=1500, n_h2=500, seed=2, h2_terms=2, coupling=False),
        dict(n_theta=8, n_hinf=400, n_h2=0, seed=3),
        # the factored (polynomial) cone rows the synthesis produces
        dict(n_theta=38, n_hinf=1800, n_h2=400, seed=4, h2_terms=2, factored=True),
        dict(n_theta=14, n_hinf=900, n_h2=300, seed=5, h2_terms=3, factored=True, points=7),
    ]
    out = []
    for kw in cases:
        p = random_synthesis_problem(**kw)
        out.append((kw, p, _solve("clarabel", p), _solve("ipm", p)))
    return out


def test_structured_agrees_with_clarabel(structured_pairs):
    for kw, p, ref, sol in structured_pairs:
        assert ref.status == Status.OPTIMAL, kw
        assert sol.status == Status.OPTIMAL, kw
        assert sol.objective == pytest.approx(ref.objective, rel=1e-6, abs=1e-9), kw
        scale = max(1.0, np.linalg.norm(ref.theta))
        assert np.linalg.norm(sol.theta - ref.theta) <= 1e-4 * scale, kw
        # the IPM's point is feasible for the original (unscaled) problem
        for m in p.soc_margins(sol.theta, sol.gamma).values():
            assert m.min() >= -1e-7 * max(1.0, np.abs(p.soc[0].h).max())


def test_structured_iteration_counts(structured_pairs):
    for kw, _, _, sol in structured_pairs:
        assert sol.iterations <= 40, kw


def test_log_and_info():
    lines = []
    p = random_synthesis_problem(6, 200, 50, seed=7)
    sol = get_backend("ipm").solve(p, SolverSettings(verbose=True, log=lines.append))
    assert sol.status == Status.OPTIMAL
    assert len(lines) == sol.iterations + 2  # header, one line per iterate (iterate 0 included)
    quiet = get_backend("ipm").solve(p, SolverSettings(verbose=False, log=lines.append))
    assert len(lines) == sol.iterations + 2 and quiet.status == Status.OPTIMAL


@pytest.mark.parametrize("backend", BACKENDS)
def test_info_record(backend):
    """Every backend fills the one typed info record (SolverInfo): residuals and gap within the
    tolerances at an optimum, the size of the standard form, setup time and memory."""
    p = random_synthesis_problem(6, 200, 50, seed=7)
    sol = _solve(backend, p)
    assert sol.status == Status.OPTIMAL
    info = sol.info
    assert isinstance(info, SolverInfo)
    assert set(info.residuals()) == {"primal_residual", "dual_residual", "relative_gap"}
    assert max(info.primal_residual, info.dual_residual) <= SETTINGS.tol_feas
    assert info.relative_gap <= SETTINGS.tol_gap
    _, A, _, _ = p.to_standard()
    assert (info.rows, info.cols) == A.shape
    assert 0 < info.setup_time_s <= sol.solve_time_s
    assert info.peak_rss_mb > 0
    if backend == "clarabel":
        assert info.native_status == "Solved"
    else:
        assert info.native_status is None and info.extra["cones"] == p.n_cones


def test_max_iterations_status():
    p = random_synthesis_problem(6, 200, 50, seed=8)
    sol = get_backend("ipm").solve(p, SolverSettings(max_iter=2))
    assert sol.status == Status.MAX_ITERATIONS
    assert sol.iterations == 2


# ---- the real benchmark problems (METHOD section 9's paper design) ------------------------------------
def _paper_problems(points: int):
    """K_0 and the first H2 step of the ``best`` preset at p = 12 (METHOD section 9's prototype design) on
    its grid, the H2 step linearised at the IPM's K_0. (The ``paper`` preset's plain-form K_0 is
    infeasible: both backends report it, see test_paper_preset_k0_infeasible.)"""
    from frdsynth.hdd import params as P
    from frdsynth.hdd.design import oracle
    from frdsynth.hdd.lifting import CHANNELS
    from frdsynth.hdd.presets import get_preset, preset_grid
    from frdsynth.parametrization import Parametrization
    from frdsynth.maps import Reference
    from frdsynth.problem.assemble import DesignData

    pre = get_preset("best")
    frd, spectra = oracle(preset_grid(points))
    param = Parametrization(12, CHANNELS, P.TS)  # METHOD section 9's order, whatever the preset's
    dd = DesignData(frd, pre.spec, param, spectra)
    k0 = dd.problem(None, with_objective=False, with_h2_constraints=False)
    theta0 = _solve("ipm", k0).theta
    return k0, dd.problem(Reference(param, theta0))


def _compare_real(points: int):
    k0, h2 = _paper_problems(points)
    for backend in BACKENDS:
        assert _solve(backend, k0).status.ok, backend
    ref, sol = _solve("clarabel", h2), _solve("ipm", h2)
    assert ref.status.ok and sol.status == Status.OPTIMAL
    assert sol.objective == pytest.approx(ref.objective, rel=1e-6)
    assert sol.iterations <= 45
    for m in h2.soc_margins(sol.theta, sol.gamma).values():
        assert m.min() >= -1e-6


def test_paper_preset_k0_infeasible():
    pytest.importorskip("frdsynth.hdd.presets")
    from frdsynth.hdd import params as P
    from frdsynth.hdd.design import oracle
    from frdsynth.hdd.lifting import CHANNELS
    from frdsynth.hdd.presets import get_preset, preset_grid
    from frdsynth.parametrization import Parametrization
    from frdsynth.problem.assemble import DesignData

    pre = get_preset("paper")
    # the design's own grid with the structured solver; both backends on 100 points (Clarabel took 7.3 s on
    # the 300-point problem, 1.1 s on this one)
    for n, backends in ((300, ("ipm",)), (100, BACKENDS)):
        frd, spectra = oracle(preset_grid(n))
        dd = DesignData(frd, pre.spec, Parametrization(pre.order, CHANNELS, P.TS), spectra)
        k0 = dd.problem(None, with_objective=False, with_h2_constraints=False)
        for backend in backends:
            assert _solve(backend, k0).status == Status.PRIMAL_INFEASIBLE, (n, backend)


def test_paper_problems_n100(solver_kernels_compiled):
    """The paper's problems at N = 100: both backends agree (:func:`_compare_real`). And the test session's
    warm-up (``conftest.solver_kernels_compiled``) had compiled every kernel these solves use: they compile
    no new specialisation, so that the processes the tests start load them all from the cache."""
    pytest.importorskip("frdsynth.hdd.presets")
    from frdsynth.solvers import ipm_kernels as kr

    def compiled():
        return {name: len(f.signatures) for name, f in vars(kr).items() if hasattr(f, "signatures")}

    before = compiled()
    _compare_real(100)
    assert compiled() == before


@pytest.mark.slow  # 23 s (the N = 100 instance above in the default run)
def test_paper_problems_n300():
    pytest.importorskip("frdsynth.hdd.presets")
    _compare_real(300)


@pytest.mark.slow
def test_paper_problems_n3000():
    pytest.importorskip("frdsynth.hdd.presets")
    _compare_real(3000)


@pytest.mark.parametrize("kernels", ["serial", "parallel"])
def test_factored_rows_equal_dense_products(kernels):
    """The IPM's factored G (per-point polynomial evaluations and power sums) against the dense G that
    PolyRows materialises: G x, G^T v and the reduced matrix sum_k G_k^T W_k^-2 G_k (no gamma, so no
    elimination term) agree to rounding, with the kernels on one thread (as the solver runs this size) and
    on all of them (as it runs the large problems: the default run's one check of the parallel kernels)."""
    from frdsynth.solvers import ipm_kernels as kr

    with kr.kernel_threads(0 if kernels == "serial" else kr.SERIAL_BELOW):
        _check_factored_rows()


def _check_factored_rows():
    from frdsynth.solvers.ipm_data import build
    from frdsynth.solvers.ipm_kkt import KKTSystem

    p = random_synthesis_problem(17, 120, 60, seed=11, h2_terms=2, factored=True, points=9, coupling=False)
    data = build(p)
    rng = np.random.default_rng(0)
    # dense scaled G of the cone rows, in the solver's row order (blocks one after another, cone-major)
    Gd = np.concatenate([b.G.reshape(-1, p.n_theta) for b in p.soc])
    sig_row = np.repeat(data.sig, np.diff(data.off))
    Gs = Gd * data.d_theta[None, :] / sig_row[:, None]
    x = rng.standard_normal((data.n, 2))
    x[data.n_theta :] = 0.0  # theta part only: the gamma part is a plain scatter
    y = data.matvec(x)[data.m_lin :]
    np.testing.assert_allclose(y, Gs @ x[: data.n_theta], rtol=1e-10, atol=1e-12 * np.abs(y).max())
    v = rng.standard_normal((data.m, 3))
    v[: data.m_lin] = 0.0
    gt = data.rmatvec(v)[: data.n_theta]
    np.testing.assert_allclose(gt, Gs.T @ v[data.m_lin :], rtol=1e-10, atol=1e-12 * np.abs(gt).max())
    # a random NT scaling (w with w^T J w = 1, eta > 0) and W^-2 = eta^-2 (2 (J w)(J w)^T - J) per cone
    w = rng.standard_normal(data.m_soc) * 0.5
    eta = rng.uniform(0.5, 2.0, data.n_cones)
    H = np.zeros((data.m_soc, data.m_soc))
    for k in range(data.n_cones):
        a, b = data.off[k], data.off[k + 1]
        t = w[a + 1 : b] @ w[a + 1 : b]
        w[a] = np.sqrt(1.0 + t)
        Jw = w[a:b].copy()
        Jw[1:] *= -1
        J = -np.eye(b - a)
        J[0, 0] = 1.0
        H[a:b, a:b] = (2 * np.outer(Jw, Jw) - J) / eta[k] ** 2
    kkt = KKTSystem(data, delta=0.0)
    g_soc, data.g_soc = data.g_soc, np.zeros_like(data.g_soc)  # no gamma: S is G^T W^-2 G itself
    gidx, data.gidx = data.gidx, np.full_like(data.gidx, -1)
    captured = {}
    kkt._assemble = lambda S: captured.setdefault("S", S)
    kkt.factor(w, eta, np.ones(data.m_lin))
    data.g_soc, data.gidx = g_soc, gidx
    S_dense = Gs.T @ H @ Gs
    np.testing.assert_allclose(captured["S"], S_dense, rtol=1e-9, atol=1e-11 * np.abs(S_dense).max())


def test_k0_infeasible_on_a_subset_of_the_points_skips_the_whole_grid(monkeypatch):
    """K_0's plain form infeasible on points spread over the grid is infeasible on the grid (its constraints
    are a subset): the design goes straight to the S constraints alone, and everything after is the same as
    when the whole grid's problem is solved first."""
    pytest.importorskip("frdsynth.hdd.presets")
    from frdsynth import synthesis
    from frdsynth.hdd import params as P
    from frdsynth.hdd.design import oracle
    from frdsynth.hdd.lifting import CHANNELS
    from frdsynth.hdd.presets import get_preset, preset_grid
    from frdsynth.parametrization import Parametrization

    pre = get_preset("paper")
    frd, spectra = oracle(preset_grid(60))

    def run(points):
        lines = []
        monkeypatch.setattr(synthesis, "SUBSET_POINTS", points)
        res = synthesis.synthesize(frd, pre.spec, Parametrization(8, CHANNELS, P.TS), spectra=spectra, iterations=1,
                                   progress=lines.append)
        return res, lines

    whole, w_lines = run(10**9)
    sub, s_lines = run(30)
    assert any(ln.startswith("note: the plain form is primal infeasible; starting from") for ln in w_lines)
    assert any(ln.startswith("note: the plain form is primal infeasible (on 30 of the") for ln in s_lines)
    assert whole.objective_history == sub.objective_history
    np.testing.assert_array_equal(whole.theta, sub.theta)
    assert sub.timing_s["solves"] == whole.timing_s["solves"]  # the subset's solve instead of the whole grid's
