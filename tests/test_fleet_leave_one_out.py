"""``frdsynth design --leave-one-out`` (issue 17 §3): each fold designs on all units but one and is verified on
the one left out; a held-out unit counted as passing holds the fold's bounds on every measured point and is
stable by the winding number (checked here on its own); the record, the console and the report say how
often; a rerun resumes the folds; bad combinations are refused in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from _fleet_shared import write_stage_units
from frdsynth.analysis import closed_loop
from frdsynth.cli import main
from frdsynth.io.controller_json import load_controller
from frdsynth.io.frd_files import read_frd
from frdsynth.io.spec_toml import load_spec
from frdsynth.verify import CheckStatus
from frdsynth.verify.controller import analyze_frd


def _run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def _holds(K, frd, spec) -> bool:
    """Every |S| bound of ``spec`` on every measured point of ``frd``, and the winding-number stability."""
    cl = closed_loop(frd, K)
    ok = all(np.all(np.abs(c.weight.magnitude(frd.omega) * cl.S) < 1) for c in spec.hinf if c.map == "S")
    return ok and analyze_frd(frd, K)[0].status is CheckStatus.PASSED


@pytest.mark.slow  # 29 s
def test_leave_one_out_on_measured_units(tmp_path, monkeypatch):
    files, spec = write_stage_units(tmp_path, monkeypatch)
    files = files[:4]
    out = tmp_path / "design"
    args = ["-q", "design", "--frd", *files, "--spec", spec, "--ts", "1e-4", "--leave-one-out", "--workers", "2",
            "--out", out]
    res = _run(args)
    assert res.exit_code == 0, (res.stdout, res.stderr)  # the design itself is verified: the folds inform
    block = json.loads((out / "metrics.json").read_text())["extensions"]["leave_one_out"]
    assert block["units"] == 4 and [f["held_out"] for f in block["folds"]] == ["u1", "u2", "u3", "u4"]
    assert block["passed"] == sum(f["passed"] for f in block["folds"])
    assert block["fraction_passed"] == block["passed"] / 4
    assert f"leave-one-out: {block['passed']} of 4 held-out units pass" in res.stdout
    sf = load_spec(spec)
    for f, held in zip(block["folds"], files):
        K = load_controller(out / f["controller"])
        rec = json.loads((out / f["controller"]).parent.joinpath("metrics.json").read_text())
        assert rec["extensions"]["fleet"]["design_members"] == [u for u in ("u1", "u2", "u3", "u4") if u != f["held_out"]]
        assert f["design_status"] == rec["status"]
        holds = _holds(K, read_frd(str(held), Ts=1e-4), sf.spec)
        if f["passed"]:
            assert holds and f["reason"] == ""
        elif f["status"] == "failed":
            assert not holds and f["reason"]
            assert f"leave-one-out: {f['held_out']} does not pass: {f['reason']}" in res.stdout
    html = (out / "report.html").read_text()
    assert 'id="leave-one-out"' in html and f"{block['passed']} of 4 held-out units pass" in html
    again = _run(args)
    assert again.exit_code == 0 and "note: resumed: skipped 4 of 4 folds finished earlier, ran 0" in again.stdout


def test_leave_one_out_bad_input(tmp_path, monkeypatch):
    files, spec = write_stage_units(tmp_path, monkeypatch)

    def one_line(extra) -> str:
        res = _run(["design", "--frd", *extra, "--spec", spec, "--ts", "1e-4", "--out", tmp_path / "o"])
        assert res.exit_code == 2, (res.stdout, res.stderr)
        assert len(res.stderr.splitlines()) == 1
        return res.stderr

    assert "give --leave-one-out" in one_line([files[0], files[1], "--workers", "2"])
    assert "needs at least 2 units (plants); the FRD files hold 1" in one_line([files[0], "--leave-one-out"])
    assert not (tmp_path / "o").exists()  # refused before any design work
    assert "does not take --initial" in one_line([files[0], files[1], "--leave-one-out", "--initial", files[0]])
    assert "expected a Dask scheduler address" in one_line([files[0], files[1], "--leave-one-out", "--scheduler", "x"])
