"""Benchmark designs end to end: synthesis -> verification -> time-domain simulation.

Reference numbers: the stroke limit 50 nm (SPEC section 3); for comparison only, the paper's worst
3 sigma(y_c) of 18.8 % Tp (SPEC section 10) and the example controllers' 14.54 % (SPEC section 9).
"""

from __future__ import annotations

import numpy as np
import pytest

from frdsynth.hdd.design import design, metrics_dict
from frdsynth.maps import Evaluator
from frdsynth.synthesis import RISE_TOL

# Worst 3 sigma(y_c) over the 9 cases in % Tp (solver "ipm"), each as the command beside it printed it
# ("worst: 3σ(y_c) = ... % Tp") on this code. Designs and simulation are deterministic, so a score more than
# REFERENCE_TOL_PCT from its reference is a change in the design, the verification or the simulation: a
# regression, or an improvement whose reference (and the README) must be updated.
REFERENCE_TOL_PCT = 0.01  # % Tp: the README tells the default design's 6.842 from the 6.838 before it
# `frdsynth hdd design --preset paper --out paper` (order 12, 2 H2 steps, N = 300): 9.045; the README's
# "Results on the benchmark", column "paper preset", row "worst", still says 9.04
PAPER_N300_PCT = 9.045
# `frdsynth hdd design --out results` (order 30, 5 H2 steps, N = 300, |S| bounds on 10 population drives,
# the position at 10 instants a period): 6.415; README, the same table, column "best", row "worst" (6.41)
# (6.902 with the objective on the sampled position alone, --intersample 1)
BEST_N300_PCT = 6.415
# `frdsynth hdd design --cases-only --out results` (the 9 cases alone): 6.282; README, the trade-off table
# (6.842 on the sampled position alone)
BEST_CASES_ONLY_PCT = 6.282
# `frdsynth hdd design --preset paper --points 10000`: 9.105; README, the "paper preset" note under the
# table: 9.11 (9.108 before K_0 and the first H2 step were solved on 1000 of the points: issue 18)
PAPER_N10000_PCT = 9.105
# `frdsynth hdd design --order 12 --iterations 6`: 8.668; README, "How the design choices move the worst
# 3 sigma(y_c)": 8.67
# (8.668 on the 9 cases alone, before the best preset designed on population drives too: issue 17; 7.780
# with them, before the objective on 10 instants a period)
BEST_ORDER12_PCT = 7.389
# the paper preset's objectives at N = 300 (K_0, two H2 steps), as `frdsynth hdd design --preset paper` records
# them (metrics.json "objective_history"). Issue 18 quoted 21.597241170940023, 3.3462752413759667,
# 2.4748653312673063 (before the looser tolerance of the steps before the last and the working set of
# 14edba2, and the H2-step bookkeeping since); a change here is a change in the synthesis, to be stated.
# 21.78456387176162, 3.3582023555888387, 2.4798695689108525 until the H2 terms of one numerator (d_p and
# d_f through S; the stroke's d_p and d_f through Y_pzt) shared one pair of cone rows: the same problem
# with smaller cones, whose start K_0 (a feasible point, not an optimum: Clarabel's is another one) and
# hence the local optimum the steps reach moved.
# 21.21394383842655, 3.3235734569549247, 2.4738644389987527 until the design ran on one BLAS thread
# whatever the BLAS's own count (frdsynth._threads.one_blas_thread): with two, rounding outside the solver
# moved the last one by 2.3e-9 relative.
# 21.21394383900902, 3.323573456947492, 2.473864433365516 until the Newton systems multiplied the linear
# rows' gamma block on its nonzero rows only (one row per H2 constraint, not all 19 linear rows: BLAS sums
# in another order; the last objective moved by 6.6e-9 relative).
# Deterministic on one machine; 1e-9 relative leaves room for BLAS rounding across machines
PAPER_N300_OBJECTIVES = (21.21394383895, 3.323573456905353, 2.473864416999753)
# the best preset's objective (d_p + d_f + RRO at 10 instants a period) as a prediction of the continuous
# position y_c: README ("RRO learning", predicted and simulated) claims agreement within 1.1 %; this
# design's cases agree within 0.8 %
PREDICTION_RTOL = 0.011


@pytest.fixture(scope="module")
def paper300():
    return design(preset="paper", points=300, solver="ipm")


@pytest.fixture(scope="module")
def best300():
    return design(preset="best", points=300, solver="ipm")


def _check_design(d, reference_pct):
    assert d.verification.passed, d.verification.summary()
    assert all(d.stable_dsa) and all(d.stable_vcm_only)
    assert d.sim is not None
    # the stroke: 3 sigma(y_cp) <= 50 nm (the H2 constraint, averaged over the cases, on the grid) and
    # max |y_cp| < 50 nm in the simulation of every case
    stroke = [g for g in d.synthesis.history[-1].groups if "stroke" in g.name][0]
    assert 3 * np.sqrt(stroke.worst) <= 50.0 * (1 + 1e-6)
    assert d.sim.worst_max_abs_ycp_nm < 50.0
    assert abs(d.sim.worst_three_sigma_pct - reference_pct) <= REFERENCE_TOL_PCT, d.sim.worst_three_sigma_pct
    # the true objective never increases over the H2 steps, each compared on its own grid with the
    # controller it started from (the refinement may add design points during a step)
    h2 = [r for r in d.synthesis.history if r.kind == "h2"]
    assert all(r.objective <= r.previous_objective * (1 + RISE_TOL) for r in h2[1:])


def test_paper_preset_beats_the_paper(paper300):
    _check_design(paper300, PAPER_N300_PCT)
    m = metrics_dict(paper300)
    b = m["extensions"]["benchmark"]
    assert len(b["cases"]) == 9 and set(b["worst"]) == {"three_sigma_pct", "max_abs_ycp_nm"}
    assert b["worst"]["three_sigma_pct"] == pytest.approx(paper300.sim.worst_three_sigma_pct, rel=1e-12)
    assert m["objective_history"] == pytest.approx(PAPER_N300_OBJECTIVES, rel=1e-9) and m["status"] == "verified"
    # the common record: one entry per case with its margins and its H-infinity levels below the bounds
    assert [p["plant"] for p in m["plants"]] == [f"case{i}" for i in range(1, 10)]
    assert all(0 < lv["level"] < 1 for p in m["plants"] for lv in p["hinf"].values())


def test_best_preset_matches_reference(best300):
    _check_design(best300, BEST_N300_PCT)
    robust = best300.preset.robust
    assert best300.settings["population_drives"]["indices"] == list(robust.indices)
    names = [c.name for c in best300.verification.checks]
    assert f"stability VCM only (state-space eigenvalues, {len(robust.indices)} population drives)" in names
    assert f"Hinf S (DSA) ≤ 8 dB on {len(robust.indices)} population drives" in names


def test_best_preset_report_rebuilds_its_cases_and_drives(best300, tmp_path):
    """The default design's record names 9 cases and its population drives; the report rebuilds exactly
    those plants from the record (the README's main command writes this report)."""
    from frdsynth.hdd.design import recorded_plants
    from frdsynth.record import write_design
    from frdsynth.report.html import render_report

    rec = metrics_dict(best300)
    names = [f"case{i}" for i in range(1, 10)] + [f"drive-{k:04d}" for k in best300.preset.robust.indices]
    assert rec["source"]["plants"] == names
    om = 2 * np.pi * np.array([100.0, 1000.0, 10000.0])
    frd = recorded_plants(om, rec)
    assert list(frd.plant_names) == names
    np.testing.assert_array_equal(frd.response, best300.design.source.model(om).response)
    write_design(tmp_path, best300.controller, rec)
    page = render_report(tmp_path, n_freq=200).read_text(encoding="utf-8")
    assert "drive-0129" in page and '<section id="cases">' in page


def test_best_preset_is_stable_on_a_population_it_was_not_tuned_on(best300):
    """Issue 17: 200 drives of the default population model, seed 1 (the drives were chosen from seed 1000
    of a wider model): every closed loop stable with both actuators and with the PZT failed, by the
    eigenvalues of each drive's state-space model (the 9-corner design: 1 and 6 unstable)."""
    from frdsynth._threads import blas_threads
    from frdsynth.hdd.population import generate
    from frdsynth.hdd.stability import pole_radius

    with blas_threads():
        radii = [pole_radius(best300.controller, d, vcm_only=v) for d in generate(200, 1) for v in (False, True)]
    assert max(radii) < 1.0


# `frdsynth hdd design --rro-learning` (the learning preset with its 12 population drives, the position at
# 10 instants a period): 5.237; README, "RRO learning" and "Margin on the drives" (5.759 on the sampled
# position alone)
LEARNING_PCT = 5.237


@pytest.mark.slow
def test_learning_preset_converges_on_a_population_it_was_not_tuned_on():
    """Issue 17: the learning preset with its table, on 200 drives of seed 2 (the learning drives are of
    seeds 1000 and 2000 of wider models): every loop stable both ways and the table's lifted map
    contracting on every drive, both ways (the 9-corner design: 18 / 105 diverging)."""
    from frdsynth._threads import blas_threads
    from frdsynth.hdd.population import generate
    from frdsynth.hdd.rro_learning import lifted_radius
    from frdsynth.hdd.stability import pole_radius

    d = design(preset="learning", points=300, solver="ipm", rro_learning=True)
    assert d.verification.passed, d.verification.summary()
    assert abs(d.sim.worst_three_sigma_pct - LEARNING_PCT) <= REFERENCE_TOL_PCT
    assert d.sim.worst_max_abs_ycp_nm < 50.0
    with blas_threads():
        for drive in generate(200, 2):
            for v in (False, True):
                assert pole_radius(d.controller, drive, vcm_only=v) < 1.0, drive.id
                assert lifted_radius(d.controller, drive, vcm_only=v) < 1.0, drive.id


@pytest.mark.slow
def test_best_preset_on_the_cases_only():
    d = design(preset="best", points=300, solver="ipm", cases_only=True)
    _check_design(d, BEST_CASES_ONLY_PCT)
    assert d.settings["population_drives"] is None


def test_h2_objective_predicts_the_score(best300):
    """The best preset's objective has every disturbance (d_p, d_f, RRO) at 10 instants a period: per case
    it predicts the variance of the continuous position y_c the benchmark scores; compared with the
    simulation within PREDICTION_RTOL in 3 sigma."""
    d = best300
    res = d.synthesis
    from frdsynth.hdd import CASES, benchmark_frd, disturbance_spectra
    from frdsynth.hdd import params as P

    om = res.design_omega
    units = list(CASES) + d.preset.robust.drives()
    assert d.settings["intersample"] == d.preset.intersample == 10
    ev = Evaluator(benchmark_frd(om, units, intersample=10), res.spec, res.param, disturbance_spectra(om, units))
    var = sum(ev.term_values(res.theta, t) for t in res.spec.objective)[: len(CASES)]  # nm^2 per case
    predicted = 3 * np.sqrt(var)
    simulated = np.array([c.three_sigma_pct for c in d.sim.cases]) * P.TRACK_PITCH * 1e9 / 100
    np.testing.assert_allclose(predicted, simulated, rtol=PREDICTION_RTOL)
    assert res.objective == pytest.approx(var.mean(), rel=1e-9)


@pytest.mark.slow
def test_paper_preset_10000_points():
    # the paper's full grid (its last step 218k cones, K_0 and the first step on 1000 of the points): about 25 s
    d = design(preset="paper", points=10000, solver="ipm")
    _check_design(d, PAPER_N10000_PCT)


@pytest.mark.slow
def test_best_preset_order_12():
    d = design(preset="best", points=300, order=12, iterations=6, solver="ipm")
    _check_design(d, BEST_ORDER12_PCT)


def test_cli_design_writes_controller_and_metrics(tmp_path):
    import json

    from click.testing import CliRunner

    from frdsynth.cli import main
    from frdsynth.io.controller_json import load_controller

    out = tmp_path / "run"
    r = CliRunner().invoke(main, ["hdd", "design", "--preset", "paper", "--points", "60", "--iterations", "1",
                                  "--population", "0", "--out", str(out), "--no-report"])
    assert r.exit_code == 0, r.output
    assert "worst: 3σ(y_c)" in r.output and "[1] h2" in r.output
    rec = json.loads((out / "metrics.json").read_text())
    assert rec["format"] == "frdsynth.design/1" and rec["source"]["kind"] == "hdd-benchmark"
    m = rec["extensions"]["benchmark"]
    assert len(m["stable_dsa"]) == 9 and all(m["stable_dsa"]) and all(m["stable_vcm_only"])
    K = load_controller(out / "controller.json")
    assert K.order == 12 and K.channel_names == ("vcm", "pzt")
    # the file's controller is the one that was scored: re-simulate one case
    from frdsynth.hdd import simulate

    sim = simulate(K, cases=[m["cases"][8]["case"]])
    assert sim.cases[0].three_sigma_pct == pytest.approx(m["cases"][8]["three_sigma_pct"], rel=1e-9)
