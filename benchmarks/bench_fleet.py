"""The benchmark fleet at scale, measured on this machine, and a paper estimate for larger fleets.

    python benchmarks/bench_fleet.py [--drives 200] [--seed 1] [--clusters 1,2,4,8] [--scale-drives 24]
                                     [--out /tmp/bench_fleet] [--parts 1,2,3] [--keep]
                                     [--batched N [--batch 100] [--batched-clusters 4] [--sample 40] [--samples 3]]

1. Per-task cost and memory: one per-drive design (fleet preset), one 9-member cluster design, one score,
   each in a fresh process (wall time, peak resident memory; the import alone for reference), and the
   scheduler's cost per task (memory and time for 20,000 trivial tasks held at once).
2. Throughput with 1 and 2 workers: the per-drive strategy on ``--scale-drives`` drives, a fresh local
   cluster each (the task phase, worker start-up included), drives per minute and the ratio.
3. The fleet: ``--drives`` drives, strategies ``clusters-K`` for each K and per-drive, a local cluster of
   2 workers: wall time, drives per minute, and per strategy mean / p95 / worst 3 sigma(y_c) (the README's
   population table).
4. On paper, from the measured costs: 10,000 and 1,000,000 drives.
5. ``--batched N``: the batched path (:mod:`frdsynth.fleet.batched`) end to end on N drives, one clustering
   strategy from CLARA samples, batches of ``--batch`` drives, 2 workers: wall time, each task's own time,
   the cost per drive in the batches; then the paper estimates of the batched path from those costs.

Nothing here is a test; the numbers depend on the machine and on what else runs on it.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ONE_TASK = r"""
import json, resource, sys, tempfile, time
t0 = time.perf_counter()
from frdsynth.hdd.population import generate
from frdsynth.fleet.tasks import FLEET_PRESET, hdd_design, hdd_score
kind = sys.argv[1]
t_import = time.perf_counter() - t0
rss_import = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
pop = generate(9, 12345)
n = 9 if kind == "cluster" else 1
inp = {"strategy": "bench", "cluster": 0, "out": "d", "design_members": [d.to_dict() for d in pop[:n]],
       "members": [d.to_dict() for d in pop[:n]], "settings": FLEET_PRESET.as_dict()}
root = tempfile.mkdtemp()
t1 = time.perf_counter()
design = hdd_design(root, inp)
t_design = time.perf_counter() - t1
t2 = time.perf_counter()
hdd_score(root, {"unit": pop[0].id, "drive": pop[0].to_dict(), "strategy": "bench", "clusters": 1, "cluster": 0}, design)
t_score = time.perf_counter() - t2
t3 = time.perf_counter()
hdd_score(root, {"unit": pop[1].id, "drive": pop[1].to_dict(), "strategy": "bench", "clusters": 1, "cluster": 0}, design)
t_score2 = time.perf_counter() - t3
print(json.dumps({"import_s": t_import, "import_rss_mb": rss_import, "design_s": t_design, "first_score_s": t_score,
                  "score_s": t_score2, "status": design["status"],
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def task_costs() -> dict:
    out = {}
    for kind in ("drive", "cluster"):
        res = subprocess.run([sys.executable, "-c", ONE_TASK, kind], capture_output=True, text=True, check=True)
        out[kind] = json.loads(res.stdout.strip().splitlines()[-1])
    return out


def _noop(i: int) -> int:
    return i


def scheduler_cost(n: int = 20000) -> dict:
    """Scheduler memory and time per task: ``n`` trivial tasks submitted and held at once."""
    from distributed import Client, LocalCluster, wait

    def rss() -> float:
        import psutil

        return psutil.Process().memory_info().rss / 2**20

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=50) as cluster, Client(cluster) as client:
        before = client.run_on_scheduler(rss)
        t0 = time.perf_counter()
        futs = client.map(_noop, range(n), pure=False)
        wait(futs)
        wall = time.perf_counter() - t0
        after = client.run_on_scheduler(rss)
        del futs
    return {"tasks": n, "wall_s": wall, "ms_per_task": 1e3 * wall / n, "rss_mb_before": before,
            "rss_mb_after": after, "kb_per_task": 1024 * (after - before) / n}


def throughput(n: int, workers: int, out: Path, seed: int) -> dict:
    from frdsynth.fleet.hdd_fleet import hdd_fleet

    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    run = hdd_fleet(out, drives=n, seed=seed, clusters=(), per_drive=True, workers=workers, quiet=True, report=False)
    wall = time.perf_counter() - t0
    return {"workers": workers, "drives": n, "tasks": run.stats.ran, "task_phase_s": run.stats.elapsed_s,
            "wall_s": wall, "drives_per_min": 60 * n / run.stats.elapsed_s}


def fleet(n: int, clusters: tuple[int, ...], out: Path, seed: int, *, keep: bool) -> dict:
    from frdsynth.fleet.hdd_fleet import hdd_fleet

    if not keep:
        shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    run = hdd_fleet(out, drives=n, seed=seed, clusters=clusters, per_drive=True, workers=2, quiet=False,
                    say=print)
    wall = time.perf_counter() - t0
    return {"drives": n, "wall_s": wall, "task_phase_s": run.stats.elapsed_s, "tasks": run.stats.ran,
            "drives_per_min": 60 * n / wall, "summary": run.summary}


def paper(costs: dict, sched: dict, one_worker: dict, n_strategies: int) -> list[str]:
    """10,000 and 1,000,000 drives from the measured costs (one worker = one core): a drive of the per-drive
    strategy costs what one worker took per drive in part 2 (a design and a score, warm process); each
    clustered strategy adds a score per drive (part 1, warm); cluster designs are few and left out."""
    d, c = costs["drive"], costs["cluster"]
    per_drive_cpu = one_worker["task_phase_s"] / one_worker["drives"]
    cluster_score_cpu = d["score_s"] * (n_strategies - 1)
    mem = max(d["peak_rss_mb"], c["peak_rss_mb"])
    lines = [f"measured: a per-drive design + score {per_drive_cpu:.2f} s on one worker (fresh process: design "
             f"{d['design_s']:.2f} s, score {d['score_s']:.2f} s), 9-member cluster design {c['design_s']:.2f} s; "
             f"worker peak RSS {mem:.0f} MB ({d['import_rss_mb']:.0f} MB of it the imports); scheduler "
             f"{sched['kb_per_task']:.1f} KB and {sched['ms_per_task']:.2f} ms per task"]
    for n in (10_000, 1_000_000):
        cpu_h = n * (per_drive_cpu + cluster_score_cpu) / 3600
        tasks = n * (1 + n_strategies)
        lines.append(
            f"{n:>9,} drives, {n_strategies} strategies (one per-drive): {cpu_h:,.0f} core-hours -> "
            f"{cpu_h:,.0f} single-thread workers for one hour ({cpu_h * mem / 1024:,.0f} GB of worker memory); "
            f"{tasks:,} tasks: the scheduler would hold {tasks * sched['kb_per_task'] / 2**20:,.1f} GB and spend "
            f"{tasks * sched['ms_per_task'] / 3.6e6:,.2f} h of its one thread if submitted at once; results "
            f"{tasks:,} task files (~0.5 KB each), the distance matrix {8 * n * n / 2**30:,.1f} GiB")
    w10k, w1m = (n * (per_drive_cpu + cluster_score_cpu) / 3600 for n in (10_000, 1_000_000))
    lines += [
        f"10,000: ~{w10k:.0f} workers (a few machines) finish in the hour; the scheduler holds the whole graph; "
        "the store stays a shared file system (NFS); the distance matrix (0.75 GiB) and k-medoids fit one client.",
        f"1,000,000: ~{w1m:,.0f} workers for the hour; batch the drives (e.g. 1,000 per task, each batch's rows "
        "written as one Parquet part) so that the scheduler holds thousands, not millions, of tasks, submitted as "
        "a moving window; the result store must move to object storage (S3/GCS: one Parquet part per batch, "
        "atomic by object PUT); the full distance matrix (7 TiB) is out: cluster a sample (e.g. 20,000 drives, "
        "CLARA-style) and assign every drive to its nearest medoid with fleet.distance.cross_distance in the "
        "batches.",
    ]
    return lines


def batched(n: int, k: int, batch: int, sample: int, samples: int, out: Path, seed: int) -> dict:
    from frdsynth.fleet.batched import batched_fleet

    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    run = batched_fleet(out, drives=n, seed=seed, clusters=k, batch=batch, sample_size=sample, samples=samples,
                        workers=2, quiet=False, say=print)
    return {"wall_s": time.perf_counter() - t0, "summary": run.summary}


def paper_batched(b: dict, sched: dict | None, batch_size: int = 1000) -> list[str]:
    """10,000 and 1,000,000 drives on the batched path, from the measured per-drive cost in the batches
    (a drive's assignment, eigenvalues and score on a warm worker) and the cluster designs' costs."""
    s = b["summary"]
    c = s["costs"]
    per_drive = c["per_drive_s"]
    designs = sum(c["design_task_s"])
    kb = (sched or {}).get("kb_per_task", 7.0)
    lines = [f"measured ({s['drives']} drives, {s['strategy']}, batches of {s['batch']}, 2 workers, shared machine): "
             f"{per_drive:.3f} s per drive in the batches, {len(c['design_task_s'])} cluster designs "
             f"{designs:.0f} s in all ({max(c['design_task_s']):.0f} s the longest), sampling {c['sampling_s']:.1f} s, "
             f"wall {b['wall_s']:.0f} s"]
    for n in (10_000, 1_000_000):
        tasks = -(-n // batch_size) + len(c["design_task_s"])
        cpu_h = (n * per_drive + designs) / 3600
        lines.append(f"{n:>9,} drives, one clustering, batches of {batch_size}: {cpu_h:,.1f} core-hours "
                     f"({cpu_h:,.0f} single-thread workers for an hour), {tasks:,} tasks ({tasks * kb / 1024:,.1f} MB "
                     f"in the scheduler), {-(-n // batch_size):,} Parquet parts of {batch_size} rows; the cluster "
                     f"designs, {designs / 3600:.2f} core-hours, run first and bound the wall time from below "
                     f"({max(c['design_task_s']) / 60:.1f} min)")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--clusters", default="1,2,4,8")
    ap.add_argument("--scale-drives", type=int, default=24)
    ap.add_argument("--out", default="/tmp/bench_fleet")
    ap.add_argument("--parts", default="1,2,3", help="Which of parts 1-3 to run (4 runs from what is known).")
    ap.add_argument("--keep", action="store_true",
                    help="Part 3 resumes in its directory (finished tasks of the same inputs are reused).")
    ap.add_argument("--batched", type=int, default=0, help="Part 5: the batched path on this many drives.")
    ap.add_argument("--batch", type=int, default=100, help="Part 5: drives per batch task.")
    ap.add_argument("--batched-clusters", type=int, default=4, help="Part 5: clusters.")
    ap.add_argument("--sample", type=int, default=40, help="Part 5: drives per CLARA sample.")
    ap.add_argument("--samples", type=int, default=3, help="Part 5: CLARA samples.")
    a = ap.parse_args()
    clusters = tuple(int(k) for k in a.clusters.split(","))
    parts = {int(x) for x in a.parts.split(",") if x}
    root = Path(a.out)
    root.mkdir(parents=True, exist_ok=True)
    saved = root / "bench_fleet.json"
    # the parts not run now keep their figures of an earlier run
    results: dict = json.loads(saved.read_text()) if saved.exists() else {}
    if 1 in parts:
        part1(results)
    if 2 in parts:
        part2(results, a.scale_drives, root, a.seed)
    if 3 in parts:
        part3(results, a.drives, a.clusters, clusters, root, a.seed, keep=a.keep)
    if a.batched:
        print(f"5. the batched path: {a.batched} drives, clusters-{a.batched_clusters}, batches of {a.batch}", flush=True)
        results["batched"] = batched(a.batched, a.batched_clusters, a.batch, a.sample, a.samples, root / "batched",
                                     a.seed)
    saved.write_text(json.dumps(results, indent=1, default=str) + "\n")
    if {"tasks", "scheduler", "throughput"} <= set(results):
        print("4. on paper", flush=True)
        for line in paper(results["tasks"], results["scheduler"], results["throughput"][0], len(clusters) + 1):
            print("  " + line)
    if "batched" in results:
        print("4b. on paper, the batched path", flush=True)
        for line in paper_batched(results["batched"], results.get("scheduler")):
            print("  " + line)
    print(f"wrote {saved}")


def part1(results: dict) -> None:
    print("1. per-task cost and memory (fresh processes)", flush=True)
    results["tasks"] = task_costs()
    for k, v in results["tasks"].items():
        print(f"  {k:>7}: design {v['design_s']:.2f} s ({v['status']}), first score {v['first_score_s']:.2f} s, "
              f"next score {v['score_s']:.2f} s, import {v['import_s']:.1f} s / {v['import_rss_mb']:.0f} MB, "
              f"peak RSS {v['peak_rss_mb']:.0f} MB", flush=True)
    results["scheduler"] = scheduler_cost()
    s = results["scheduler"]
    print(f"  scheduler: {s['tasks']} trivial tasks in {s['wall_s']:.1f} s ({s['ms_per_task']:.2f} ms/task), "
          f"{s['kb_per_task']:.1f} KB/task held", flush=True)


def part2(results: dict, n: int, root: Path, seed: int) -> None:
    print(f"2. throughput, per-drive strategy on {n} drives", flush=True)
    results["throughput"] = [throughput(n, w, root / f"scale-{w}", seed + 100) for w in (1, 2)]
    for t in results["throughput"]:
        print(f"  {t['workers']} worker(s): {t['task_phase_s']:.1f} s for {t['tasks']} tasks, "
              f"{t['drives_per_min']:.1f} drives/min", flush=True)
    ratio = results["throughput"][1]["drives_per_min"] / results["throughput"][0]["drives_per_min"]
    results["throughput_ratio"] = ratio
    print(f"  ratio 2/1 workers: {ratio:.2f}", flush=True)


def _f(x) -> str:
    return "—" if x is None else f"{x:.2f}"


def part3(results: dict, n: int, text: str, clusters: tuple[int, ...], root: Path, seed: int, *, keep: bool) -> None:
    print(f"3. the fleet: {n} drives, clusters {text} and per-drive, 2 workers", flush=True)
    results["fleet"] = f = fleet(n, clusters, root / "fleet", seed, keep=keep)
    print(f"  wall {f['wall_s']:.0f} s, {f['drives_per_min']:.1f} drives/min ({f['tasks']} tasks run)", flush=True)
    print("  | strategy | designs | mean 3σ | p95 3σ | worst 3σ | all stable | design time [s] |")
    for st in f["summary"]["strategies"]:
        print(f"  | {st['name']} | {st['designs']} | {_f(st['mean_three_sigma_pct'])} | "
              f"{_f(st['p95_three_sigma_pct'])} | {_f(st['worst_three_sigma_pct'])} | "
              f"{'yes' if st['all_stable'] else 'NO'} | {st['design_time_s']:.0f} |")


if __name__ == "__main__":
    main()
