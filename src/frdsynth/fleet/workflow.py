"""The fleet workflow shared by the benchmark fleet and measured fleets: units and their distances ->
clusterings -> design and score tasks on Dask -> result tables, summary and report.

The distance matrix and the clusterings are computed once on the client, seeded (the same seed gives
the same clusters), and written to ``DIR/clusters.json``. Per strategy ``clusters-K`` the units are
clustered into K groups by k-medoids (:func:`frdsynth.fleet.cluster.cluster`); each group's controller is
designed on at most ``max_members`` of its members (:func:`frdsynth.fleet.cluster.design_members`: the
medoid and the members that span the group) and verified on all of them. The per-unit strategy designs
one controller per unit; a check strategy designs nothing and scores a given controller. Every unit is then
scored with its strategy's controller. A stored design that is not verified is run again when asked
(:func:`retry_failed`); the summary names every failure and every unit not served (:mod:`.results`).

Directory (every file written atomically; a rerun of the same command resumes)::

    DIR/fleet.json                       what this fleet is: kind, units, settings, fingerprints
    DIR/clusters.json                    the clusterings, design members, 2-D embedding of the distances
    DIR/designs/<strategy>/<group>/      controller.json (or controller.unverified.json) + metrics.json
    DIR/tasks/...                        one result file per finished task (:mod:`.store`)
    DIR/results.csv, results.parquet     one row per unit and strategy (:mod:`.results`)
    DIR/summary.json, report.html

A directory holding another fleet (other units) is refused; the same units with other settings reuse
the tasks whose inputs did not change, and the outputs of the earlier settings are renamed ``*.stale``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import ValidationError
from ..io.files import atomic_write_text
from ..io.jsonutil import json_safe
from . import results as R
from .runner import RunStats, Task, run_tasks, stored
from .store import fingerprint

MANIFEST = "fleet.json"
CLUSTERS = "clusters.json"
FORMAT = "frdsynth.fleet/1"
CLUSTERS_FORMAT = "frdsynth.fleet.clusters/1"
MAX_MEMBERS = 9
OUTPUTS = (R.RESULTS_CSV, R.RESULTS_PARQUET, R.SUMMARY, R.REPORT)


@dataclass(frozen=True)
class Unit:
    """A unit of the fleet: ``id`` (a file-name-safe name), ``payload``: what a task needs to rebuild its
    plant (a drive dictionary; a measured unit's file, plant index and content hash), JSON-ready."""

    id: str
    payload: dict


@dataclass(frozen=True)
class Plan:
    """What to run. ``kind``: ``"hdd"`` or ``"measured"``; ``D``: the (units, units) distances;
    ``clusters``: the K of each clustering strategy; ``per_unit``: the per-unit strategy's name
    (``"per-drive"``, ``"per-unit"``) or None; ``design_fn``/``score_fn``: task functions
    (:mod:`.tasks`); ``design_inputs``/``score_inputs``: JSON-ready inputs common to all their tasks;
    ``unit_key``: the key under which a unit's payload goes into its score task's inputs;
    ``describe``: settings for ``fleet.json`` (the distance, the preset, ...); ``checks``: the check
    strategies, given controllers scored on every unit without a design, as (name, controller file
    relative to the fleet directory, its sha256), with ``check_fn`` their score function."""

    kind: str
    units: list[Unit]
    D: np.ndarray
    clusters: tuple[int, ...]
    per_unit: str | None
    seed: int
    design_fn: Callable
    score_fn: Callable
    design_inputs: dict
    score_inputs: dict
    unit_key: str
    describe: dict = field(default_factory=dict)
    max_members: int = MAX_MEMBERS
    checks: tuple[tuple[str, str, str], ...] = ()
    check_fn: Callable | None = None


@dataclass(frozen=True)
class FleetRun:
    """A finished run: ``summary`` (the ``summary.json`` content), ``rows`` (``results.csv``), ``stats``
    (tasks skipped and run, wall time), ``report`` (path of report.html)."""

    summary: dict
    rows: list[dict]
    stats: RunStats
    report: Path


def parse_clusters(text: str) -> tuple[int, ...]:
    """``"1,4,16"`` -> (1, 4, 16): positive integers, each once, in increasing order."""
    out = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            k = int(part)
        except ValueError:
            raise ValidationError(f"--clusters: cannot read {part!r} (use e.g. 1,4,16)") from None
        if k < 1:
            raise ValidationError(f"--clusters: the number of clusters must be positive (got {k})")
        out.append(k)
    return tuple(sorted(set(out)))


def check_strategies(n_units: int, clusters: tuple[int, ...], per_unit: bool, what: str = "units",
                     checks: int = 0) -> None:
    """Refuse an empty plan or more clusters than units (one line, before any work)."""
    if not clusters and not per_unit and not checks:
        raise ValidationError("nothing to do: give --clusters K,... and/or the per-unit strategy")
    too_many = [k for k in clusters if k > n_units]
    if too_many:
        raise ValidationError(f"--clusters {too_many[0]} is more than the {n_units} {what}")


def _write_json(path: Path, doc) -> None:
    atomic_write_text(path, json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n")


def cluster_units(plan: Plan) -> list[dict]:
    """Per clustering strategy: its ``name``, ``clusters`` (K), ``labels``, ``medoids``, ``sizes``,
    ``loss`` and ``groups`` (per cluster: ``medoid``, ``members``, ``design_members``, unit indices), as
    written to ``clusters.json``. Deterministic: the same plan (seed) gives the same clusters."""
    from .cluster import cluster, design_members

    out = []
    for k in plan.clusters:
        c = cluster(plan.D, k, plan.seed)
        labels = np.asarray(c.labels, dtype=int)
        groups = []
        for g in range(k):
            members = [int(i) for i in np.flatnonzero(labels == g)]
            chosen = [int(i) for i in design_members(plan.D, c, g, max_members=plan.max_members)]
            groups.append({"cluster": g, "medoid": int(np.asarray(c.medoids)[g]), "members": members,
                           "design_members": chosen})
        out.append({"name": f"clusters-{k}", "clusters": k, "labels": labels.tolist(),
                    "medoids": [int(m) for m in np.asarray(c.medoids)], "sizes": [int(s) for s in np.asarray(c.sizes)],
                    "loss": float(c.loss), "groups": groups})
    return out


def _fingerprints(plan: Plan) -> tuple[str, str]:
    """(the units', the whole run's) fingerprints."""
    units_fp = fingerprint({"kind": plan.kind, "units": [[u.id, u.payload] for u in plan.units]})
    run_fp = fingerprint({"units": units_fp, "seed": plan.seed, "clusters": plan.clusters, "per_unit": plan.per_unit,
                          "design": plan.design_inputs, "score": plan.score_inputs, "max": plan.max_members,
                          "checks": [list(c) for c in plan.checks]})
    return units_fp, run_fp


def check_dir(out, plan: Plan) -> dict | None:
    """Refuse (one line) a directory that holds another fleet (other kind or units); return its manifest
    (None for a new directory)."""
    out = Path(out)
    path = out / MANIFEST
    if not path.exists():
        return None
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        old = None
    if not isinstance(old, dict) or old.get("format") != FORMAT:
        raise ValidationError(f"--out {out}: {path} is not a frdsynth fleet manifest; use a new directory")
    if old.get("kind") != plan.kind or old.get("units_fingerprint") != _fingerprints(plan)[0]:
        raise ValidationError(f"--out {out} holds another fleet ({old.get('kind')}, {old.get('units')} units); "
                              "use a new directory")
    return old


def _prepare_dir(out: Path, plan: Plan, say) -> None:
    """Refuse a directory of another fleet; set aside the outputs of other settings; write fleet.json."""
    units_fp, run_fp = _fingerprints(plan)
    old = check_dir(out, plan)
    if old is not None and old.get("run_fingerprint") != run_fp:
        for name in OUTPUTS:
            if (out / name).exists():
                (out / name).replace(out / f"{name}.stale")
                say(f"note: {out / name} is from a run with other settings: renamed to {name}.stale")
    _write_json(out / MANIFEST, {
        "format": FORMAT, "kind": plan.kind, "units": len(plan.units), "unit_ids": [u.id for u in plan.units],
        "seed": plan.seed, "clusters": list(plan.clusters), "per_unit": plan.per_unit,
        "checks": [{"name": n, "controller": c, "sha256": h} for n, c, h in plan.checks],
        # measured units: where each unit's data are (a drive's are its file in DIR/drives)
        **({"unit_data": [u.payload for u in plan.units]} if plan.kind == "measured" else {}),
        "max_members": plan.max_members, "settings": plan.describe, "units_fingerprint": units_fp,
        "run_fingerprint": run_fp})


Strategy = tuple[str, str, int | None, list[str], list[str]]  # name, kind, K, design keys, score keys


def _tasks(plan: Plan, clusterings: list[dict]) -> tuple[list[Task], list[Strategy]]:
    """Design tasks, then score tasks; and per strategy (name, kind, K, design keys, score keys)."""
    units = plan.units
    designs: list[Task] = []
    scores: list[Task] = []
    strategies: list[Strategy] = []
    dname = plan.design_fn.__name__
    sname = plan.score_fn.__name__

    def add_design(strategy: str, group, members: list[int], chosen: list[int]) -> Task:
        inputs = {"strategy": strategy, "cluster": group, "out": f"designs/{strategy}/{group}",
                  "design_members": [units[i].payload for i in chosen],
                  "members": [units[i].payload for i in members], **plan.design_inputs}
        t = Task(f"design/{strategy}/{group}", fingerprint({"fn": dname, "inputs": inputs}), plan.design_fn, inputs)
        designs.append(t)
        return t

    def add_score(strategy: str, k, group, i: int, design: Task | None, extra: dict | None = None) -> Task:
        inputs = {"unit": units[i].id, plan.unit_key: units[i].payload, "strategy": strategy, "clusters": k,
                  "cluster": group, **plan.score_inputs, **(extra or {})}
        if design is None:  # a check strategy: the given controller, no design
            t = Task(f"score/{strategy}/{units[i].id}", fingerprint({"fn": plan.check_fn.__name__, "inputs": inputs}),
                     plan.check_fn, inputs)
        else:
            t = Task(f"score/{strategy}/{units[i].id}",
                     fingerprint({"fn": sname, "inputs": inputs, "design": design.fingerprint}), plan.score_fn,
                     inputs, (design.key,))
        scores.append(t)
        return t

    for c in clusterings:
        dts = [add_design(c["name"], g["cluster"], g["members"], g["design_members"]) for g in c["groups"]]
        sts = [add_score(c["name"], c["clusters"], lab, i, dts[lab]) for i, lab in enumerate(c["labels"])]
        strategies.append((c["name"], "clusters", c["clusters"], [t.key for t in dts], [t.key for t in sts]))
    if plan.per_unit:
        dts = [add_design(plan.per_unit, u.id, [i], [i]) for i, u in enumerate(units)]
        sts = [add_score(plan.per_unit, None, None, i, dts[i]) for i in range(len(units))]
        strategies.append((plan.per_unit, "per-unit", None, [t.key for t in dts], [t.key for t in sts]))
    for name, controller, digest in plan.checks:
        sts = [add_score(name, None, None, i, None, {"controller": controller, "controller_sha256": digest})
               for i in range(len(units))]
        strategies.append((name, "check", None, [], [t.key for t in sts]))
    return designs + scores, strategies


def retry_failed(tasks: list[Task], done: dict, policy: bool | None) -> list[str]:
    """Drop from ``done`` (stored results) the design tasks to run again and every task that depends on
    one; return the design keys. ``policy``: True, every stored design that is not verified (failed,
    unverified, not computed); None (the default), those that could not be computed because the solver
    failed (an iteration limit may not recur); False, none. A design whose inputs changed is not in
    ``done`` at all: it runs again anyway."""
    if policy is False:
        return []
    again: set[str] = set()
    designs = []
    for t in tasks:  # dependencies come first
        r = done.get(t.key)
        if t.key.startswith("design/") and r is not None and r.get("status") != "verified":
            if policy or r.get("error") == "SolverError":
                again.add(t.key)
                designs.append(t.key)
        elif any(d in again for d in t.deps):
            again.add(t.key)
    for key in again:
        done.pop(key, None)
    return designs


def run_fleet(out, plan: Plan, *, scheduler: str | None = None, workers: int | None = None, quiet: bool = False,
              say: Callable[[str], None] | None = None, client=None, report: bool = True,
              retry: bool | None = None) -> FleetRun:
    """Cluster, design, verify and score the fleet of ``plan`` into the directory ``out``.

    Parameters
    ----------
    scheduler : an existing Dask scheduler's address (``tcp://host:8786``); default a local cluster of
        ``workers`` processes (default one per core). ``client``: an existing ``distributed.Client``
        instead of either (tests); ``summary.json`` then names its scheduler's address.
    quiet : no progress bar.
    say : progress and result lines (e.g. the CLI's ``say``).
    retry : run again the stored designs that are not verified (:func:`retry_failed`): True all of them,
        None (default) those the solver failed on, False none.
    """
    say = say or (lambda _line: None)
    out = Path(out)
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    _prepare_dir(out, plan, say)
    clusterings = cluster_units(plan)
    from .cluster import embedding_2d

    _write_json(out / CLUSTERS, {"format": CLUSTERS_FORMAT, "units": [u.id for u in plan.units], "seed": plan.seed,
                                 "distance": plan.describe.get("distance"),
                                 "embedding": np.asarray(embedding_2d(plan.D), dtype=float).tolist(),
                                 "strategies": clusterings})
    for c in clusterings:
        say(f"{c['name']}: cluster sizes {', '.join(str(s) for s in c['sizes'])} (k-medoids loss {c['loss']:.4g})")
    tasks, strategies = _tasks(plan, clusterings)
    n_designs = sum(len(s[3]) for s in strategies)
    say(f"fleet: {len(plan.units)} units, strategies {', '.join(s[0] for s in strategies)}: {n_designs} designs "
        f"and {len(tasks) - n_designs} scores")
    done = stored(out, tasks)
    again = retry_failed(tasks, done, retry)
    if again:
        names = ", ".join(k.removeprefix("design/") for k in again)
        say(f"note: running again {len(again)} design(s) that failed earlier: {names}")
    stats, address = run_tasks(out, tasks, done=done, scheduler=scheduler, workers=workers, client=client,
                               quiet=quiet, say=say)
    if stats.skipped:
        say(f"note: resumed: skipped {stats.skipped} of {len(tasks)} tasks finished earlier, ran {stats.ran}")
    rows = []
    entries = []
    for name, kind, k, dkeys, skeys in strategies:
        srows = [_with_reason(stats.results[key], kind, dkeys, i, stats.results) for i, key in enumerate(skeys)]
        rows.extend(srows)
        entries.append(R.strategy_summary(name, kind, k, srows, {key: stats.results[key] for key in dkeys}))
    R.write_results(out, rows)
    summary = R.write_summary(out, drives=len(plan.units), scheduler=address, strategies=entries)
    path = out / R.REPORT
    if report:
        from ..report.fleet import render_fleet_report

        path = render_fleet_report(out)
    _closing(out, summary, stats, time.perf_counter() - t0, say, report)
    return FleetRun(summary, rows, stats, path)


def _with_reason(row: dict, kind: str, dkeys: list[str], i: int, results: dict) -> dict:
    """The score ``row`` (of unit ``i`` in its strategy) with its ``reason`` (:func:`.results.row_reason`) from
    its design's result: a clustering's design of the row's cluster, the per-unit strategy's i-th, none for
    a check strategy."""
    design = None
    if kind == "clusters":
        design = results[dkeys[row["cluster"]]]
    elif kind == "per-unit":
        design = results[dkeys[i]]
    if design is not None:
        design = R.unit_design(design, row["drive"])  # a split group: the part holding the unit
    return {**row, "reason": R.row_reason(row, design) or None}  # served: empty


def _fmt(x, spec: str = ".2f") -> str:
    return "—" if x is None else format(x, spec)


def _closing(out: Path, summary: dict, stats: RunStats, wall_s: float, say, report: bool) -> None:
    say("")
    say(f"{'strategy':<14} {'designs':>7} {'verified':>8} {'mean 3σ':>8} {'p95 3σ':>8} {'worst 3σ':>9} {'stable':>6} "
        f"{'design s':>9}")
    for s in summary["strategies"]:
        verified = f"{s['designs'] - len(s['failures'])}/{s['designs']}" if s["designs"] else "—"
        say(f"{s['name']:<14} {s['designs']:>7} {verified:>8} {_fmt(s['mean_three_sigma_pct']):>8} "
            f"{_fmt(s['p95_three_sigma_pct']):>8} {_fmt(s['worst_three_sigma_pct']):>9} "
            f"{'all' if s['all_stable'] else 'NO':>6} {s['design_time_s']:>9.1f}")
    for line in failure_lines(summary):
        say(line)
    say(f"{summary['drives']} units in {wall_s:.1f} s ({stats.ran} tasks run, {stats.skipped} skipped)")
    for name in (R.RESULTS_CSV, R.RESULTS_PARQUET, R.SUMMARY) + ((R.REPORT,) if report else ()):
        say(f"wrote {out / name}")


def failure_lines(summary: dict, *, shown: int = 10) -> list[str]:
    """One line per design that is not verified (its reason) and per strategy with units not served."""
    lines = []
    for s in summary["strategies"]:
        for f in s["failures"]:
            lines.append(f"{s['name']} design {f['design'].split('/', 1)[-1]}: {f['status']}: {f['reason']}")
        bad = s["unserved"]
        if bad:
            more = f" and {len(bad) - shown} more" if len(bad) > shown else ""
            lines.append(f"{s['name']}: {len(bad)} of {summary['drives']} unit(s) not served (design not verified, "
                         f"unstable, or the table diverges): {', '.join(bad[:shown])}{more}")
    return lines
