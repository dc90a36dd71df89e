"""``frdsynth fleet assign``: new units served from a fleet's clusters (issue 19 §3). A unit is served only by
a controller verified on it (checked here independently of the assignment: eigenvalues and |W S| on a
dense model grid), else redesigned, else refused (exit 1); the results are written atomically and a rerun
resumes. A tiny benchmark fleet (6 drives, 2 clusters, the tiny preset) and a tiny measured fleet."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from _fleet_shared import TINY, TINY_CLI, write_stage_units
from frdsynth.cli import main
from frdsynth.fleet.assign import COLUMNS, read_assignments
from frdsynth.hdd.population import drive_frd, generate_drive, load_drive
from frdsynth.hdd.presets import get_preset, preset_grid
from frdsynth.hdd.stability import pole_radius
from frdsynth.io.controller_json import load_controller


def _run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def dask(dask_cluster):
    return dask_cluster[0]


@pytest.fixture(scope="module")
def fleet(tmp_path_factory, dask):
    out = tmp_path_factory.mktemp("fleet")
    res = _run(["-q", "hdd", "fleet", "--drives", "6", "--seed", "3", "--clusters", "2", *TINY_CLI, "--scheduler",
                dask.scheduler.address, "--out", out, "--no-report"])
    assert res.exit_code == 0, (res.stdout, res.stderr)
    return out


def _max_ws(K, drive) -> float:
    """The largest |W S| of the tiny preset's |S| bounds on a dense grid of the drive's model, computed here
    from the closed loop (independent of the verification code)."""
    from frdsynth.analysis import closed_loop

    omega = np.linspace(preset_grid(TINY.points)[0], preset_grid(TINY.points)[-1], 20000)
    frd = drive_frd([drive], omega)
    worst = 0.0
    for c in (c for c in get_preset(TINY.spec).spec.hinf if c.map == "S"):
        cl = closed_loop(frd, K, channels=c.actuators) if c.actuators else closed_loop(frd, K)
        worst = max(worst, float(np.max(np.abs(c.weight.magnitude(omega) * cl.S[0]))))
    return worst


def test_assign_serves_redesigns_and_refuses(fleet, tmp_path, dask):
    member = fleet / "drives" / "drive-0002.json"  # a fleet member: its cluster's controller was verified on it
    out = tmp_path / "assigned"
    args = ["-q", "fleet", "assign", "--fleet", fleet, "--out", out, "--held-out", "3", "--scheduler",
            dask.scheduler.address, member]
    res = _run(args)
    assert res.exit_code == 0, (res.stdout, res.stderr)
    text = (out / "assignments.csv").read_text()
    assert text.splitlines()[0] == ",".join(COLUMNS)
    rows = {r["unit"]: r for r in read_assignments(out / "assignments.csv")}
    assert list(rows) == ["drive-0002", "drive-0006", "drive-0007", "drive-0008"]  # the held-out: after the fleet's 6
    assert rows["drive-0002"]["status"] == "served"
    statuses = {r["status"] for r in rows.values()}
    assert statuses == {"served", "redesigned"}  # every unit gets a verified controller: nothing refused
    summary = json.loads((out / "summary.json").read_text())
    assert summary["distance"] == "chordal" and summary["strategy"] == "clusters-2" and summary["refused"] == 0
    tried = {a["unit"]: a["tried"] for a in summary["assignments"]}
    for uid, r in rows.items():
        drive = load_drive(member) if uid == "drive-0002" else generate_drive(int(uid[-4:]), 3)
        K = load_controller(out / r["controller"])
        # the controller the unit runs holds on it, checked here on its own
        assert pole_radius(K, drive) < 1 and pole_radius(K, drive, vcm_only=True) < 1
        assert _max_ws(K, drive) < 1.0 + 1e-9
        assert r["stable_dsa"] is r["stable_vcm_only"] is True and r["three_sigma_pct"] > 0
        if r["status"] == "served":
            assert r["controller"] == f"clusters/clusters-2/{r['cluster']}/controller.json"
            original = fleet / f"designs/clusters-2/{r['cluster']}/controller.json"
            assert (out / r["controller"]).read_bytes() == original.read_bytes()
            assert tried[uid][-1]["verdict"] == "passed"
        else:  # every cluster tried failed on it, nearest first: it runs its own verified design
            assert r["controller"] == f"designs/{uid}/controller.json"
            clusters = [t for t in tried[uid] if t["cluster"] is not None]
            assert len(clusters) == 2 and all(t["verdict"] == "failed" and t["reason"] for t in clusters)
            assert clusters[0]["distance"] <= clusters[1]["distance"]
            assert json.loads((out / f"designs/{uid}/metrics.json").read_text())["status"] == "verified"
            # what the cluster's controller would have done: it breaks a bound (so it was right not to serve)
            Kc = load_controller(fleet / f"designs/clusters-2/{clusters[0]['cluster']}/controller.json")
            assert _max_ws(Kc, drive) > 1 or pole_radius(Kc, drive, vcm_only=True) >= 1
    # the rerun resumes: nothing to do
    again = _run(args)
    assert again.exit_code == 0 and "note: resumed: skipped 4 of 4 units assigned earlier, ran 0" in again.stdout
    assert (out / "assignments.csv").read_text() == text

    # without a redesign, a unit no cluster serves is refused: exit 1, no controller, never served
    refused_out = tmp_path / "refused"
    redesigned = [u for u, r in rows.items() if r["status"] == "redesigned"]
    drive = generate_drive(int(redesigned[0][-4:]), 3)
    unit = tmp_path / f"{drive.id}.json"
    unit.write_text(json.dumps(drive.to_dict()))
    res = _run(["-q", "fleet", "assign", "--fleet", fleet, "--out", refused_out, "--no-redesign", "--scheduler",
                dask.scheduler.address, unit, member])
    assert res.exit_code == 1, (res.stdout, res.stderr)
    assert res.stderr.strip().startswith(f"frdsynth: error: 1 of 2 unit(s) refused: no verified controller ({drive.id})")
    r = {x["unit"]: x for x in read_assignments(refused_out / "assignments.csv")}
    assert r[drive.id]["status"] == "refused" and r[drive.id]["controller"] is None
    assert r[drive.id]["stable_dsa"] is False and r[drive.id]["three_sigma_pct"] is None
    assert r["drive-0002"]["status"] == "served"
    assert "failed: Hinf" in res.stdout or "failed: stability" in res.stdout  # the reason, printed


def test_assign_bad_input_is_one_line(fleet, tmp_path):
    def one_line(args) -> str:
        res = _run(args)
        assert res.exit_code == 2, (res.stdout, res.stderr)
        assert len(res.stderr.splitlines()) == 1
        return res.stderr

    out = ["--out", tmp_path / "o"]
    assert "no units to assign" in one_line(["fleet", "assign", "--fleet", fleet, *out])
    assert "clusterings are clusters-2" in one_line(["fleet", "assign", "--fleet", fleet, "--strategy", "clusters-9",
                                                     "--held-out", "1", *out])
    assert "not a fleet directory" in one_line(["fleet", "assign", "--fleet", tmp_path, "--held-out", "1", *out])
    assert "no such file" in one_line(["fleet", "assign", "--fleet", fleet, *out, tmp_path / "nope.json"])
    member = fleet / "drives" / "drive-0001.json"
    assert "two units are named 'drive-0001'" in one_line(["fleet", "assign", "--fleet", fleet, *out, member, member])


@pytest.mark.slow  # 13 s; the default run keeps serving, redesign and refusal on drives (above)
def test_measured_units_are_served_from_a_measured_fleet(tmp_path, monkeypatch, dask):
    files, spec = write_stage_units(tmp_path, monkeypatch)
    fleet = tmp_path / "fleet"
    res = _run(["-q", "fleet", "--frd", *files[:4], "--spec", spec, "--ts", "1e-4", "--clusters", "1", "--scheduler",
                dask.scheduler.address, "--out", fleet, "--no-report"])
    assert res.exit_code == 0, (res.stdout, res.stderr)
    out = tmp_path / "assigned"
    res = _run(["-q", "fleet", "assign", "--fleet", fleet, "--out", out, "--scheduler", dask.scheduler.address,
                files[0], files[4]])  # a member and a unit the fleet has not seen
    assert res.exit_code == 0, (res.stdout, res.stderr)
    rows = {r["unit"]: r for r in read_assignments(out / "assignments.csv")}
    assert rows["u1"]["status"] == "served" and rows["u1"]["cluster"] == 0
    for r in rows.values():
        assert r["status"] in ("served", "redesigned") and r["stable_dsa"] is True
        assert r["stable_vcm_only"] is None and r["max_abs_ycp_nm"] is None  # one channel: no vcm-only loop, no stroke
        assert 0 < r["three_sigma_pct"] < 100
    # a unit measured on another grid cannot be compared point by point: refused before any work
    import _plants as P

    odd = P.write_units(tmp_path / "other", 2, P.grid("lin", 1400))[0]
    res = _run(["fleet", "assign", "--fleet", fleet, "--out", tmp_path / "o2", odd])
    assert res.exit_code == 2 and "not the fleet's" in res.stderr
