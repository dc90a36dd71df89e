"""The worked example ``examples/flexible_stage``: design from its committed CSV files through the CLI,
then check the result independently of the package's own verification.

* |S| on the full measured grid (5000 points), recomputed from the files and controller.json with
  :func:`frdsynth.analysis.closed_loop`, is below the spec's 6 dB bound on every unit;
* the closed loop of the noise-free discrete models of ``make_data.py`` (ZOH + one sample of delay)
  with the designed controller is stable by eigenvalues.
"""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from _examples import EXAMPLES, load_example
from frdsynth.analysis import closed_loop
from frdsynth.cli import main
from frdsynth.io.controller_json import load_controller
from frdsynth.io.frd_files import read_frd

EXAMPLE = EXAMPLES / "flexible_stage"
FILES = sorted(EXAMPLE.glob("unit*.csv"))
S_BOUND_DB = 6.0  # spec.toml, [[hinf]] "|S| <= 6 dB"


def _make_data():
    return load_example("flexible_stage", "make_data.py")


@pytest.fixture(scope="module", params=["ipm", pytest.param("clarabel", marks=pytest.mark.slow)])
def design(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"flexible_{request.param}")
    args = ["design", *[a for f in FILES for a in ("--frd", str(f))], "--spec", str(EXAMPLE / "spec.toml"),
            "--ts", "1e-4", "--out", str(out), "--solver", request.param, "--no-report"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    return out, res.output


def test_files_are_the_generated_ones():
    md = _make_data()
    assert [f.stem for f in FILES] == [u.name for u in md.UNITS]
    assert sum(f.stat().st_size for f in FILES) < 1_000_000
    frd = read_frd(FILES, Ts=md.TS)
    np.testing.assert_allclose(frd.freq_hz, md.measurement_grid(), rtol=1e-9)
    assert frd.freq_hz[-1] == pytest.approx(0.5 / md.TS)
    G = np.stack([md.frequency_response(u, frd.freq_hz) for u in md.UNITS])
    # 0.3 % multiplicative noise plus a 1e-4 um/A floor
    assert np.all(np.abs(frd.response[:, 0] - G) <= 0.02 * np.abs(G) + 1e-3)


def test_design_verified(design):
    out, output = design
    assert (out / "controller.json").exists() and (out / "metrics.json").exists()
    assert not (out / "controller.unverified.json").exists()
    metrics = json.loads((out / "metrics.json").read_text())
    ver = metrics["verification"]
    assert ver["status"] == "passed" and ver["passed"] is True
    assert [c["status"] for c in ver["checks"]] == ["passed"] * len(ver["checks"])
    stability = [c for c in ver["checks"] if "winding number" in c["name"]]
    assert [c["name"] for c in stability] == ["stability [motor] (winding number)"]  # the only subset
    assert stability[0]["evidence"]["pole_count_used"] == 2  # the rigid body, read from the files
    for c in ver["checks"]:
        if "winding" not in c["name"]:
            assert c["evidence"]["independent_points"] >= 2 * c["evidence"]["design_points"]
    assert output.count("check: pass") == len(ver["checks"])
    assert metrics["settings"]["source_points"] == 5000
    # the initial design grid is a 1/20 subset of the measured one (240 of 5000); the refinement adds
    # the measured frequencies where a solution broke a bound, at most max_new = 60 per solve
    st = metrics["settings"]
    assert st["source_points"] >= 20 * (st["design_points"] - st["refined_points"])
    assert st["refined_points"] <= 60 * 10
    hist = metrics["objective_history"]
    assert all(b <= a * (1 + 1e-9) for a, b in zip(hist[1:], hist[2:]))  # monotone after K_0
    for p in metrics["plants"]:
        assert 150 < p["crossover_hz"] < 400
        assert p["phase_margin_deg"] > 30 and p["gain_margin_db"] > 4


def test_sensitivity_on_measured_grid(design):
    out, _ = design
    frd = read_frd(FILES, Ts=1e-4)
    K = load_controller(out / "controller.json")
    S_db = 20 * np.log10(np.abs(closed_loop(frd, K).S))
    assert S_db.shape == (4, 5000)
    assert np.max(S_db) <= S_BOUND_DB + 1e-6


def test_model_closed_loop_stable(design):
    out, _ = design
    md = _make_data()
    Ak, Bk, Ck, Dk = load_controller(out / "controller.json").ss()
    for u in md.UNITS:
        Ag, Bg, Cg, Dg = md.discrete_ss(u)
        assert np.all(Dg == 0)  # the delay makes the plant strictly proper: no algebraic loop
        # u = K e, e = -y
        A = np.block([[Ag - Bg @ Dk @ Cg, Bg @ Ck], [-Bk @ Cg, Ak]])
        assert np.max(np.abs(np.linalg.eigvals(A))) < 1 - 1e-5, u.name
