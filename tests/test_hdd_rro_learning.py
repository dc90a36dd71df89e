"""RRO learning on the benchmark: the simulator runs the law exactly, converges to a pure RRO, and the
FRD-designed gains are verified (per harmonic and on the exact lifted map)."""

from dataclasses import replace

import numpy as np
import pytest

from frdsynth.errors import UnstableError, ValidationError
from frdsynth.hdd import params as P
from frdsynth.hdd.plants import CASES
from frdsynth.hdd.design import design
from frdsynth.hdd.disturbances import builtin_rro, dp_signal
from frdsynth.hdd.examples import example_controller
from frdsynth.hdd.rro_learning import design_learning, harmonic_omega, learning_checks, sensitivities
from frdsynth.hdd.simulate import _slow_input, learning_table, simulate, vcm_df_response
from frdsynth.hdd.stability import slow_closed_loop
from frdsynth.periodic.gains import least_gain
from frdsynth.periodic.law import LearningLaw, run_reference


@pytest.fixture(scope="module")
def ctrl():
    return example_controller()


def _law(ctrl, harmonics, rho):
    Sd, Sv = sensitivities(ctrl, harmonic_omega(harmonics))
    gains = [least_gain(np.concatenate([Sd[:, j], Sv[:, j]]), rho) for j in range(len(harmonics))]
    assert all(g is not None for g in gains)
    return LearningLaw(P.SECTORS, np.asarray(harmonics), np.asarray(gains))


def test_simulator_table_is_the_law_step_by_step(ctrl):
    # the lifted per-revolution run in the simulator = the law as stated, sample by sample (first 8 revolutions)
    case = CASES[0]
    loop = slow_closed_loop(ctrl, case)
    law = _law(ctrl, np.arange(100, 210, 3), 0.5)
    n = 8 * P.SECTORS + 7
    rro = builtin_rro()
    ydf, dp = vcm_df_response(case.temperature), dp_signal()
    r = _slow_input(rro, ydf, dp)[:n]
    used, _ = run_reference(loop.A, loop.B, loop.C_yc[0], loop.D_yc[0], law, r)
    table = learning_table(loop, law, rro, ydf, dp)[:n]
    np.testing.assert_allclose(table, used, rtol=0, atol=1e-8 * np.abs(used).max())  # rounding of A^420 vs 420 steps


def test_table_converges_to_a_pure_rro(ctrl):
    # RRO alone (no d_f, d_p): the table must converge to the RRO's learned harmonics, to the factor^revolutions
    loop = slow_closed_loop(ctrl, CASES[4])
    h = np.arange(90, 210)
    S = sensitivities(ctrl, harmonic_omega(h), [5])[0][0]
    law = LearningLaw(P.SECTORS, h, 0.7 / S)  # |1 - g S| = 0.3 per revolution
    zero = np.zeros(P.N_FAST)
    rro = builtin_rro()
    table = learning_table(loop, law, rro, zero, zero)
    last = table[(131) * P.SECTORS:(132) * P.SECTORS]
    X = np.fft.fft(rro)
    keep = np.zeros(P.SECTORS, bool)
    keep[h] = keep[P.SECTORS - h] = True
    want = np.fft.ifft(np.where(keep, X, 0)).real
    np.testing.assert_allclose(last, want, atol=1e-9 * np.abs(want).max())


def test_no_harmonics_is_the_feedback_alone(ctrl):
    empty = replace(ctrl, rro_learning=LearningLaw(P.SECTORS, np.zeros(0, int), np.zeros(0, complex)))
    a = simulate(ctrl, cases=[2])
    b = simulate(empty, cases=[2])
    assert a.cases[0].three_sigma_pct == b.cases[0].three_sigma_pct
    c = simulate(empty, cases=[2], learning=False)
    assert c.cases[0].three_sigma_pct == a.cases[0].three_sigma_pct


# harmonics learned of the 209 candidates for the paper preset at 120 points (the fixture below):
# `frdsynth hdd design --preset paper --points 120 --rro-learning` prints "RRO learning: 194 of 209 harmonics
# learned" (the README's 192 are the learning preset's)
PAPER_120_LEARNED = 194


@pytest.fixture(scope="module")
def paper_ctrl():
    # the paper's design at few points: stable with both actuators and with the PZT failed
    return design(preset="paper", points=120, simulate_result=False).controller


def test_designed_learning_verifies_and_improves_the_score(paper_ctrl):
    ld = design_learning(paper_ctrl)
    assert ld.law.harmonics.size == PAPER_120_LEARNED and len(ld.choices) == 209
    learned = ld.controller(paper_ctrl)
    checks = learning_checks(learned)
    assert len(checks) == 2 and all(c.passed for c in checks), [c.detail for c in checks]
    radii = [c.evidence["radius"] for c in checks if "radius" in c.evidence]
    assert max(max(r) for r in radii) < 1
    before = simulate(paper_ctrl, cases=[7]).cases[0].three_sigma_pct
    after = simulate(learned, cases=[7]).cases[0].three_sigma_pct
    assert after < before - 0.2


def test_learning_needs_a_loop_stable_in_both_modes(ctrl):
    # the example controllers are unstable with the PZT failed (SPEC section 6)
    with pytest.raises(ValidationError, match="VCM only"):
        design_learning(ctrl)
    law = _law_dsa(ctrl, np.arange(150, 160))
    checks = learning_checks(replace(ctrl, rro_learning=law))
    assert [c.passed for c in checks] == [True, False]
    assert "unstable" in checks[1].detail


def _law_dsa(ctrl, h):
    S = sensitivities(ctrl, harmonic_omega(h))[0]
    return LearningLaw(P.SECTORS, h, 0.5 / S.mean(axis=0))


def test_a_diverging_law_is_caught(ctrl):
    # the opposite sign of a good gain makes |1 - g S| > 1: the DSA check must fail
    good = _law_dsa(ctrl, np.arange(150, 160))
    bad = replace(ctrl, rro_learning=LearningLaw(P.SECTORS, good.harmonics, -good.gain))
    checks = learning_checks(bad)
    assert not checks[0].passed and max(checks[0].evidence["max_factor_per_case"]) > 1
    # and the simulator refuses to score a diverging table
    with pytest.raises(UnstableError, match="diverges"):
        simulate(bad, cases=[1])
