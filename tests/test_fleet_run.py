"""The fleet on Dask: a full run writes every output with the exact columns and keys, a rerun resumes and
skips everything, a worker killed mid-run loses nothing, the same seed gives the same clusters, and the
result store refuses what it must. The runs share one local cluster of 2 worker processes and use a tiny
design preset (``_fleet_shared.TINY``)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import pyarrow.parquet as pq
import pytest

from _fleet_shared import TINY, csv_rows, finite
from frdsynth.errors import FrdsynthError
from frdsynth.fleet.hdd_fleet import hdd_fleet, hdd_plan
from frdsynth.hdd.population import generate, load_drive
from frdsynth.fleet.results import COLUMNS
from frdsynth.fleet.runner import Cluster
from frdsynth.fleet.store import fingerprint, read_result, task_path, write_result
from frdsynth.fleet.workflow import cluster_units

SUMMARY_KEYS = {"drives", "scheduler", "status", "strategies"}
STRATEGY_KEYS = {"name", "kind", "clusters", "designs", "mean_three_sigma_pct", "p95_three_sigma_pct",
                 "worst_three_sigma_pct", "all_stable", "learning_converges_fraction", "design_time_s", "failures",
                 "unserved", "status", "splits"}


@pytest.fixture(scope="module")
def dask(dask_cluster):
    return dask_cluster


# ---------------------------------------------------------------- the store (no Dask)
def test_store_keeps_only_complete_results_of_the_same_work(tmp_path):
    fp = fingerprint({"a": 1, "b": [1.5, None]})
    assert fp == fingerprint({"b": [1.5, None], "a": 1})  # key order does not matter
    assert fp != fingerprint({"a": 2, "b": [1.5, None]})
    assert read_result(tmp_path, "design/clusters-1/0", fp) is None
    write_result(tmp_path, "design/clusters-1/0", fp, {"status": "verified"}, elapsed_s=1.0)
    assert read_result(tmp_path, "design/clusters-1/0", fp)["result"] == {"status": "verified"}
    assert read_result(tmp_path, "design/clusters-1/0", "other") is None  # other inputs: not finished
    path = task_path(tmp_path, "design/clusters-1/0")
    path.write_text(path.read_text()[:20])  # a truncated copy
    assert read_result(tmp_path, "design/clusters-1/0", fp) is None
    assert not [p for p in path.parent.iterdir() if p.name.endswith(".tmp")]
    with pytest.raises(ValueError):
        task_path(tmp_path, "../escape")


def test_same_seed_same_clusters():
    a = cluster_units(hdd_plan(drives=12, seed=5, clusters=(1, 3), per_drive=False, preset=TINY)[1])
    b = cluster_units(hdd_plan(drives=12, seed=5, clusters=(1, 3), per_drive=False, preset=TINY)[1])
    c = cluster_units(hdd_plan(drives=12, seed=6, clusters=(1, 3), per_drive=False, preset=TINY)[1])
    assert a == b
    assert a != c
    for s in a:
        assert sum(s["sizes"]) == 12 and len(s["groups"]) == s["clusters"]
        for g in s["groups"]:
            assert g["design_members"][0] == g["medoid"] and set(g["design_members"]) <= set(g["members"])


def test_an_unreachable_scheduler_is_one_line():
    with pytest.raises(FrdsynthError, match=r"^cannot connect to the Dask scheduler tcp://127\.0\.0\.1:9 "):
        with Cluster(scheduler="tcp://127.0.0.1:9", timeout=1.0):
            pass


# ---------------------------------------------------------------- full run and resume
def test_full_run_writes_every_output_and_a_rerun_skips_everything(tmp_path, dask):
    client, _ = dask
    out = tmp_path / "fleet"
    lines: list[str] = []
    # max_members 2: the clusters' controllers are designed on 2 drives and verified on all
    run = hdd_fleet(out, drives=4, seed=3, clusters=(1, 2), per_drive=True, preset=TINY, client=client,
                    quiet=True, say=lines.append, max_members=2)
    n_tasks = (1 + 2 + 4) + 3 * 4
    assert run.stats.ran == n_tasks and run.stats.skipped == 0
    # the drives, exactly as generated
    for d in generate(4, 3):
        assert load_drive(out / "drives" / f"{d.id}.json") == d
    # results.csv and .parquet: exact columns, one row per drive and strategy
    rows = csv_rows(out / "results.csv")
    assert tuple(rows[0]) == COLUMNS
    assert len(rows) == 1 + 3 * 4
    table = pq.read_table(out / "results.parquet")
    assert tuple(table.column_names) == COLUMNS and table.num_rows == 12
    t = table.to_pydict()
    assert len(set(zip(t["drive"], t["strategy"]))) == 12
    assert set(t["strategy"]) == {"clusters-1", "clusters-2", "per-drive"}
    assert all(t["stable_dsa"]) and all(t["stable_vcm_only"])
    assert finite(t["three_sigma_pct"]) and finite(t["max_abs_ycp_nm"])
    assert set(t["reason"]) == {None}  # every unit served: no reason
    # no controller here has an RRO-learning table: its columns are empty
    assert set(t["learning_converges"]) == set(t["learning_radius_dsa"]) == {None}
    per = [i for i, s in enumerate(t["strategy"]) if s == "per-drive"]
    assert all(t["clusters"][i] is None and t["cluster"][i] is None for i in per)
    # every controller the rows name exists, with its record
    for c in set(t["controller"]):
        assert c.endswith("/controller.json") and (out / c).is_file()
        rec = json.loads((out / c).parent.joinpath("metrics.json").read_text())
        assert rec["status"] == "verified" and rec["extensions"]["fleet"]["members"]
    # the clusters-1 design is verified on every drive: eigenvalues of all 4, H-infinity bounds on those
    # it was not designed on (after growing its design members while one of them failed)
    rec = json.loads((out / "designs/clusters-1/0/metrics.json").read_text())
    eig = [c for c in rec["verification"]["checks"] if c["kind"] == "stability-eigenvalues"]
    assert len(eig) == 2 and all(len(c["evidence"]["pole_radius"]) == 4 for c in eig)
    assert [c["name"] for c in eig] == ["stability DSA (state-space eigenvalues, 4 drive(s))",
                                        "stability VCM only (state-space eigenvalues, 4 drive(s))"]
    ext = rec["extensions"]["fleet"]
    assert len(ext["members"]) == 4 and set(ext["design_members"]) <= set(ext["members"])
    assert len(ext["design_members"]) == 2 + len(ext["added_members"]) and ext["design_rounds"] >= 1
    assert ext["stop_reason"] == "verified on all 4 members" and ext["needs_split"] is False
    assert len(ext["growth"]) == ext["design_rounds"] and ext["growth"][-1]["status"] == "passed"
    assert ext["added_members"] == [m for g in ext["growth"] for m in g["added"]]
    others = [c for c in rec["verification"]["checks"] if "other" in c["name"]]
    assert bool(others) == (len(ext["design_members"]) < 4)
    # summary.json: exact keys
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == SUMMARY_KEYS and summary["drives"] == 4 and summary["status"] == "passed"
    assert summary["scheduler"] == client.scheduler.address
    assert [s["name"] for s in summary["strategies"]] == ["clusters-1", "clusters-2", "per-drive"]
    for s in summary["strategies"]:
        assert set(s) == STRATEGY_KEYS and s["all_stable"] is True and s["status"] == "passed"
        assert s["failures"] == [] and s["unserved"] == [] and s["learning_converges_fraction"] is None
        assert s["mean_three_sigma_pct"] <= s["p95_three_sigma_pct"] <= s["worst_three_sigma_pct"]
    assert [s["clusters"] for s in summary["strategies"]] == [1, 2, None]
    assert [s["kind"] for s in summary["strategies"]] == ["clusters", "clusters", "per-unit"]
    assert [s["designs"] for s in summary["strategies"]] == [1, 2, 4]
    html = (out / "report.html").read_text()
    assert html.startswith("<!DOCTYPE html>") and html.count("data:image/png;base64,") >= 4
    # the distance by its name, in the manifest and the report's caption
    assert json.loads((out / "fleet.json").read_text())["settings"]["distance"]["name"] == "chordal"
    assert "the chordal distances (chordal distance" in html
    assert json.loads((out / "clusters.json").read_text())["strategies"][1]["clusters"] == 2
    # the store: one complete result per task, no temporary file left
    files = [p for p in (out / "tasks").rglob("*") if p.is_file()]
    assert len(files) == n_tasks and not [p for p in files if p.name.endswith(".tmp")]
    assert all(json.loads(p.read_text())["format"] == "frdsynth.fleet.task/1" for p in files)
    # the rerun finds everything finished, says so, and writes the same results
    before = (out / "results.csv").read_text()
    lines.clear()
    again = hdd_fleet(out, drives=4, seed=3, clusters=(1, 2), per_drive=True, preset=TINY, client=client,
                      quiet=True, say=lines.append, max_members=2)
    assert again.stats.ran == 0 and again.stats.skipped == n_tasks
    assert f"note: resumed: skipped {n_tasks} of {n_tasks} tasks finished earlier, ran 0" in lines
    assert (out / "results.csv").read_text() == before
    # other settings in the same directory: the old outputs are set aside, unchanged tasks reused
    lines.clear()
    third = hdd_fleet(out, drives=4, seed=3, clusters=(2,), per_drive=False, preset=TINY, client=client,
                      quiet=True, say=lines.append, report=False, max_members=2)
    assert third.stats.ran == 0 and third.stats.skipped == 2 + 4
    assert (out / "report.html.stale").exists() and not (out / "report.html").exists()
    assert len(csv_rows(out / "results.csv")) == 1 + 4


# ---------------------------------------------------------------- a worker dies mid-run
def test_a_killed_worker_loses_nothing(tmp_path, dask):
    client, _ = dask
    out = tmp_path / "fleet"
    killed: list[int] = []

    def killer():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not killed:
            if (out / "tasks").is_dir() and any((out / "tasks").rglob("*.json")):
                busy = [w for w, keys in client.processing().items() if keys]
                if busy:
                    pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                    os.kill(pid, signal.SIGKILL)  # no clean-up: a crash
                    killed.append(pid)
                    return
            time.sleep(0.05)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    run = hdd_fleet(out, drives=6, seed=4, clusters=(1, 2), per_drive=False, preset=TINY, client=client, quiet=True)
    thread.join(5)
    assert killed, "no worker was killed during the run"
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    table = pq.read_table(out / "results.parquet").to_pydict()
    assert len(table["drive"]) == 12 and len(set(zip(table["drive"], table["strategy"]))) == 12
    assert all(table["stable_dsa"]) and finite(table["three_sigma_pct"])
    assert run.stats.ran == 3 + 12
    # the nanny restarted it: the cluster has its 2 workers again
    deadline = time.monotonic() + 60
    while len(client.scheduler_info()["workers"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    assert len(client.scheduler_info()["workers"]) == 2
