"""The batched path (issue 19 §5): clusters from samples, every drive in exactly one Parquet part, each
assigned to its nearest medoid and checked with that cluster's controller (checked here against
independent computations), a summary that adds up, a moving window of tasks, and a rerun that resumes.
30 drives of the tiny preset in batches of 10 on a local cluster of 2 workers."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from _fleet_shared import TINY, local_client
from frdsynth.fleet.batched import PART_COLUMNS, batched_fleet, sample_clusters
from frdsynth.fleet.distance import cross_distance
from frdsynth.fleet.hdd_fleet import BAND_HZ
from frdsynth.hdd.population import drive_frd, generate
from frdsynth.hdd.presets import preset_grid
from frdsynth.hdd.stability import pole_radius
from frdsynth.io.controller_json import load_controller

N, SEED, K = 30, 4, 2


def test_samples_give_the_same_medoids_for_the_same_seed():
    omega = preset_grid(TINY.points)
    a = sample_clusters(drives=50, seed=1, k=3, sample_size=15, samples=3, omega=omega, band_hz=BAND_HZ, max_members=4)
    b = sample_clusters(drives=50, seed=1, k=3, sample_size=15, samples=3, omega=omega, band_hz=BAND_HZ, max_members=4)
    c = sample_clusters(drives=50, seed=2, k=3, sample_size=15, samples=3, omega=omega, band_hz=BAND_HZ, max_members=4)
    assert a == b and a.medoids != c.medoids
    assert len(a.loss) == 3 and len(a.medoids) == 3 and sum(len(m) for m in a.members) == 15
    for m, members, chosen in zip(a.medoids, a.members, a.design_members):
        assert m in members and chosen[0] == m and set(chosen) <= set(members) and len(chosen) <= 4


@pytest.mark.slow  # 41 s; the default run keeps the batched path's medoids (above)
def test_batched_path_end_to_end(tmp_path):
    out = tmp_path / "batched"
    lines: list[str] = []
    with local_client(2) as (client, _):
        run = batched_fleet(out, drives=N, seed=SEED, clusters=K, batch=10, sample_size=12, samples=2, preset=TINY,
                            window=1, client=client, quiet=True, say=lines.append)
        assert run.stats.ran == K + 3 and run.stats.skipped == 0
        again = batched_fleet(out, drives=N, seed=SEED, clusters=K, batch=10, sample_size=12, samples=2, preset=TINY,
                              client=client, quiet=True, say=lines.append)
    assert again.stats.ran == 0 and f"note: resumed: skipped {K + 3} of {K + 3} tasks finished earlier, ran 0" in lines
    parts = sorted((out / "parts").iterdir())
    assert [p.name for p in parts] == ["part-00000.parquet", "part-00001.parquet", "part-00002.parquet"]
    rows = []
    for p in parts:
        t = pq.read_table(p)
        assert tuple(t.column_names) == PART_COLUMNS and t.num_rows == 10
        rows += t.to_pylist()
    drives = generate(N, SEED)
    assert [r["drive"] for r in rows] == [d.id for d in drives]  # every drive once, in order
    # the nearest medoid by the fleet's distance, recomputed here
    medoids = [drives[int(m[-4:])] for m in run.summary["medoids"]]
    omega = preset_grid(TINY.points)
    D = cross_distance(drive_frd(drives, omega), drive_frd(medoids, omega), band_hz=BAND_HZ)
    assert [r["cluster"] for r in rows] == np.argmin(D, axis=1).tolist()
    np.testing.assert_allclose([r["distance"] for r in rows], D.min(axis=1), rtol=1e-12)
    for r, d in list(zip(rows, drives))[::7]:  # the cluster's controller, checked on its own
        Kc = load_controller(out / r["controller"])
        assert r["controller"] == f"designs/clusters-{K}/{r['cluster']}/controller.json"
        assert r["stable_dsa"] == (pole_radius(Kc, d) < 1)
        assert r["stable_vcm_only"] == (pole_radius(Kc, d, vcm_only=True) < 1)
    summary = json.loads((out / "summary.json").read_text())
    assert summary == again.summary | {"costs": summary["costs"]} and summary["drives"] == N
    assert summary["cluster_sizes"] == np.bincount([r["cluster"] for r in rows], minlength=K).tolist()
    served = [r["stable_dsa"] and r["stable_vcm_only"] for r in rows]
    assert summary["served"] == sum(served)
    scores = [r["three_sigma_pct"] for r in rows if r["three_sigma_pct"] is not None]
    assert summary["scored"] == len(scores) and summary["mean_three_sigma_pct"] == pytest.approx(np.mean(scores))
    assert summary["status"] == ("passed" if all(served) and all(d["status"] == "verified" for d in summary["designs"])
                                 else "failed")
    assert len(summary["costs"]["batch_task_s"]) == 3 and all(t > 0 for t in summary["costs"]["batch_task_s"])
