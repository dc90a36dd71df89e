"""The fleet's result tables: ``results.csv``, ``results.parquet`` and ``summary.json``.

One row per unit and strategy, columns exactly :data:`COLUMNS`:

``drive``            the unit's id (``drive-0007``; a measured unit's name)
``strategy``         ``clusters-K`` (one design per cluster of a K-medoids clustering) or ``per-drive`` /
                     ``per-unit`` (one design per unit)
``clusters``         K, or empty for the per-unit strategy
``cluster``          the unit's cluster (0 .. K-1), or empty for the per-unit strategy
``controller``       the controller file the unit was scored with, relative to the fleet directory
                     (``designs/clusters-4/2/controller.json``); ``controller.unverified.json`` when its
                     design failed or could not be verified; empty when no design could be computed
``three_sigma_pct``  benchmark drives: 3 sigma(y_c) in % of the track pitch, the benchmark's time-domain
                     simulation on the drive's own model; measured units: the objective's 3 sigma in % of
                     the unattenuated disturbances' (:func:`frdsynth.fleet.tasks.objective_pct`); empty
                     when not scored (a design that is not verified, an unstable loop)
``max_abs_ycp_nm``   benchmark drives: max |y_cp| in nm; empty for measured units and when not scored
``stable_dsa``       true when the loop with both actuators is proven stable (closed-loop eigenvalues of
                     the drive's model; measured: the winding number passed), false when it is not (failed,
                     unverified, or the design not verified)
``stable_vcm_only``  the same with the PZT failed (measured: the channel ``vcm`` alone; empty when the data
                     have no such channel beside others)

In the CSV an empty field is a missing value; booleans are ``True``/``False``. The Parquet file has the
same columns, typed (strings, nullable int64, float64, bool).

``summary.json``: ``{"drives": N, "scheduler": ADDRESS or "local", "strategies": [...]}`` with, per
strategy, ``name``, ``clusters`` (null for per-unit designs), ``designs``, ``mean_three_sigma_pct`` and
``p95_three_sigma_pct`` (over the units scored), ``worst_three_sigma_pct`` (null when a unit was not
scored: its worst is unbounded), ``all_stable`` (every unit proven stable, both ways where applicable,
with a verified design) and ``design_time_s`` (the sum of its design tasks' wall times, s).
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from ..io.files import atomic_write_bytes, atomic_write_text
from ..io.jsonutil import write_json

COLUMNS = ("drive", "strategy", "clusters", "cluster", "controller", "three_sigma_pct", "max_abs_ycp_nm",
           "stable_dsa", "stable_vcm_only")
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
SUMMARY = "summary.json"


def _cell(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_results(root, rows: list[dict]) -> None:
    """Write ``root/results.csv`` and ``root/results.parquet`` (atomically) from the rows."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pathlib import Path

    root = Path(root)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_cell(r[c]) for c in COLUMNS])
    atomic_write_text(root / RESULTS_CSV, buf.getvalue())
    types = {"drive": pa.string(), "strategy": pa.string(), "clusters": pa.int64(), "cluster": pa.int64(),
             "controller": pa.string(), "three_sigma_pct": pa.float64(), "max_abs_ycp_nm": pa.float64(),
             "stable_dsa": pa.bool_(), "stable_vcm_only": pa.bool_()}
    table = pa.table({c: pa.array([r[c] for r in rows], type=types[c]) for c in COLUMNS})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(root / RESULTS_PARQUET, sink.getvalue().to_pybytes())


def read_results_csv(path) -> list[dict]:
    """The rows of a ``results.csv`` with typed values (None for empty cells)."""
    def typed(col: str, s: str):
        if s == "":
            return None
        if col in ("clusters", "cluster"):
            return int(s)
        if col in ("three_sigma_pct", "max_abs_ycp_nm"):
            return float(s)
        if col in ("stable_dsa", "stable_vcm_only"):
            return s == "True"
        return s

    with open(path, newline="", encoding="utf-8") as fh:
        return [{c: typed(c, r[c]) for c in COLUMNS} for r in csv.DictReader(fh)]


def strategy_summary(name: str, clusters: int | None, rows: list[dict], designs: list[dict]) -> dict:
    """One entry of ``summary.json``'s ``strategies`` (module docstring): ``rows`` of this strategy,
    ``designs`` its design tasks' results."""
    scores = np.array([r["three_sigma_pct"] for r in rows if r["three_sigma_pct"] is not None], dtype=float)
    every = scores.size == len(rows) and len(rows) > 0
    verified = all(d["status"] == "verified" for d in designs)
    return {
        "name": name, "clusters": clusters, "designs": len(designs),
        "mean_three_sigma_pct": float(scores.mean()) if scores.size else None,
        "p95_three_sigma_pct": float(np.percentile(scores, 95)) if scores.size else None,
        "worst_three_sigma_pct": float(scores.max()) if every else None,
        # a measured unit's vcm-only stability is empty (not applicable) when the data have no vcm channel
        "all_stable": bool(verified and rows and all(r["stable_dsa"] is True for r in rows)
                           and all(r["stable_vcm_only"] is not False for r in rows)),
        "design_time_s": float(sum(d.get("design_time_s") or 0.0 for d in designs)),
    }


def write_summary(root, *, drives: int, scheduler: str, strategies: list[dict]) -> dict:
    """Write ``root/summary.json`` (atomically) and return its content."""
    from pathlib import Path

    doc = {"drives": int(drives), "scheduler": scheduler, "strategies": strategies}
    write_json(Path(root) / SUMMARY, doc)
    return doc
