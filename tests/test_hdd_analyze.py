import numpy as np
import pytest

from frdsynth.hdd import analyze, example_controller, simulate
from frdsynth.hdd import params as P


@pytest.fixture(scope="module")
def results():
    ctrl = example_controller()
    return analyze(ctrl, n_points=20000), simulate(ctrl)


def test_h2_prediction_matches_simulated_sampled_position(results):
    an, sim = results
    for a, r in zip(an, sim.cases):
        simulated_pct = r.three_sigma_yd_nm / (P.TRACK_PITCH * 1e9) * 100
        assert abs(a.predicted_three_sigma.total / simulated_pct - 1) < 0.03, a.case
        p = a.predicted_three_sigma
        assert p.total == pytest.approx(np.sqrt(p.d_p**2 + p.d_f**2 + p.rro**2))


def test_margins_and_stability_flags(results):
    an, _ = results
    for a in an:
        assert 2500 < a.crossover_hz < 3200
        assert 45 < a.phase_margin_deg < 65
        assert a.gain_margin_db > 5
        assert 5 < a.peak_sensitivity_db < 7
        assert a.stable_dsa and not a.stable_vcm_only
        d = a.as_dict()
        assert set(d["predicted_three_sigma_pct"]) == {"d_p", "d_f", "rro", "total"}
