"""``frdsynth fleet`` and ``frdsynth hdd fleet`` at the command line: the generic fleet on generated
measured units with its own local cluster, the benchmark fleet on an existing scheduler (and its resume),
and bad input refused in one line (exit 2) before any cluster starts."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner

import _plants as P
from _fleet_shared import TINY_CLI, csv_rows, write_stage_units
from frdsynth.cli import main
from frdsynth.fleet.results import COLUMNS


def _run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_measured_fleet_on_generated_units(tmp_path, monkeypatch):
    files, spec = write_stage_units(tmp_path, monkeypatch)
    out = tmp_path / "out"
    # (the per-unit strategy of a measured fleet: test_fleet_run)
    res = _run(["-q", "fleet", "--frd-dir", files[0].parent, "--spec", spec, "--ts", "1e-4", "--clusters", "1,2",
                "--workers", "2", "--out", out])
    assert res.exit_code == 0, (res.stdout, res.stderr)
    # quiet: the closing table and the written files, no progress lines and no progress bar
    assert "dask:" not in res.stdout and "fleet tasks" not in res.stderr
    assert f"wrote {out / 'results.csv'}" in res.stdout
    rows = csv_rows(out / "results.csv")
    assert tuple(rows[0]) == COLUMNS and len(rows) == 1 + 2 * 5
    body = [dict(zip(COLUMNS, r)) for r in rows[1:]]
    assert {r["drive"] for r in body} == {f"u{i}" for i in range(1, 6)}
    # one channel ("motor"): no vcm-only check; no stroke
    assert all(r["stable_dsa"] == "True" and r["stable_vcm_only"] == "" and r["max_abs_ycp_nm"] == "" for r in body)
    assert all(0 < float(r["three_sigma_pct"]) < 100 for r in body)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["drives"] == 5 and summary["scheduler"] == "local"
    assert [(s["name"], s["clusters"], s["designs"], s["all_stable"]) for s in summary["strategies"]] == [
        ("clusters-1", 1, 1, True), ("clusters-2", 2, 2, True)]
    for r in body:
        d = (out / r["controller"]).parent
        assert (d / "metrics.json").is_file() and (d / "frd.npz").is_file()
    assert (out / "report.html").read_text().startswith("<!DOCTYPE html>")


def test_hdd_fleet_on_an_existing_scheduler(tmp_path, dask_cluster):
    out = tmp_path / "out"
    args = ["hdd", "fleet", "--drives", "3", "--seed", "2", "--clusters", "1", *TINY_CLI, "--out", out, "--no-report"]
    address = dask_cluster[0].scheduler.address
    res = _run([*args, "--scheduler", address])
    assert res.exit_code == 0, (res.stdout, res.stderr)
    assert f"dask: {address}, 2 worker(s)" in res.stdout
    assert json.loads((out / "summary.json").read_text())["scheduler"] == address
    assert sorted(p.name for p in (out / "drives").iterdir()) == ["drive-0000.json", "drive-0001.json",
                                                                  "drive-0002.json"]
    # the rerun needs no cluster at all: everything is stored (nothing listens at the address it is given;
    # connecting would fail, see test_fleet_run's unreachable scheduler)
    res = _run([*args, "--scheduler", "tcp://127.0.0.1:9"])
    assert res.exit_code == 0, (res.stdout, res.stderr)
    assert "note: resumed: skipped 4 of 4 tasks finished earlier, ran 0" in res.stdout


@pytest.fixture
def no_dask(monkeypatch):
    """Starting a cluster is a test failure: bad input must be refused before."""
    import frdsynth.fleet.runner as R

    def fail(*args, **kwargs):
        raise AssertionError("a Dask cluster was started before the input was checked")

    monkeypatch.setattr(R, "Cluster", fail)


def _one_line(args) -> str:
    res = _run(args)
    assert res.exit_code == 2, (res.stdout, res.stderr)
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("frdsynth: error: "), res.stderr
    return lines[0]


@pytest.mark.parametrize("extra, message", [
    (["--drives", "0"], "--drives must be a positive integer (got 0)"),
    (["--drives", "3", "--clusters", "4"], "--clusters 4 is more than the 3 drives"),
    (["--drives", "3", "--clusters", "1,x"], "--clusters: cannot read 'x' (use e.g. 1,4,16)"),
    (["--drives", "3", "--clusters", "0"], "--clusters: the number of clusters must be positive (got 0)"),
    (["--drives", "3", "--clusters", ""], "nothing to do"),
    (["--drives", "3", "--scheduler", "localhost:8786"], "expected a Dask scheduler address"),
    (["--drives", "3", "--scheduler", "tcp://127.0.0.1:9", "--workers", "2"], "--workers sizes the local cluster"),
])
def test_hdd_fleet_bad_input(tmp_path, no_dask, extra, message):
    assert message in _one_line(["hdd", "fleet", *extra, "--out", tmp_path / "out"])
    assert not (tmp_path / "out").exists()


def test_fleet_bad_input(tmp_path, monkeypatch, no_dask):
    files, spec = write_stage_units(tmp_path, monkeypatch)
    _, spec0 = write_stage_units(tmp_path, monkeypatch, poles=0)
    units = files[0].parent
    out = ["--clusters", "1,2", "--out", tmp_path / "out"]
    assert "no FRD files given" in _one_line(["fleet", "--spec", spec, *out])
    assert "either --frd FILES... or --frd-dir DIR" in _one_line(["fleet", "--frd", files[0], "--frd-dir", units,
                                                                  "--spec", spec, *out])
    assert "not a directory" in _one_line(["fleet", "--frd-dir", tmp_path / "nope", "--spec", spec, *out])
    assert "poles_at_one = 0 is declared, but the data show 2" in _one_line(
        ["fleet", "--frd-dir", units, "--spec", spec0, "--ts", "1e-4", *out])
    assert "--clusters 9 is more than the 5 units" in _one_line(
        ["fleet", "--frd-dir", units, "--spec", spec, "--ts", "1e-4", *out, "--clusters", "9"])
    assert "Ts" in _one_line(["fleet", "--frd-dir", units, "--spec", spec, *out])
    assert "no such specification file" in _one_line(["fleet", "--frd-dir", units, "--spec", tmp_path / "x.toml",
                                                      "--ts", "1e-4", *out])
    assert not (tmp_path / "out").exists()
    f = tmp_path / "a_file"
    f.write_text("x")
    assert "is an existing file, not a directory" in _one_line(["fleet", "--frd-dir", units, "--spec", spec,
                                                                "--ts", "1e-4", "--clusters", "1", "--out", f])


class _Touch:
    """Pickled, loading it touches ``path``: the code a pickle may run."""

    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        from pathlib import Path

        return (Path.touch, (Path(self.path),))


def test_fleet_reads_no_pickle_it_was_not_asked_to(tmp_path, monkeypatch, no_dask):
    """A directory scan never unpickles (and says so); a pickle named with --frd needs --allow-pickle."""
    import pickle

    from frdsynth.fleet.measured_fleet import frd_dir_files

    files, spec = write_stage_units(tmp_path, monkeypatch)
    units = files[0].parent
    marker = tmp_path / "code ran"
    (units / "extra.pkl").write_bytes(pickle.dumps(_Touch(marker)))
    assert frd_dir_files(units) == (sorted(files), [units / "extra.pkl"])
    # read as far as the clusters check, which comes before any cluster starts: 5 units, the pickle not among them
    res = _run(["fleet", "--frd-dir", units, "--spec", spec, "--ts", "1e-4", "--clusters", "9", "--out",
                tmp_path / "out"])
    assert res.exit_code == 2 and "--clusters 9 is more than the 5 units" in res.stderr, (res.stdout, res.stderr)
    assert res.stdout.splitlines()[0] == (
        f"note: --frd-dir {units}: 1 pickle file(s) not read (extra.pkl): a directory scan never unpickles, which "
        "runs code from the file; name them with --frd and --allow-pickle if you trust them")
    only = tmp_path / "only_pickles"
    only.mkdir()
    (only / "u.pkl").write_bytes(pickle.dumps(_Touch(marker)))
    assert _one_line(["fleet", "--frd-dir", only, "--spec", spec, "--out", tmp_path / "out"]) == (
        f"frdsynth: error: --frd-dir {only}: no FRD files (.csv, .txt, .npz, .mat); 1 pickle file(s) not read (u.pkl): "
        "a directory scan never unpickles, which runs code from the file; name them with --frd and --allow-pickle "
        "if you trust them")
    assert _one_line(["fleet", "--frd", *files, units / "extra.pkl", "--spec", spec, "--ts", "1e-4",
                      "--out", tmp_path / "out"]) == (
        f"frdsynth: error: {units / 'extra.pkl'}: reading a pickle runs code from the file: pass --allow-pickle if you "
        "trust it")
    assert not marker.exists() and not (tmp_path / "out").exists()


def test_another_fleets_directory_is_refused(tmp_path, no_dask):
    out = tmp_path / "out"
    out.mkdir()
    (out / "fleet.json").write_text(json.dumps({"format": "frdsynth.fleet/1", "kind": "hdd", "units": 7,
                                                "units_fingerprint": "0" * 20}))
    line = _one_line(["hdd", "fleet", "--drives", "2", "--clusters", "1", "--out", out])
    assert "holds another fleet (hdd, 7 units); use a new directory" in line
    assert not (out / "drives").exists()


@pytest.mark.slow  # 45 s; the default run keeps resume and worker loss (test_fleet_run)
def test_ctrl_c_leaves_a_consistent_directory_and_the_rerun_resumes(tmp_path):
    out = tmp_path / "out"
    n = 5  # 3 designs and 10 scores: the run outlasts the interrupt, which follows the first task
    total = 3 + 2 * n
    args = [sys.executable, "-m", "frdsynth.cli", "hdd", "fleet", "--drives", str(n), "--seed", "1", "--clusters",
            "1,2", *TINY_CLI, "--workers", "2", "--out", str(out), "--no-report"]
    # a shell that starts the tests in the background (no job control) makes SIGINT ignored, and the ignored
    # disposition is inherited: give the child Ctrl-C back, as a terminal would
    # its own process group, which Ctrl-C at a terminal signals as a whole: the command and its Dask workers
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None and not any((out / "tasks").rglob("*.json")):
        time.sleep(0.1)
    # Ctrl-C as a person presses it: again if the first one is not acted on within a second
    stdout = stderr = ""
    for _ in range(20):
        if proc.poll() is not None:
            break
        os.killpg(proc.pid, signal.SIGINT)
        try:
            stdout, stderr = proc.communicate(timeout=1.0)
        except subprocess.TimeoutExpired:
            continue
    if proc.poll() is None:
        stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (stdout, stderr)
    assert stderr.splitlines()[-1] == "frdsynth: interrupted"
    # the one line, not the workers' tracebacks or Dask's logs of the shutdown
    assert "Traceback" not in stderr and "distributed." not in stderr, stderr
    assert "rerun the same command to resume" in stdout
    assert not (out / "results.csv").exists() and not (out / "summary.json").exists()
    stored = [json.loads(p.read_text()) for p in (out / "tasks").rglob("*.json")]
    assert 1 <= len(stored) < total and all(d["format"] == "frdsynth.fleet.task/1" for d in stored)
    res = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, (res.stdout, res.stderr)
    assert (f"note: resumed: skipped {len(stored)} of {total} tasks finished earlier, ran {total - len(stored)}"
            in res.stdout)
    assert len(csv_rows(out / "results.csv")) == 1 + 2 * n


@pytest.mark.slow  # 30 s; the default run keeps the reason in console, csv, summary and report (test_fleet_grow)
def test_a_failed_design_is_loud_and_retried_on_request(tmp_path, monkeypatch):
    files, _ = write_stage_units(tmp_path, monkeypatch)
    spec = tmp_path / "infeasible.toml"  # |S| <= -3 dB everywhere: no controller meets it
    spec.write_text(P.stage_spec(2).replace("bound_db = 6", "bound_db = -3"))
    out = tmp_path / "out"
    args = ["-q", "fleet", "--frd", *files[:3], "--spec", spec, "--ts", "1e-4", "--clusters", "1", "--workers", "1",
            "--out", out]
    res = _run(args)
    assert res.exit_code == 1, (res.stdout, res.stderr)
    # the reason, on one line in the console, in summary.json and in the report
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("clusters-1 design 0: error: "))
    assert "InfeasibleError" in line and "'|S| <= 6 dB'" in line
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    (s,) = summary["strategies"]
    assert s["status"] == "failed" and s["unserved"] == ["u1", "u2", "u3"]
    assert s["failures"] == [{"design": "clusters-1/0", "status": "error", "reason": line.split(": error: ", 1)[1]}]
    assert "InfeasibleError" in (out / "designs/clusters-1/0/error.txt").read_text()
    html = (out / "report.html").read_text()
    assert "NOT ALL SERVED" in html and 'id="failures"' in html and "InfeasibleError" in html
    assert res.stderr.startswith("frdsynth: error: 1 of 1 strategies do not serve every unit")
    # an infeasible specification stays infeasible: a rerun does not retry it unless asked
    again = _run(args)
    assert again.exit_code == 1 and "note: resumed: skipped 4 of 4 tasks" in again.stdout
    forced = _run([*args, "--retry-failed"])
    assert forced.exit_code == 1 and "note: running again 1 design(s) that failed earlier: clusters-1/0" in forced.stdout
    assert "note: resumed: skipped 0 of 4 tasks" not in forced.stdout


def test_stored_solver_failures_are_retried_by_default():
    from frdsynth.fleet.runner import Task
    from frdsynth.fleet.workflow import retry_failed

    tasks = [Task("design/clusters-1/0", "a", len, {}), Task("design/clusters-1/1", "b", len, {}),
             Task("score/clusters-1/u1", "c", len, {}, ("design/clusters-1/0",)),
             Task("score/clusters-1/u2", "d", len, {}, ("design/clusters-1/1",))]

    def stored():
        return {"design/clusters-1/0": {"status": "error", "error": "SolverError", "message": "iteration limit"},
                "design/clusters-1/1": {"status": "failed", "message": "Hinf S ..."},
                "score/clusters-1/u1": {"drive": "u1"}, "score/clusters-1/u2": {"drive": "u2"}}

    done = stored()
    assert retry_failed(tasks, done, None) == ["design/clusters-1/0"]  # the solver error, and its unit's score
    assert set(done) == {"design/clusters-1/1", "score/clusters-1/u2"}
    done = stored()
    assert retry_failed(tasks, done, True) == ["design/clusters-1/0", "design/clusters-1/1"]
    assert done == {}
    done = stored()
    assert retry_failed(tasks, done, False) == [] and done == stored()
