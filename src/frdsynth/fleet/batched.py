"""The batched path of the benchmark fleet, for populations far beyond what per-drive tasks and a full
distance matrix allow (10^6 drives: 6 million tasks, a 7 TiB matrix): one clustering strategy, the drives
in batches, the clusters from samples.

1. **Clusters from samples** (CLARA, Kaufman & Rousseeuw): ``samples`` seeded random samples of
   ``sample_size`` drives; k-medoids on each sample's distance matrix (:func:`.cluster.cluster`, the
   fleet's chordal distance on the preset's grid and band); the medoids kept are those with the least
   total distance to their nearest medoid over the union of the samples.
2. **One design per cluster**, as the fleet designs a cluster (:func:`.tasks.hdd_design`): on at most
   ``max_members`` of the best sample's members of the cluster (medoid first, then the farthest), grown
   while other sample members fail a check, verified on every sample member (H-infinity bounds on the model
   grid, eigenvalues with both actuators and with the PZT failed).
3. **Batches** of ``batch`` consecutive drives, one task each (:func:`hdd_batch`): the task's input is an
   index range, and the worker regenerates its drives (drive k depends on (seed, k) only); each drive goes
   to its nearest medoid (:func:`.distance.cross_distance`) and is checked with that cluster's controller
   (:func:`.check.check_drive`: eigenvalues both ways, the benchmark score); the rows are written as one
   Parquet part, ``DIR/parts/part-NNNNN.parquet``, atomically. The batches are submitted as a moving
   window, so the scheduler holds a window of tasks, not all of them.
4. **Summary** from the parts: ``DIR/summary.json``.

Every task's result is stored (:mod:`.store`): a rerun resumes, a lost worker loses nothing. The H-infinity
bounds are verified on the sample members only; every drive's stability and score are checked.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import ValidationError
from ..io.files import atomic_write_bytes
from ..io.jsonutil import write_json
from .results import parquet_bytes
from .runner import RunStats, Task, run_tasks
from .store import TaskStore, fingerprint
from .tasks import FLEET_PRESET, HddFleetPreset, hdd_design

PARTS = "parts"
SUMMARY = "summary.json"
PART_COLUMNS = ("drive", "cluster", "distance", "controller", "three_sigma_pct", "max_abs_ycp_nm", "stable_dsa",
                "stable_vcm_only")
_PART_TYPES = {"cluster": "int", "distance": "float", "three_sigma_pct": "float", "max_abs_ycp_nm": "float",
               "stable_dsa": "bool", "stable_vcm_only": "bool"}
DEFAULT_BATCH = 1000
DEFAULT_SAMPLE = 200
DEFAULT_SAMPLES = 3
DEFAULT_WINDOW = 64  # batches in flight: a few per worker of a large cluster, and a small graph for the scheduler
_SAMPLE_STREAM = 0x5A3B1E  # the samples' random stream, apart from the drives' (seed, k) streams


@dataclass(frozen=True)
class Sampling:
    """The clusters from samples: ``medoids`` (drive indices, one per cluster, increasing), ``members`` (per
    cluster, the best sample's drive indices nearest to its medoid), ``design_members`` (per cluster, the
    members a design starts from) and ``loss`` (per sample, its medoids' total distance over the union of
    the samples; the best is kept)."""

    medoids: list[int]
    members: list[list[int]]
    design_members: list[list[int]]
    loss: list[float]


def sample_clusters(*, drives: int, seed: int, k: int, sample_size: int, samples: int, omega: np.ndarray,
                    band_hz, max_members: int) -> Sampling:
    """CLARA-style clusters of the population (module docstring, step 1)."""
    from .cluster import cluster, design_members
    from .distance import distance_matrix
    from ..hdd.population import drive_frd, generate_drive

    rng = np.random.default_rng([seed, _SAMPLE_STREAM])
    size = min(sample_size, drives)
    draws = [np.sort(rng.choice(drives, size=size, replace=False)) for _ in range(samples)]
    union = np.unique(np.concatenate(draws))
    pos = {int(u): i for i, u in enumerate(union)}
    D = distance_matrix(drive_frd([generate_drive(int(u), seed) for u in union], omega), band_hz=band_hz)
    fits = []
    for s in draws:
        idx = np.array([pos[int(u)] for u in s])
        c = cluster(D[np.ix_(idx, idx)], k, seed)
        med = idx[np.asarray(c.medoids)]
        fits.append((float(D[:, med].min(axis=1).sum()), idx, c))
    best = int(np.argmin([f[0] for f in fits]))
    _, idx, c = fits[best]
    Ds = D[np.ix_(idx, idx)]
    members = [[int(union[idx[i]]) for i in c.members(g)] for g in range(c.k)]
    chosen = [[int(union[idx[i]]) for i in design_members(Ds, c, g, max_members=max_members)] for g in range(c.k)]
    return Sampling([int(union[idx[m]]) for m in c.medoids], members, chosen, [f[0] for f in fits])


def hdd_batch(root, inputs: dict, *designs: dict) -> dict:
    """One batch (module docstring, step 3): drives ``start`` .. ``stop - 1`` of population ``seed``, each to
    its nearest of the ``medoids`` (drive indices) on the preset's grid (``settings``) over ``band_hz``, and
    checked with its cluster's controller (``designs``: the cluster design tasks' results, in cluster order;
    a cluster whose design is not verified serves none of its drives: stable false, no score). Writes the
    part ``root/<part>`` and returns its counts."""
    from ..hdd.presets import preset_grid
    from ..io.controller_json import load_controller
    from .check import check_drive
    from .distance import cross_distance
    from ..hdd.population import drive_frd, generate_drive

    seed = inputs["seed"]
    drives = [generate_drive(k, seed) for k in range(inputs["start"], inputs["stop"])]
    omega = preset_grid(inputs["settings"]["points"])
    medoids = [generate_drive(k, seed) for k in inputs["medoids"]]
    D = cross_distance(drive_frd(drives, omega), drive_frd(medoids, omega), band_hz=inputs["band_hz"])
    labels = np.argmin(D, axis=1)
    controllers = [load_controller(Path(root) / d["controller"]) if d["status"] == "verified" else None
                   for d in designs]
    rows = []
    for drive, g, dist in zip(drives, labels, D[np.arange(len(drives)), labels]):
        K = controllers[g]
        row = {"drive": drive.id, "cluster": int(g), "distance": float(dist), "controller": designs[g]["controller"],
               "three_sigma_pct": None, "max_abs_ycp_nm": None, "stable_dsa": False, "stable_vcm_only": False}
        if K is not None:
            row.update({k: v for k, v in check_drive(K, drive).row().items() if k in PART_COLUMNS})
        rows.append(row)
    atomic_write_bytes(Path(root) / inputs["part"], parquet_bytes(rows, PART_COLUMNS, _PART_TYPES))
    served = [r["stable_dsa"] and r["stable_vcm_only"] for r in rows]
    return {"part": inputs["part"], "drives": len(rows), "served": int(sum(served)),
            "sizes": np.bincount(labels, minlength=len(designs)).tolist()}


@dataclass(frozen=True)
class BatchedRun:
    """A finished batched run: ``summary`` (``summary.json``), the runner's ``stats``, the sampling."""

    summary: dict
    stats: RunStats
    sampling: Sampling


def batched_fleet(out, *, drives: int, seed: int, clusters: int, batch: int = DEFAULT_BATCH,
                  sample_size: int = DEFAULT_SAMPLE, samples: int = DEFAULT_SAMPLES,
                  preset: HddFleetPreset = FLEET_PRESET, max_members: int = 9, window: int | None = DEFAULT_WINDOW,
                  scheduler: str | None = None, workers: int | None = None, client=None, quiet: bool = False,
                  say: Callable[[str], None] | None = None) -> BatchedRun:
    """The batched path (module docstring) for ``drives`` drives of population ``seed`` and ``clusters``
    clusters, into the directory ``out``.

    Parameters
    ----------
    batch : drives per batch task (one Parquet part each).
    sample_size, samples : the CLARA samples (drives each, how many).
    preset, max_members : the cluster designs' settings (:class:`.tasks.HddFleetPreset`), and how many sample
        members a design starts from.
    window : batches submitted and not finished at a time (None: all at once).
    scheduler, workers, client, quiet, say : as :func:`.workflow.run_fleet`.
    """
    from ..hdd.presets import preset_grid
    from .hdd_fleet import BAND_HZ
    from ..hdd.population import generate_drive

    say = say or (lambda _line: None)
    for name, v, low in (("drives", drives, 1), ("clusters", clusters, 1), ("batch", batch, 1),
                         ("sample_size", sample_size, 1), ("samples", samples, 1), ("seed", seed, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
            raise ValidationError(f"{name} must be an integer >= {low} (got {v!r})")
    if clusters > min(sample_size, drives):
        raise ValidationError(f"{clusters} clusters need samples of at least {clusters} drives")
    t0 = time.perf_counter()
    out = Path(out)
    omega = preset_grid(preset.points)
    sampling = sample_clusters(drives=drives, seed=seed, k=clusters, sample_size=sample_size, samples=samples,
                               omega=omega, band_hz=BAND_HZ, max_members=max_members)
    t_sample = time.perf_counter() - t0
    strategy = f"clusters-{clusters}"
    say(f"batched: {drives} drives of seed {seed}, {strategy} from {samples} sample(s) of {min(sample_size, drives)} "
        f"(sizes {', '.join(str(len(m)) for m in sampling.members)}), {-(-drives // batch)} batch(es) of {batch}")

    def payload(k: int) -> dict:
        return generate_drive(k, seed).to_dict()

    designs = []
    for g, (members, chosen) in enumerate(zip(sampling.members, sampling.design_members)):
        inputs = {"strategy": strategy, "cluster": g, "out": f"designs/{strategy}/{g}",
                  "design_members": [payload(k) for k in chosen], "members": [payload(k) for k in members],
                  "settings": preset.as_dict(),
                  # (no split: the batches send each drive to a cluster's medoid, so a cluster is served by one
                  # controller or reported; the drives it does not serve are fleet assign's)
                  "split": False}
        designs.append(Task(f"design/{strategy}/{g}", fingerprint({"fn": hdd_design.__name__, "inputs": inputs}),
                            hdd_design, inputs))
    deps = tuple(t.key for t in designs)
    common = {"seed": seed, "medoids": sampling.medoids, "settings": preset.as_dict(), "band_hz": list(BAND_HZ)}
    batches = []
    for i, start in enumerate(range(0, drives, batch)):
        inputs = {"start": start, "stop": min(start + batch, drives), "part": f"{PARTS}/part-{i:05d}.parquet", **common}
        batches.append(Task(f"batch/part-{i:05d}", fingerprint({"fn": hdd_batch.__name__, "inputs": inputs,
                                                                "designs": [t.fingerprint for t in designs]}),
                            hdd_batch, inputs, deps))
    tasks = designs + batches
    stats, address = run_tasks(out, tasks, scheduler=scheduler, workers=workers, client=client, quiet=quiet, say=say,
                               desc="batched fleet", window=None if window is None else len(designs) + window)
    if stats.skipped:
        say(f"note: resumed: skipped {stats.skipped} of {len(tasks)} tasks finished earlier, ran {stats.ran}")
    summary = _summary(out, tasks, designs, batches, stats, sampling, drives=drives, seed=seed, batch=batch,
                       sample_size=min(sample_size, drives), address=address,
                       times={"sampling_s": t_sample, "wall_s": time.perf_counter() - t0})
    write_json(out / SUMMARY, summary)
    _closing(out, summary, say)
    return BatchedRun(summary, stats, sampling)


def _summary(out: Path, tasks, designs, batches, stats: RunStats, sampling: Sampling, *, drives, seed, batch,
             sample_size, address, times) -> dict:
    """``summary.json``: the sampling, the designs, the drives served and their scores (from the parts), and
    the measured costs per task (the tasks' own wall times, from the store)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    store = TaskStore(out)
    cols = ["three_sigma_pct", "stable_dsa", "stable_vcm_only"]
    t = pa.concat_tables([pq.read_table(out / stats.results[b.key]["part"], columns=cols) for b in batches]).to_pydict()
    scores = np.array([s for s in t["three_sigma_pct"] if s is not None], dtype=float)
    served = int(sum(a and b for a, b in zip(t["stable_dsa"], t["stable_vcm_only"])))
    dres = [stats.results[d.key] for d in designs]
    batch_s = [store.elapsed_s(b.key, b.fingerprint) for b in batches]
    design_s = [store.elapsed_s(d.key, d.fingerprint) for d in designs]
    sizes = np.sum([stats.results[b.key]["sizes"] for b in batches], axis=0).tolist()
    ok = all(d["status"] == "verified" for d in dres) and served == drives
    return {
        "drives": drives, "seed": seed, "strategy": f"clusters-{len(designs)}", "batch": batch, "batches": len(batches),
        "sample_size": sample_size, "samples": len(sampling.loss), "sample_loss": sampling.loss,
        "medoids": [f"drive-{m:04d}" for m in sampling.medoids], "cluster_sizes": sizes,
        "designs": [{"cluster": g, "status": d["status"], "reason": d.get("message") or "",
                     "sample_members": len(sampling.members[g]), "design_time_s": d.get("design_time_s")}
                    for g, d in enumerate(dres)],
        "served": served, "fraction_served": served / drives, "scored": int(scores.size),
        "mean_three_sigma_pct": float(scores.mean()) if scores.size else None,
        "p95_three_sigma_pct": float(np.percentile(scores, 95)) if scores.size else None,
        "worst_three_sigma_pct": float(scores.max()) if scores.size == drives else None,
        "status": "passed" if ok else "failed", "scheduler": address,
        "costs": {**times, "design_task_s": design_s, "batch_task_s": batch_s,
                  "per_drive_s": float(np.sum(batch_s) / drives) if all(b is not None for b in batch_s) else None,
                  "tasks_run": stats.ran, "tasks_skipped": stats.skipped},
    }


def _closing(out: Path, s: dict, say) -> None:
    say("")
    for d in s["designs"]:
        say(f"{s['strategy']} design {d['cluster']}: {d['status']}" + (f": {d['reason']}" if d["reason"] else "")
            + f" ({d['sample_members']} sample members)")
    fmt = (lambda x: "—" if x is None else f"{x:.2f}")
    say(f"{s['drives']} drives: {s['served']} served ({100 * s['fraction_served']:.1f} %), 3σ(y_c) mean "
        f"{fmt(s['mean_three_sigma_pct'])}, p95 {fmt(s['p95_three_sigma_pct'])}, worst {fmt(s['worst_three_sigma_pct'])} "
        f"% Tp; {s['costs']['wall_s']:.1f} s wall, {fmt(s['costs']['per_drive_s'])} s per drive in the batches")
    say(f"wrote {out / PARTS} ({s['batches']} parts)")
    say(f"wrote {out / SUMMARY}")
