"""A cluster design's growth of its design members (issue 19 §1, §4): the design members grow while the
design improves, 4, 8, 16, ... of the worst failing members a round, with no round limit; growing stops
when the design is verified on every member, when every member is a design member (a cluster that may need
a split, said so), or when a round cannot be computed (the design before it kept, unverified, with the
reason); the fleet extension keeps the history, and a design's stop reason reaches the console,
``results.csv``, ``summary.json`` and the report.

The growth itself is tested with a fake ``attempt`` (no design, no file); the last test runs a real tiny
fleet on an in-process Dask cluster (threads, so that the monkeypatches apply to its tasks)."""

from __future__ import annotations

import json

import pytest

from _fleet_shared import TINY
from frdsynth.errors import InfeasibleError, SolverError
from frdsynth.fleet import tasks
from frdsynth.fleet.results import COLUMNS, read_results_csv, row_reason, unit_design
from frdsynth.verify import Check, CheckStatus, Verification

INPUTS = {"strategy": "clusters-1", "cluster": 0, "out": "designs/clusters-1/0"}
PASS = Verification((Check("bounds", CheckStatus.PASSED, "held"),))
FAIL = Verification((Check("|S| <= 6 dB (the other members)", CheckStatus.FAILED, "broken by 2.5 % at 20.9 kHz"),))


@pytest.fixture
def written(monkeypatch):
    """``tasks._write_design`` replaced: what would be written (design, verification, fleet extension), and
    the result the real one returns."""
    out: dict = {}

    def fake(root, inputs, d, ver, *, fleet, t0):
        out.update(design=d, verification=ver, fleet=fleet)
        bad = ver.failures()
        return {"status": "verified" if ver.passed else ver.status.value, "controller": f"{inputs['out']}/c.json",
                "metrics": f"{inputs['out']}/m.json",
                "message": "" if not bad else f"{bad[0].name}: {bad[0].detail}", "design_time_s": 0.0}

    monkeypatch.setattr(tasks, "_write_design", fake)
    return out


def _grow(members, chosen, attempt, root=".", splitter=None):
    return tasks._grow(root, INPUTS, members, chosen, lambda _members: attempt, lambda x: x, 0.0, splitter)


def _names(n):
    return [f"drive-{i:04d}" for i in range(n)]


def test_growth_continues_while_it_improves_past_the_old_round_limit(written):
    members = _names(60)
    calls = []

    def attempt(chosen, others):
        calls.append(list(chosen))
        r = len(calls)
        if r <= 8:  # 3 members fail a round, each round less: improving, 8 rounds
            failing = [(i, 1.0 + 0.1 * (9 - r) - 0.01 * i) for i in range(3)]
            return f"design {r}", FAIL, failing
        return f"design {r}", PASS, []

    res = _grow(members, members[:2], attempt)
    ext = written["fleet"]
    assert res["status"] == "verified" and written["design"] == "design 9" and written["verification"] is PASS
    assert ext["design_rounds"] == 9 > 7 and len(ext["growth"]) == 9  # the old limit: 7 rounds
    assert [len(g["added"]) for g in ext["growth"]] == [3] * 8 + [0]
    assert [g["design_members"] for g in ext["growth"]] == [2 + 3 * r for r in range(9)]
    assert ext["design_members"] == calls[-1] and len(ext["design_members"]) == 2 + 24
    assert ext["added_members"] == [m for g in ext["growth"] for m in g["added"]]
    # the worst failing level per round, improving; none in the last
    levels = [g["worst_level"] for g in ext["growth"]]
    assert levels[:8] == sorted(levels[:8], reverse=True) and levels[0] == pytest.approx(1.8) and levels[8] is None
    assert [g["failing"] for g in ext["growth"]] == [3] * 8 + [0]
    assert [g["status"] for g in ext["growth"]] == ["failed"] * 8 + ["passed"]
    assert ext["stop_reason"] == "verified on all 60 members" and ext["needs_split"] is False
    assert res["message"] == "" and res["stop_reason"] == ext["stop_reason"] and res["design_rounds"] == 9


def test_the_additions_double_and_growing_stops_at_all_members(written):
    members = _names(30)

    def attempt(chosen, others):  # every other member fails, the worst first
        return f"design on {len(chosen)}", FAIL, [(i, 2.0 - 0.01 * i) for i in range(len(others))]

    res = _grow(members, members[:2], attempt)
    ext = written["fleet"]
    # 2 -> +4 -> +8 -> +16 = 30: all members in 4 rounds
    assert [len(g["added"]) for g in ext["growth"]] == [4, 8, 16, 0]
    assert [g["design_members"] for g in ext["growth"]] == [2, 6, 14, 30]
    assert [g["others"] for g in ext["growth"]] == [28, 24, 16, 0]
    # the worst failing first: the others in their order
    assert ext["growth"][0]["added"] == members[2:6]
    assert sorted(ext["design_members"]) == members and written["design"] == "design on 30"
    assert ext["stop_reason"].startswith("designed on all 30 members, failed: ") and "split" in ext["stop_reason"]
    assert ext["needs_split"] is True and res["needs_split"] is True
    assert res["status"] == "failed"
    assert res["message"].startswith("designed on all 30 members, failed: one controller may not serve this cluster")
    assert "(30 design members, 4 rounds); |S| <= 6 dB (the other members): broken by 2.5 % at 20.9 kHz" in res["message"]


def test_an_infeasible_round_keeps_the_design_before_it_with_the_reason(written):
    members = _names(20)

    def attempt(chosen, others):
        if len(chosen) > 6:
            raise InfeasibleError("the H-infinity constraints cannot all be met\n  (phase 1)")
        return f"design on {len(chosen)}", FAIL, [(i, 1.5) for i in range(len(others))]

    res = _grow(members, members[:2], attempt)
    ext = written["fleet"]
    assert written["design"] == "design on 6" and written["verification"] is FAIL
    assert ext["design_members"] == members[:6] and ext["design_rounds"] == 2
    assert ext["growth"][-1] == {"round": 3, "design_members": 14,
                                 "error": "InfeasibleError: the H-infinity constraints cannot all be met (phase 1)"}
    # the members of the round that could not be computed are not design members (its history keeps them)
    assert ext["added_members"] == members[2:6] and ext["growth"][1]["added"] == members[6:14]
    reason = ("the cluster cannot be served by one controller with this spec: InfeasibleError: the H-infinity "
              "constraints cannot all be met (phase 1) (designing on 14 of 20 members); kept the design on 6, failed")
    assert ext["stop_reason"] == reason and ext["needs_split"] is True
    assert res["status"] == "failed" and res["message"].startswith(reason + " (6 design members, 2 rounds); ")


def test_a_first_round_that_cannot_be_computed_is_an_error(tmp_path, written):
    def attempt(chosen, others):
        raise SolverError("iteration limit")

    res = _grow(_names(5), _names(2), attempt, root=tmp_path)
    assert res["status"] == "error" and res["error"] == "SolverError" and res["message"] == "SolverError: iteration limit"
    assert (tmp_path / INPUTS["out"] / "error.txt").exists() and not written


def test_growing_stops_when_no_other_member_fails(written):
    def attempt(chosen, others):  # the design breaks a check on its own design members
        return "design", FAIL, []

    res = _grow(_names(10), _names(3), attempt)
    ext = written["fleet"]
    assert ext["design_rounds"] == 1 and ext["added_members"] == [] and ext["needs_split"] is False
    assert ext["stop_reason"] == "no member outside the 3 design members fails; the design is failed on its own checks"
    assert res["message"].startswith(ext["stop_reason"])


def test_a_single_unit_design_keeps_its_plain_message(written):
    res = _grow(["u1"], ["u1"], lambda chosen, others: ("design", FAIL, []))
    assert written["fleet"]["stop_reason"] == "designed on all 1 members, failed" and not written["fleet"]["needs_split"]
    assert res["message"] == "|S| <= 6 dB (the other members): broken by 2.5 % at 20.9 kHz"


def _halves(group, chosen):
    """A fake splitter: the first and the second half of the group, each designed on its first member."""
    h = len(group) // 2
    return [(group[:h], group[:1]), (group[h:], group[h : h + 1])]


def test_a_cluster_one_controller_cannot_serve_is_split_until_each_part_is_served(written):
    """Members of two families (a..., b...): a controller holds on one family only; grown to all 8 members it
    fails, so the cluster is split, and each part's own growth ends verified on all its members."""
    members = [f"a{i}" for i in range(4)] + [f"b{i}" for i in range(4)]
    calls = []

    def attempt(chosen, others):
        calls.append(len(chosen))
        mixed = len({m[0] for m in chosen + others}) > 1
        if not mixed:
            return "design", PASS, []
        return "design", FAIL, [(i, 1.5) for i, m in enumerate(others) if m[0] != chosen[0][0]] or \
            [(i, 1.2) for i in range(len(others))]

    res = _grow(members, members[:1], attempt, splitter=_halves)
    assert res["status"] == "verified" and res["controller"] is None and res["message"] == ""
    assert [p["cluster"] for p in res["parts"]] == ["0.0", "0.1"]
    assert [p["members"] for p in res["parts"]] == [members[:4], members[4:]]
    assert [p["controller"] for p in res["parts"]] == ["designs/clusters-1/0/part-0/c.json",
                                                      "designs/clusters-1/0/part-1/c.json"]
    assert res["stop_reason"].startswith("split into 2 parts (4+4 members): designed on all 8 members, failed")
    # a unit's design is its part's
    assert unit_design(res, "b2")["controller"] == "designs/clusters-1/0/part-1/c.json"
    assert unit_design({"controller": "x"}, "b2") == {"controller": "x"}
    # without a splitter (or a single unit) nothing is split: the unverified design on all members stays
    whole = _grow(members, members[:1], attempt)
    assert whole["status"] == "failed" and "parts" not in whole and whole["needs_split"] is True


def test_splitting_stops_at_its_depth_and_names_a_part_not_served(written):
    def attempt(chosen, others):  # no controller serves two members
        return "design", FAIL, [(i, 1.5) for i in range(len(others))]

    members = _names(16)
    res = _grow(members, members[:1], attempt, splitter=_halves)
    # 3 splits at most: 8 parts of 2, each still failing (a single member would have had no other to fail on)
    assert len(res["parts"]) == 2 ** tasks.MAX_SPLIT_DEPTH and [len(p["members"]) for p in res["parts"]] == [2] * 8
    assert res["parts"][0]["cluster"] == "0.0.0.0" and res["parts"][-1]["cluster"] == "0.1.1.1"
    assert res["status"] == "failed" and all(p["status"] == "failed" for p in res["parts"])
    assert res["message"].startswith("split into 8 parts (2+2+2+2+2+2+2+2 members): ")
    assert "; part 0.0.0.0: designed on all 2 members, failed" in res["message"]


def test_failing_ranks_what_to_add():
    import numpy as np

    class FakeFRD:
        n_plants = 4

    spec = type("S", (), {"hinf": ()})()
    radii = np.array([0.9, 1.2, 0.5, 1.05])
    assert tasks._failing(None, spec, None, FakeFRD(), radii, passed=True) == [(1, 1.2), (3, 1.05)]
    # nothing breaks a bound on the points, but the checks did not pass: every member, by level
    low = np.array([0.9, 0.2, 0.95, 0.5])
    assert tasks._failing(None, spec, None, FakeFRD(), low, passed=False) == [(2, 0.95), (0, 0.9), (3, 0.5), (1, 0.2)]
    assert tasks._failing(None, spec, None, FakeFRD(), low, passed=True) == []


def test_row_reason():
    ok = {"stable_dsa": True, "stable_vcm_only": True, "learning_converges": None}
    assert row_reason(ok, {"status": "verified"}) == "" and row_reason(ok, None) == ""
    assert row_reason(ok, {"status": "failed", "message": "designed on all 4 members"}) == \
        "design failed: designed on all 4 members"
    assert row_reason({**ok, "stable_vcm_only": False}, None) == "not proven stable with the PZT failed (VCM alone)"
    assert row_reason({**ok, "stable_dsa": False, "learning_converges": False}, {"status": "verified"}) == \
        "not proven stable with every actuator; the RRO-learning table diverges"


# ---------------------------------------------------------------- a real fleet: the reason is loud
def test_a_cluster_one_controller_cannot_serve_is_split_and_served(tmp_path, monkeypatch):
    """clusters-1 of 4 drives designed on 2: the first round's checks on the 2 others are made to fail, the
    second round (4 members) to be infeasible; the design on 2 is kept, unverified, with why; the cluster is
    split and its parts (designs on at most 2 drives: every other fails) serve every drive."""
    from distributed import Client, LocalCluster

    from frdsynth.fleet.hdd_fleet import hdd_fleet

    real_design, real_verify = tasks.design, tasks.verify_on_drives

    def design(source, *args, **kwargs):
        if source.frd.n_plants > 2:
            raise InfeasibleError("phase 1 found no point that meets the bounds")
        return real_design(source, *args, **kwargs)

    def verify(*args, **kwargs):
        ver = real_verify(*args, **kwargs)
        return Verification(ver.checks + (Check("|S| <= 6 dB", CheckStatus.FAILED, "broken by 1 % at 9 kHz"),))

    monkeypatch.setattr(tasks, "design", design)
    monkeypatch.setattr(tasks, "verify_on_drives", verify)
    out = tmp_path / "fleet"
    lines: list[str] = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                      worker_dashboard_address=None, silence_logs=50) as cluster, Client(cluster) as client:
        hdd_fleet(out, drives=4, seed=3, clusters=(1,), per_drive=False, preset=TINY, client=client, quiet=True,
                  say=lines.append, max_members=2)
    rec = json.loads((out / "designs/clusters-1/0/metrics.json").read_text())
    ext = rec["extensions"]["fleet"]
    assert rec["status"] == "failed" and (out / "designs/clusters-1/0/controller.unverified.json").exists()
    assert ext["design_rounds"] == 1 and len(ext["design_members"]) == 2 and ext["needs_split"] is True
    tried = 2 + len(ext["growth"][0]["added"])  # those breaking a bound, else all the others by level
    assert tried > 2 and ext["growth"][1]["design_members"] == tried
    stop = ("the cluster cannot be served by one controller with this spec: InfeasibleError: phase 1 found no "
            f"point that meets the bounds (designing on {tried} of 4 members); kept the design on 2, failed")
    assert ext["stop_reason"] == stop
    # one controller cannot serve the cluster: it is split (k-medoids in two, again while a part cannot be
    # served), and the parts' designs, each on at most 2 drives, serve every drive
    summary = json.loads((out / "summary.json").read_text())
    (s,) = summary["strategies"]
    (split,) = s["splits"]
    assert split["design"] == "clusters-1/0" and sum(split["sizes"]) == 4 and len(split["parts"]) >= 2
    assert s["designs"] == len(split["parts"]) and s["failures"] == [] and s["status"] == "passed"
    rows = read_results_csv(out / "results.csv")
    assert len(rows) == 4 and all(r["reason"] is None and r["stable_dsa"] is True for r in rows)
    assert all(r["controller"].startswith("designs/clusters-1/0/part-") for r in rows)
    assert len({r["controller"] for r in rows}) == len(split["parts"])
    for r in rows:  # each drive's controller: a verified design whose members hold it
        rec = json.loads((out / r["controller"]).parent.joinpath("metrics.json").read_text())
        assert rec["status"] == "verified" and r["drive"] in rec["extensions"]["fleet"]["members"]
    html = (out / "report.html").read_text()
    assert f"split into {len(split['parts'])} parts: 0.0 ({split['sizes'][0]} members)" in html
    # fleet assign serves new drives from the parts: one group per part, with its medoid and controller
    from frdsynth.fleet.assign import load_fleet

    groups = load_fleet(out).groups
    assert [g.cluster for g in groups] == split["parts"] and all(g.status == "verified" for g in groups)
    for g in groups:
        part = json.loads((out / g.controller).parent.joinpath("metrics.json").read_text())["extensions"]["fleet"]
        assert g.medoid == part["design_members"][0] and g.medoid in part["members"]


def test_a_design_on_all_members_that_is_only_unverified_is_not_split(written):
    """The data cannot decide (unverified, nothing failed): its parts could not either, so no split."""
    undecided = Verification((Check("|S| <= 6 dB (the other members)", CheckStatus.UNVERIFIED, "between points"),))

    def attempt(chosen, others):
        return "design", undecided, [(i, 0.99) for i in range(len(others))]

    res = _grow(_names(6), _names(2), attempt, splitter=_halves)
    assert res["status"] == "unverified" and "parts" not in res and res["needs_split"] is True


def test_the_batched_path_designs_without_splitting(monkeypatch):
    """hdd_design splits unless its inputs say ``split: False`` (the batched path's: its batches send each
    drive to a cluster medoid's one controller)."""
    from frdsynth.hdd.population import generate

    seen = []
    monkeypatch.setattr(tasks, "_grow", lambda *args: seen.append(args[7]) or {})
    d = generate(2, 3)
    inputs = {"strategy": "clusters-1", "cluster": 0, "out": "x", "design_members": [d[0].to_dict()],
              "members": [x.to_dict() for x in d], "settings": TINY.as_dict()}
    tasks.hdd_design(".", inputs)
    tasks.hdd_design(".", {**inputs, "split": False})
    assert callable(seen[0]) and seen[1] is None
    import inspect

    from frdsynth.fleet import batched
    assert '"split": False' in inspect.getsource(batched.batched_fleet)
