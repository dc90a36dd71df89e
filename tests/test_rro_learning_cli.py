"""``frdsynth hdd design --rro-learning`` end to end, and the commands that read a learning controller."""

import json

import pytest
from click.testing import CliRunner
from test_hdd_rro_learning import PAPER_120_LEARNED

from frdsynth.cli import main


def _reject_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    out = tmp_path_factory.mktemp("rl")
    res = CliRunner().invoke(main, ["hdd", "design", "--preset", "paper", "--points", "120", "--rro-learning",
                                    "--population", "5", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out, res.output


# 35-60 s for the learned design with its simulations (with and without the table) and report: slow; the
# default run keeps the learning law, its verification and its score (test_hdd_rro_learning)
@pytest.mark.slow
def test_design_records_the_learning(learned):
    out, text = learned
    assert "check: pass       RRO learning converges VCM only (lifted state-space map" in text
    ctrl = json.loads((out / "controller.json").read_text())
    law = ctrl["rro_learning"]
    assert law["period"] == 420
    assert len(law["harmonics"]) == len(law["gain_re"]) == len(law["gain_im"]) == PAPER_120_LEARNED
    rec = json.loads((out / "metrics.json").read_text(), parse_constant=_reject_constant)
    assert rec["status"] == "verified"
    rl = rec["extensions"]["benchmark"]["rro_learning"]
    with_l, without = rl["simulated_three_sigma_pct"]["with"], rl["simulated_three_sigma_pct"]["without"]
    assert max(with_l) < max(without) - 0.2  # learning helps on every run of this design
    assert [c["three_sigma_pct"] for c in rec["extensions"]["benchmark"]["cases"]] == with_l
    assert max(rl["lifted_radius_per_case"]["vcm_only"]) < 1 and max(rl["lifted_radius_per_case"]["dsa"]) < 1
    # the prediction against the simulated sampled position y_d. Without learning it is the design spectra's
    # (METHOD section 7) H2 prediction, 3.8 % below the simulation for this controller (0.9 % for the learning
    # preset's); what learning changes, the variance removed minus the noise re-injected, is the learning's
    # own model: within 10 % of the simulated change
    pw, pl = rl["predicted_three_sigma_pct"]["without"], rl["predicted_three_sigma_pct"]["with"]
    sw, sl = rl["simulated_three_sigma_yd_pct"]["without"], rl["simulated_three_sigma_yd_pct"]["with"]
    for i in range(9):
        assert abs(pw[i] - sw[i]) / sw[i] < 0.05, (i, pw[i], sw[i])
        d_pred, d_sim = pw[i] ** 2 - pl[i] ** 2, sw[i] ** 2 - sl[i] ** 2
        assert abs(d_pred - d_sim) / d_sim < 0.10, (i, d_pred, d_sim)
    html = (out / "report.html").read_text()
    assert 'id="rro-learning"' in html and 'alt="learning spectrum"' in html and 'alt="learning table"' in html


@pytest.mark.slow
def test_simulate_and_analyze_read_the_learning(learned, tmp_path):
    out, _ = learned
    ctrl = str(out / "controller.json")
    on = CliRunner().invoke(main, ["hdd", "simulate", "--controller", ctrl, "--cases", "7", "--json",
                                   str(tmp_path / "on.json")])
    off = CliRunner().invoke(main, ["hdd", "simulate", "--controller", ctrl, "--cases", "7", "--no-learning",
                                    "--json", str(tmp_path / "off.json")])
    assert on.exit_code == 0 and off.exit_code == 0, on.output + off.output
    assert "RRO learning: on" in on.output and "off (--no-learning)" in off.output
    rec = json.loads((out / "metrics.json").read_text())
    rl = rec["extensions"]["benchmark"]["rro_learning"]
    s_on = json.loads((tmp_path / "on.json").read_text())["worst"]["three_sigma_pct"]
    s_off = json.loads((tmp_path / "off.json").read_text())["worst"]["three_sigma_pct"]
    assert s_on == pytest.approx(rl["simulated_three_sigma_pct"]["with"][6], rel=1e-9)
    assert s_off == pytest.approx(rl["simulated_three_sigma_pct"]["without"][6], rel=1e-9)
    an = CliRunner().invoke(main, ["hdd", "analyze", "--controller", ctrl, "--cases", "7", "--json",
                                   str(tmp_path / "an.json")])
    assert an.exit_code == 0, an.output
    assert an.output.count("check: pass") == 2
    d = json.loads((tmp_path / "an.json").read_text())
    assert len(d["rro_learning"]["checks"]) == 2


def test_rho_max_needs_learning(tmp_path):
    res = CliRunner().invoke(main, ["hdd", "design", "--rho-max", "0.9", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "--rho-max needs --rro-learning" in res.output
