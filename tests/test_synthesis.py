"""The iterated convex program on small random instances (the benchmark runs live in test_hdd_design)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from frdsynth.errors import InfeasibleError, ValidationError
from frdsynth.frd import FRD
from frdsynth.parametrization import INTEGRATOR, Parametrization
from frdsynth.spec import HinfConstraint, Spec, Weight
from frdsynth.synthesis import synthesize
from frdsynth.verify import CheckStatus, estimate_poles_at_one, verify_design, winding_numbers

from _synth_shared import TS, oracle_for, random_plants, small_problem


def _model_poles(oracle):
    """The pole count at z = 1 read from the model's response well below the design grid (the design
    grid starts at 1 % of Nyquist, inside channel b's low-pass corner, where the data cannot tell)."""
    frd, _ = oracle(np.geomspace(1e-5, 1e-3, 40) * np.pi / TS)
    return estimate_poles_at_one(frd)


def _true_radius(n_plants, controller, *, seed=0):
    """Largest closed-loop pole radius of the plants of ``random_plants(..., rigid=True)`` (same random
    draws) with ``controller``, from the characteristic polynomial Y D_a D_b + X_a N_a D_b + X_b N_b D_a
    (coefficients of z^0, z^-1, ...)."""
    rng = np.random.default_rng(seed)

    def add(*polys):
        out = np.zeros(max(p.size for p in polys))
        for p in polys:
            out[: p.size] += p
        return out

    out = 0.0
    for _ in range(n_plants):
        parts = []
        for j in range(2):
            k = (1.0 + 0.5 * j) * (1 + 0.1 * rng.standard_normal())
            p = 0.6 + 0.2 * j + 0.05 * rng.random()
            parts.append((np.array([k * (1 - p) ** 2]), np.array([1.0, -2 * p, p * p])))
            if j == 0:  # the rigid channel: 0.05 (1 + 0.05 n) z^-1 / (1 - z^-1)^2
                parts[0] = (np.array([0.0, 0.05 * (1 + 0.05 * rng.standard_normal())]), np.array([1.0, -2.0, 1.0]))
        (Na, Da), (Nb, Db) = parts
        char = add(np.convolve(controller.den, np.convolve(Da, Db)),
                   np.convolve(controller.num[0], np.convolve(Na, Db)),
                   np.convolve(controller.num[1], np.convolve(Nb, Da)))
        out = max(out, float(np.max(np.abs(np.roots(np.trim_zeros(char, "b"))))))
    return out


@pytest.mark.parametrize("solver", ["clarabel", "ipm"])
def test_true_objective_never_increases(solver):
    frd, spec, param, spectra = small_problem(n_plants=3, n_freq=60, order=4, rigid=True)
    res = synthesize(frd, spec, param, spectra=spectra, iterations=4, rel_tol=0.0, solver=solver)
    h2 = [r.objective for r in res.history if r.kind == "h2"]
    assert len(h2) >= 2
    # each step's convex bound is at most the previous true objective (the previous controller is
    # feasible) and at least its own true objective (b <= |P|^2): so the true objective is monotone
    for prev, r in zip(res.history[1:], res.history[2:]):
        assert r.objective <= prev.objective * (1 + 1e-6)
        assert r.bound <= prev.objective * (1 + 1e-6)
        assert r.objective <= r.bound * (1 + 1e-6)
    for r in res.history[1:]:
        for g in r.groups:
            assert g.worst <= g.limit * (1 + 1e-6), g


def test_design_is_stable_by_winding_number():
    frd, spec, param, spectra = small_problem(n_plants=3, n_freq=80, order=4, rigid=True)
    oracle = oracle_for(3, rigid=True)
    res = synthesize(frd, spec, param, spectra=spectra, iterations=2, oracle=oracle)
    dense, _ = oracle(np.union1d(np.linspace(frd.omega[0], frd.omega[-1], 4000), res.design_omega))
    ver = verify_design(res.theta, spec, param, frd=dense, design_omega=res.design_omega,
                        poles=_model_poles(oracle))
    assert ver.status is CheckStatus.PASSED, ver.summary()
    assert _true_radius(3, res.controller) < 1.0
    # the same check on the design's own grid is no evidence
    on_grid = verify_design(res.theta, spec, param, frd=frd, design_omega=frd.omega, poles=_model_poles(oracle))
    assert all(c.status is CheckStatus.UNVERIFIED for c in on_grid.checks if c.name.startswith("Hinf"))


def test_winding_number_detects_encirclement():
    # P = (1 - 2 z^-1): a zero at z = 2 (outside the disc) -> one encirclement
    omega = np.linspace(1e-3, np.pi, 2000)
    zi = np.exp(-1j * omega)
    assert abs(winding_numbers((1 - 2 * zi)[None])[0]) == pytest.approx(1.0, abs=1e-3)
    assert abs(winding_numbers((1 - 0.5 * zi)[None])[0]) < 1e-3


def test_infeasible_spec_names_the_group():
    base = random_plants(2, 40, seed=2)
    # with a one-sample delay, |S| <= -40 dB everywhere is impossible (Bode's sensitivity integral)
    frd = FRD(base.omega, base.response * np.exp(-1j * base.omega * base.Ts), base.Ts,
              channel_names=base.channel_names)
    spec = Spec(hinf=(HinfConstraint("S", Weight.bound(0.01), name="Hinf tiny S"),))
    param = Parametrization(3, frd.channel_names, frd.Ts)
    with pytest.raises(InfeasibleError, match=r"Hinf tiny S.*Hz"):
        synthesize(frd, spec, param, iterations=1)


def test_order_below_fixed_factors_is_rejected():
    with pytest.raises(ValidationError, match="order 1"):
        Parametrization(1, ("a",), 1e-3, fixed_den=INTEGRATOR)
    with pytest.raises(ValidationError, match="below the degree"):
        Parametrization(2, ("a",), 1e-3, fixed_num={"a": [1, 0.5, 0.2, 0.1]})


def test_fixed_factors_are_kept():
    param = Parametrization(5, ("a", "b"), 1e-3, fixed_den=INTEGRATOR, fixed_num={"b": [1.0, 1.0]})
    theta = np.random.default_rng(0).standard_normal(param.n_theta)
    den, num = param.polynomials(theta)
    assert np.polyval(den[::-1], 1.0) == pytest.approx(0.0, abs=1e-12)  # integrator: Y(z=1) = 0
    assert np.polyval(num[1][::-1], -1.0) == pytest.approx(0.0, abs=1e-12)  # (1 + z^-1): zero at Nyquist
    np.testing.assert_allclose(param.theta_from_polynomials(den, num), theta, atol=1e-10)


def test_integrator_design_bootstraps_and_is_stable():
    frd, spec, param0, spectra = small_problem(n_plants=2, n_freq=80, order=5, rigid=True)
    param = Parametrization(5, frd.channel_names, frd.Ts, fixed_den=INTEGRATOR)
    oracle = oracle_for(2, rigid=True)
    res = synthesize(frd, spec, param, spectra=spectra, iterations=2, oracle=oracle)
    den = res.controller.den
    assert np.polyval(den[::-1], 1.0) == pytest.approx(0.0, abs=1e-10)
    dense, _ = oracle(np.linspace(frd.omega[0], frd.omega[-1], 20 * res.design_omega.size))
    ver = verify_design(res.theta, spec, param, frd=dense, design_omega=res.design_omega, poles=_model_poles(oracle))
    assert ver.status is CheckStatus.PASSED, ver.summary()
    assert _true_radius(2, res.controller) < 1.0


def test_design_grid_alone_is_no_evidence():
    """Without a model to refine the grid, verification on the design's own grid is unverified (no
    independent point), never a pass; on a dense grid of the model it passes, and the truth (closed-loop
    poles, radius 0.958) agrees."""
    frd, spec, param0, spectra = small_problem(n_plants=2, n_freq=80, order=5, rigid=True)
    param = Parametrization(5, frd.channel_names, frd.Ts, fixed_den=INTEGRATOR)
    res = synthesize(frd, spec, param, spectra=spectra, iterations=2)
    oracle = oracle_for(2, rigid=True)
    poles = _model_poles(oracle)
    dense, _ = oracle(np.union1d(np.linspace(frd.omega[0], frd.omega[-1], 4000), frd.omega))
    exact = verify_design(res.theta, spec, param, frd=dense, design_omega=frd.omega, poles=poles)
    on_grid = verify_design(res.theta, spec, param, frd=frd, design_omega=frd.omega, poles=poles)
    assert on_grid.status is CheckStatus.UNVERIFIED, on_grid.summary()
    assert [c.status for c in on_grid.checks if c.name.startswith("Hinf")] == [CheckStatus.UNVERIFIED] * 2
    assert exact.status is CheckStatus.PASSED, exact.summary()
    assert _true_radius(2, res.controller) < 1.0


def test_high_order_conversion_is_accurate():
    """p = 30: polynomial -> zpk -> polynomial and the state space keep the frequency response."""
    rng = np.random.default_rng(5)
    poles = 0.9 * np.exp(1j * np.linspace(0.1, 3.0, 15))
    den = np.real(np.poly(np.concatenate([poles, poles.conj()])))
    num = rng.standard_normal((2, 31)) * 0.1
    param = Parametrization(30, ("a", "b"), 1e-3)
    theta = param.theta_from_polynomials(den, num)
    ctrl = param.controller(theta)
    omega = np.linspace(1, np.pi / 1e-3, 500)
    K = ctrl.freq_response(omega)
    A, B, C, D = ctrl.ss()
    z = np.exp(1j * omega * 1e-3)
    Kss = np.stack([C @ np.linalg.solve(zk * np.eye(30) - A, B)[:, 0] + D[:, 0] for zk in z], axis=1)
    np.testing.assert_allclose(Kss, K, rtol=1e-8, atol=1e-10 * np.abs(K).max())
    zz, pp, kk = ctrl.paths[0].zpk()
    from frdsynth.controller import ControllerPath

    Kz = ControllerPath.from_zpk(zz, pp, kk).freq_response(z)
    np.testing.assert_allclose(Kz, K[0], rtol=1e-6, atol=1e-8 * np.abs(K[0]).max())


def test_mismatched_channels_are_rejected():
    frd, spec, param, spectra = small_problem()
    bad = Parametrization(3, ("x", "y"), frd.Ts)
    with pytest.raises(ValidationError, match="channels"):
        synthesize(frd, spec, bad, spectra=spectra)


def test_unknown_spectrum_is_rejected():
    from frdsynth.spec import H2Term

    frd, spec, param, spectra = small_problem()
    from dataclasses import replace

    bad = replace(spec, objective=(H2Term("S", "nope"),))
    with pytest.raises(ValidationError, match="unknown disturbance spectrum 'nope'"):
        synthesize(frd, bad, param, spectra=spectra)


def test_levels_of_many_controllers_are_each_ones_levels():
    """Evaluator.levels_of (the lead search: many controllers at once, one denominator per actuator subset)
    gives each controller's largest level of every H-infinity constraint exactly as Evaluator.level does
    one at a time; a controller whose P~ is not a number at a point has level inf there (a NaN would pass
    every `level < 1` test and fail none)."""
    from dataclasses import replace

    from frdsynth.maps import Evaluator

    frd, spec, param, spectra = small_problem(n_plants=3, n_freq=30, seed=4)
    # an S bound and a U bound (the same actuator subset: their denominator is shared)
    spec = replace(spec, hinf=(*spec.hinf, HinfConstraint("U", spec.hinf[0].weight, channel=frd.channel_names[0])))
    ev = Evaluator(frd, replace(spec, objective=(), h2=()), param, {})
    rng = np.random.default_rng(1)
    thetas = [0.1 * rng.standard_normal(param.n_theta) for _ in range(5)]
    polys = [param.polynomials(t) for t in thetas]
    den = np.array([d for d, _ in polys])
    num = np.array([np.array(n) for _, n in polys])
    batched = ev.levels_of(den, num)
    for k, t in enumerate(thetas):
        one = [ev.level(t, c).max() for c in spec.hinf]
        np.testing.assert_allclose(batched[k], one, rtol=1e-12)
    den_nan = den.copy()
    den_nan[0, 0] = np.nan
    with np.errstate(all="ignore"):
        assert np.all(ev.levels_of(den_nan[:1], num[:1]) == np.inf)


def _dense_top(res, spec, param):
    """The largest |W M| of the design over the synthesis's dense grid."""
    from frdsynth.maps import Evaluator

    hinf_only = replace(spec, objective=(), h2=())
    return max(M.max() for M in Evaluator(res.dense_frd, hinf_only, param, {}).hinf_values(res.theta))


def _whole_cones(res, oracle, spec, param, theta):
    """The cones of the step's problem on the design grid it ended on, every H-infinity cone in."""
    from frdsynth.maps import Reference
    from frdsynth.problem.assemble import DesignData

    f_end, s_end = oracle(res.design_omega)
    return DesignData(f_end, spec, param, s_end).problem(Reference(param, theta)).n_cones


def test_k0_and_steps_before_the_last_on_a_part_of_a_large_grid(monkeypatch):
    """On a design grid above PART_ABOVE points, K_0 and every H2 step but the last are solved on
    PART_POINTS of them (here the paper preset on 30 of 80 points, as on 1000 of its 10000), the last on
    the whole grid: K_0 and the part's step meet every constraint on the whole design grid (the records'
    groups are the whole grid's), the objective falls step by step on the whole grid, the last step holds
    fewer cones than the whole grid's (its working set from the part's solution), and its solution meets
    every H-infinity bound on every point of the dense model grid."""
    pytest.importorskip("frdsynth.hdd.presets")
    from frdsynth import synthesis
    from frdsynth.hdd import params as P
    from frdsynth.hdd.design import oracle
    from frdsynth.hdd.lifting import CHANNELS
    from frdsynth.hdd.presets import get_preset, preset_grid

    monkeypatch.setattr(synthesis, "PART_ABOVE", 50)
    monkeypatch.setattr(synthesis, "PART_POINTS", 30)
    spec = get_preset("paper").spec
    param = Parametrization(8, CHANNELS, P.TS)
    frd, spectra = oracle(preset_grid(60))
    lines = []
    res = synthesize(frd, spec, param, spectra=spectra, iterations=2, oracle=oracle, progress=lines.append)
    assert any(ln.startswith("    K_0 on 30 of the 80 design points") for ln in lines), lines
    k0, first, last = res.history
    assert first.note.startswith("solved on 30 of the 80 design points") and last.note == ""
    for rec in (k0, first):  # references for the whole design grid: within 1 - margin/2 on it
        assert all(g.worst <= (1 - spec.margin / 2 if g.kind == "hinf" else g.limit) for g in rec.groups)
    assert first.objective < k0.objective
    assert last.objective <= last.previous_objective * (1 + synthesis.RISE_TOL)
    assert last.cones < _whole_cones(res, oracle, spec, param, first.theta)
    assert _dense_top(res, spec, param) <= 1 + 1e-6


def test_a_first_step_that_is_the_last_has_a_predicted_working_set(monkeypatch):
    """One H2 step on a large grid: its working set comes from its solution on the part, its problem
    holds fewer cones than the whole grid's, and its solution meets every bound on the dense grid."""
    from frdsynth import synthesis

    monkeypatch.setattr(synthesis, "PART_ABOVE", 50)
    monkeypatch.setattr(synthesis, "PART_POINTS", 30)
    frd, spec, param, spectra = small_problem(n_plants=3, n_freq=120)
    oracle = oracle_for(3)
    lines = []
    res = synthesize(frd, spec, param, spectra=spectra, iterations=1, oracle=oracle, progress=lines.append)
    assert any(ln.startswith("    working set predicted by the step on 30 of the 120 design points") for ln in lines), lines
    k0, step = res.history
    assert step.cones < _whole_cones(res, oracle, spec, param, k0.theta)
    assert step.objective < k0.objective
    assert _dense_top(res, spec, param) <= 1 + 1e-6


def test_k0_on_a_part_that_breaks_the_whole_grid_is_sought_on_all(monkeypatch):
    """A K_0 found on a part of the grid that breaks a constraint on the whole grid (here the part is the
    lowest 8 of 120 points, without a model to add cutting planes: its K_0 breaks the H2 constraint,
    15.3 against 4) is dropped: K_0 is sought on the whole grid, and is then the whole grid's, bitwise."""
    from frdsynth import synthesis

    frd, spec, param, spectra = small_problem(n_plants=2, n_freq=120)

    def run(grid_max):
        lines = []
        monkeypatch.setattr(synthesis, "PART_ABOVE", grid_max)
        monkeypatch.setattr(synthesis._Run, "_part_index", lambda self: np.arange(8))
        res = synthesize(frd, spec, param, spectra=spectra, iterations=0, progress=lines.append)
        return res, lines

    part, lines = run(50)
    whole, _ = run(10**9)
    assert any(ln.startswith("note: K_0 on 8 of the 120 design points: it breaks H2") and ln.endswith("seeking it on all of them") for ln in lines), lines
    np.testing.assert_array_equal(part.theta, whole.theta)


def test_a_step_on_a_part_takes_cutting_planes_from_the_whole_grid(monkeypatch):
    """Where a part's step solution exceeds 1 - margin/2 at design points of the whole grid (here the paper
    preset at order 6 on 30 of 80 points, without a model, so no dense grid refines the part), those
    points join the part and the step is solved again: the step kept is a reference for the whole grid
    (every level within 1 - margin/2 on it: the last step's problem holds it)."""
    pytest.importorskip("frdsynth.hdd.presets")
    from frdsynth import synthesis
    from frdsynth.hdd import params as P
    from frdsynth.hdd.design import oracle
    from frdsynth.hdd.lifting import CHANNELS
    from frdsynth.hdd.presets import get_preset, preset_grid

    monkeypatch.setattr(synthesis, "PART_ABOVE", 50)
    monkeypatch.setattr(synthesis, "PART_POINTS", 30)
    spec = get_preset("paper").spec
    frd, spectra = oracle(preset_grid(60))
    lines = []
    res = synthesize(frd, spec, Parametrization(6, CHANNELS, P.TS), spectra=spectra, iterations=2,
                     progress=lines.append)
    assert any(ln.startswith("    part: ") for ln in lines), lines
    first = res.history[1]
    assert first.note.startswith("solved on 30 of the 80 design points (+"), first.note
    assert all(g.worst <= 1 - spec.margin / 2 for g in first.groups if g.kind == "hinf")


def test_the_part_is_never_split_again(monkeypatch):
    """The part's own solves never go to a part of the part, even when its cutting planes (or, here, its
    size) take it beyond PART_ABOVE: a first step from a reference inside its bounds once recursed."""
    from frdsynth import synthesis

    monkeypatch.setattr(synthesis, "PART_ABOVE", 20)
    monkeypatch.setattr(synthesis, "PART_POINTS", 30)
    frd, spec, param, spectra = small_problem(n_plants=3, n_freq=120)
    lines = []
    res = synthesize(frd, spec, param, spectra=spectra, iterations=2, progress=lines.append)
    assert [r.note[:30] for r in res.history[1:]] == ["solved on 30 of the 120 design", ""]
