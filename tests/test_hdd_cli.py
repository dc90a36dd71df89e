import json

from click.testing import CliRunner

from frdsynth.cli import main
from frdsynth.controller import Controller
from frdsynth.hdd import TS, example_controller
from frdsynth.io.controller_json import save_controller


def test_simulate_json(tmp_path):
    out = tmp_path / "sim.json"
    res = CliRunner().invoke(main, ["hdd", "simulate", "--cases", "2", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "worst" in res.output
    d = json.loads(out.read_text(), parse_constant=_reject_constant)
    assert d["cases"][0]["case"] == 2 and d["cases"][0]["temperature"] == "RT"
    assert abs(d["worst"]["three_sigma_pct"] - 13.18) < 0.05


def test_analyze_json(tmp_path):
    out = tmp_path / "an.json"
    res = CliRunner().invoke(main, ["hdd", "analyze", "--cases", "1-2", "--json", str(out)])
    # the example controllers are unstable with the PZT failed (SPEC section 9): a failed check, exit 1,
    # after the table and the JSON
    assert res.exit_code == 1, res.output
    assert "the closed loop is unstable: case 1 (VCM only), case 2 (VCM only)" in res.output
    c = json.loads(out.read_text(), parse_constant=_reject_constant)["cases"][0]
    for key in ("crossover_hz", "phase_margin_deg", "phase_margin_hz", "gain_margin_db", "gain_margin_hz",
                "phase_crossings", "gain_crossings", "disk_margin", "disk_gain_margin_db",
                "disk_phase_margin_deg", "peak_sensitivity_db", "peak_sensitivity_hz", "stable_dsa",
                "stable_vcm_only", "predicted_three_sigma_pct"):
        assert key in c
    assert set(c["predicted_three_sigma_pct"]) == {"d_p", "d_f", "rro", "total", "y_c"}
    assert all(set(x) == {"freq_hz", "margin"} for x in c["phase_crossings"] + c["gain_crossings"])
    assert "@" in res.output and "disk" in res.output


def _reject_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


def _err(args):
    res = CliRunner().invoke(main, args)
    assert "Traceback" not in res.output
    return res


def test_errors(tmp_path):
    res = _err(["hdd", "simulate", "--cases", "12"])
    assert res.exit_code == 2 and "unknown case" in res.output
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    res = _err(["hdd", "simulate", "--controller", str(bad)])
    assert res.exit_code == 2 and "not valid JSON" in res.output
    res = _err(["hdd", "simulate", "--cases", "1", "--rro-file", str(tmp_path / "none.txt")])
    assert res.exit_code == 2 and "no such RRO file" in res.output
    z, p, k = example_controller().paths[0].zpk()
    unstable = Controller.from_zpk([(z, p, -k), example_controller().paths[1].zpk()], TS, ("vcm", "pzt"))
    f = tmp_path / "unstable.json"
    save_controller(unstable, f)
    res = _err(["hdd", "simulate", "--controller", str(f), "--cases", "1"])
    assert res.exit_code == 1 and "unstable" in res.output
    assert len(res.output.strip().splitlines()) == 1
