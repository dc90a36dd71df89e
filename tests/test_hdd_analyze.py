import json

import numpy as np
import pytest
from click.testing import CliRunner

from frdsynth.cli import main
from frdsynth.controller import Controller
from frdsynth.hdd import analyze, example_controller, simulate
from frdsynth.hdd import params as P
from frdsynth.io.controller_json import save_controller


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
        m = a.margins
        assert 2500 < m.crossover_hz < 3200
        assert 45 < m.phase_margin_deg < 65 and m.phase_margin_hz == m.crossover_hz
        assert m.gain_margin_db > 5
        assert m.gain_margin_db == min((c.margin for c in m.phase_crossings), key=abs)
        assert 0.6 < m.disk_margin < 0.75 and 5 < m.disk_gain_margin_db < m.gain_margin_db
        assert 5 < m.peak_sensitivity_db < 7
        assert a.stable_dsa and not a.stable_vcm_only
        d = a.as_dict()
        assert set(d["predicted_three_sigma_pct"]) == {"d_p", "d_f", "rro", "total"}
        assert d["gain_margin_db"] == m.gain_margin_db and len(d["phase_crossings"]) == len(m.phase_crossings)


def _pzt_gain_controller(factor: float) -> Controller:
    """The example controllers with the PZT path's gain scaled: 2.2 destabilises the DSA loop of case 4
    (only)."""
    return Controller.from_zpk([(P.CDV_ZEROS, P.CDV_POLES, P.CDV_GAIN),
                                (P.CDP_ZEROS, P.CDP_POLES, factor * P.CDP_GAIN)], P.TS, ("vcm", "pzt"))


def _reject_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


def test_unstable_loop_has_no_prediction(tmp_path):
    K = _pzt_gain_controller(2.2)
    stable, unstable = analyze(K, cases=[1, 4], n_points=2000)
    assert stable.stable_dsa and stable.predicted_three_sigma is not None
    assert not unstable.stable_dsa and unstable.predicted_three_sigma is None
    assert unstable.as_dict()["predicted_three_sigma_pct"] is None
    f = tmp_path / "controller.json"
    save_controller(K, f)
    out = tmp_path / "analysis.json"
    res = CliRunner().invoke(main, ["hdd", "analyze", "--controller", str(f), "--cases", "1,4",
                                    "--json", str(out)])
    assert res.exit_code == 0, res.output
    row4 = [line for line in res.output.splitlines() if line.split()[:1] == ["4"]][0]
    assert "UNSTABLE" in row4 and "unstable: no prediction" in row4
    cases = json.loads(out.read_text(), parse_constant=_reject_constant)["cases"]
    assert [c["case"] for c in cases] == [1, 4]
    assert cases[1]["stable_dsa"] is False and cases[1]["predicted_three_sigma_pct"] is None
    assert set(cases[0]["predicted_three_sigma_pct"]) == {"d_p", "d_f", "rro", "total"}
