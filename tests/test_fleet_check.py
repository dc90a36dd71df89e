"""A given controller on a population (issue 17 §1): the per-drive check agrees with independent
eigenvalue and lifted-map computations, a diverging table is never scored, ``hdd fleet --controller``
reports each controller as a strategy (and fails when one does not hold), and every benchmark design's
record and report carry the population check.

The controller is a fast benchmark design (the paper preset at order 8 on 40 points, ~3 s of design)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner

from _fleet_shared import csv_rows
from frdsynth.cli import main
from frdsynth.fleet.check import check_drive, check_population
from frdsynth.hdd.population import generate
from frdsynth.fleet.results import COLUMNS
from frdsynth.hdd import params as P
from frdsynth.hdd.rro_learning import harmonic_omega, lifted_radius, sensitivities
from frdsynth.hdd.stability import pole_radius
from frdsynth.io.controller_json import load_controller, save_controller
from frdsynth.periodic.law import LearningLaw

FAST = ["hdd", "design", "--preset", "paper", "--order", "8", "--points", "40", "--iterations", "1"]


def _run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """A benchmark design directory with the default population check on 5 drives, its report and its
    controller."""
    out = tmp_path_factory.mktemp("design")
    res = _run([*FAST, "--population", "5", "--population-seed", "2", "--out", out])
    assert res.exit_code == 0, (res.stdout, res.stderr)
    return out, load_controller(out / "controller.json"), res.stdout


def _with_learning(K, factor: float):
    """``K`` with a table on harmonics 1-4 whose gains give |1 - g S| = |1 - factor| on case 2: converging for
    factor 0.5, diverging for -0.5 (on every drive near the case)."""
    h = np.arange(1, 5)
    S = sensitivities(K, harmonic_omega(h), [2])[0][0]
    return replace(K, rro_learning=LearningLaw(P.SECTORS, h, factor / S))


def test_the_check_agrees_with_independent_computations(designed):
    _, K, _ = designed
    pc = check_population(K, drives=4, seed=2, scored=2)
    drives = generate(4, 2)
    assert [c.drive for c in pc.checks] == [d.id for d in drives]
    for k, (c, d) in enumerate(zip(pc.checks, drives)):
        assert c.pole_radius_dsa == pytest.approx(pole_radius(K, d), rel=1e-12)
        assert c.pole_radius_vcm_only == pytest.approx(pole_radius(K, d, vcm_only=True), rel=1e-12)
        assert c.learning_converges is None  # no table
        assert (c.three_sigma_pct is not None) == (k < 2 and c.stable_dsa)  # the first 2 scored
    d = pc.as_dict()
    assert d["drives"] == 4 and d["scored_drives"] == 2 and d["seed"] == 2
    assert d["fraction_stable_dsa"] == np.mean([c.stable_dsa for c in pc.checks])
    assert len(d["three_sigma_pct"]["values"]) == sum(c.three_sigma_pct is not None for c in pc.checks)


def test_a_diverging_table_is_reported_and_never_scored(designed):
    _, K, _ = designed
    drive = generate(1, 5)[0]
    good, bad = check_drive(_with_learning(K, 0.5), drive), check_drive(_with_learning(K, -0.5), drive)
    for c, K_l in ((good, _with_learning(K, 0.5)), (bad, _with_learning(K, -0.5))):
        assert c.stable_dsa and c.stable_vcm_only
        assert c.learning_radius_dsa == pytest.approx(lifted_radius(K_l, drive), rel=1e-9)
        assert c.learning_radius_vcm_only == pytest.approx(lifted_radius(K_l, drive, vcm_only=True), rel=1e-9)
    assert good.learning_converges is True and good.three_sigma_pct is not None
    assert bad.learning_radius_dsa > 1 and bad.learning_converges is False
    assert bad.three_sigma_pct is None and bad.max_abs_ycp_nm is None


def test_hdd_fleet_checks_given_controllers(designed, tmp_path, dask_cluster):
    _, K, _ = designed
    good, bad = tmp_path / "good.json", tmp_path / "diverging.json"
    save_controller(_with_learning(K, 0.5), good)
    save_controller(_with_learning(K, -0.5), bad)
    out = tmp_path / "fleet"
    res = _run(["-q", "hdd", "fleet", "--drives", "3", "--seed", "2", "--controller", good, "--controller", bad,
                "--scheduler", dask_cluster[0].scheduler.address, "--out", out, "--no-report"])
    # the diverging table: the fleet is not served, exit 1 with one line, each strategy's reason printed
    assert res.exit_code == 1, (res.stdout, res.stderr)
    assert res.stderr.splitlines() == [
        f"frdsynth: error: 1 of 2 strategies do not serve every unit with a verified controller (diverging); see "
        f"{out}/summary.json"]
    assert "diverging: 3 of 3 unit(s) not served" in res.stdout
    rows = csv_rows(out / "results.csv")
    assert tuple(rows[0]) == COLUMNS
    body = [dict(zip(COLUMNS, r)) for r in rows[1:]]
    assert [r["strategy"] for r in body] == ["good"] * 3 + ["diverging"] * 3
    for r in body:
        assert r["controller"] == f"controllers/{r['strategy']}.json" and r["clusters"] == r["cluster"] == ""
        assert r["stable_dsa"] == r["stable_vcm_only"] == "True"
        converges = r["strategy"] == "good"
        assert r["learning_converges"] == str(converges)
        assert (float(r["learning_radius_dsa"]) < 1) == converges
        assert (r["three_sigma_pct"] != "") == converges  # a diverging table is never scored
    assert (out / "controllers" / "good.json").read_bytes() == good.read_bytes()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    s = {x["name"]: x for x in summary["strategies"]}
    assert s["good"]["kind"] == "check" and s["good"]["designs"] == 0 and s["good"]["status"] == "passed"
    assert s["good"]["learning_converges_fraction"] == 1.0 and s["diverging"]["learning_converges_fraction"] == 0.0
    assert s["diverging"]["status"] == "failed" and s["diverging"]["unserved"] == ["drive-0000", "drive-0001",
                                                                                     "drive-0002"]
    assert s["diverging"]["worst_three_sigma_pct"] is None


def test_hdd_fleet_controller_names_are_checked(tmp_path, designed):
    _, K, _ = designed
    a, b = tmp_path / "a" / "x.json", tmp_path / "b" / "x.json"
    for p in (a, b):
        p.parent.mkdir()
        save_controller(K, p)
    res = _run(["hdd", "fleet", "--drives", "2", "--controller", a, "--controller", b, "--out", tmp_path / "f"])
    assert res.exit_code == 2 and "another controller file is also named 'x'" in res.stderr
    assert not (tmp_path / "f").exists()


def test_every_benchmark_design_records_and_reports_its_population_check(designed):
    out, K, stdout = designed
    assert "population: 5 drives of seed 2 in " in stdout
    rec = json.loads((out / "metrics.json").read_text())
    block = rec["extensions"]["population"]
    assert block["drives"] == 5 and block["seed"] == 2 and block["scored_drives"] == 5
    assert [c["drive"] for c in block["checks"]] == [f"drive-{k:04d}" for k in range(5)]
    assert block["fraction_stable_dsa"] == np.mean([pole_radius(K, d) < 1 for d in generate(5, 2)])
    # the check's time is in the record's timing and counted in the total
    assert rec["timing_s"]["population"] == pytest.approx(block["elapsed_s"])
    assert rec["timing_s"]["total"] >= rec["timing_s"]["population"]
    html = (out / "report.html").read_text()
    section = html[html.index('<section id="population">'):]
    section = section[:section.index("</section>")]
    assert "seed 2" in section and "The worst drives" in section and "data:image/png;base64," in section
    assert f"{100 * block['fraction_stable']:.1f} %" in section
