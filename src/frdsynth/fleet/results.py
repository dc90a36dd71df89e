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
``learning_converges`` a controller with an RRO-learning table: true when the table converges on the drive
                     both with both actuators and with the PZT failed (the spectral radius of the exact
                     per-revolution map of loop state and table below 1), false when it diverges in either
                     mode or a loop is unstable; empty without a table
``learning_radius_dsa``, ``learning_radius_vcm_only`` that spectral radius per mode; empty without a table or
                     when that mode's loop is unstable
``reason``           why the unit is not served, one line (:func:`row_reason`): its design's status and reason
                     (``design unverified: designed on all 40 members, ...``), else what its check found
                     (``not proven stable with the PZT failed (VCM alone)``); empty when it is served

In the CSV an empty field is a missing value; booleans are ``True``/``False``. The Parquet file has the
same columns, typed (strings, nullable int64, float64, bool).

``summary.json``: ``{"drives": N, "scheduler": ADDRESS or "local", "status": S, "strategies": [...]}`` with,
per strategy, ``name``, ``kind`` (``clusters``, ``per-unit`` or ``check``: a given controller, no design),
``clusters`` (null but for clusterings), ``designs`` (controllers designed: a split cluster counts its
parts), ``splits`` (per cluster one controller could not serve and that was split: ``design`` (its key),
``parts`` (``0.0``, ``0.1``, ...) and their ``sizes``), ``mean_three_sigma_pct`` and ``p95_three_sigma_pct``
(over the units scored), ``worst_three_sigma_pct`` (null when a unit was not scored: its worst is
unbounded), ``all_stable`` (every unit proven stable, both ways where applicable, with a verified design),
``learning_converges_fraction`` (the fraction of units on which the table converges; null without tables),
``design_time_s`` (the sum of its design tasks' wall times, s), ``failures`` (per design that is not
verified: ``design`` (its key, ``clusters-4/2``), ``status`` (``failed``, ``unverified`` or ``error``: not
computed) and ``reason``, one line), ``unserved`` (the units not proven stable with their controller or
whose table diverges) and ``status``: ``passed`` (every unit served), ``unverified`` (nothing failed, but a
design could not be verified) or ``failed``. The top-level ``status`` is the worst of the strategies'.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from ..io.files import atomic_write_bytes, atomic_write_text
from ..io.jsonutil import write_json
from ..record import UNVERIFIED_CONTROLLER_FILE

COLUMNS = ("drive", "strategy", "clusters", "cluster", "controller", "three_sigma_pct", "max_abs_ycp_nm",
           "stable_dsa", "stable_vcm_only", "learning_converges", "learning_radius_dsa", "learning_radius_vcm_only",
           "reason")
_TYPES = {"clusters": "int", "cluster": "int", "three_sigma_pct": "float", "max_abs_ycp_nm": "float",
          "stable_dsa": "bool", "stable_vcm_only": "bool", "learning_converges": "bool",
          "learning_radius_dsa": "float", "learning_radius_vcm_only": "float"}  # the rest: strings
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
SUMMARY = "summary.json"
REPORT = "report.html"  # the fleet's report (frdsynth.report.fleet)


def _cell(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def csv_text(rows: list[dict], columns) -> str:
    """The rows as CSV text with a header (empty cells for missing values, booleans True/False)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r[c]) for c in columns])
    return buf.getvalue()


def parquet_bytes(rows: list[dict], columns, types: dict) -> bytes:
    """The rows as a Parquet file: ``types`` maps a column to "int", "float" or "bool" (nullable int64,
    float64, bool); the others are strings."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrow = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_()}
    table = pa.table({c: pa.array([r[c] for r in rows], type=arrow.get(types.get(c), pa.string())) for c in columns})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def read_csv_rows(path, columns, types: dict) -> list[dict]:
    """The rows of a CSV file written by :func:`csv_text`, typed as ``types`` says (None for empty cells)."""
    convert = {"int": int, "float": float, "bool": lambda s: s == "True"}

    def typed(col: str, s: str):
        return None if s == "" else convert.get(types.get(col), str)(s)

    with open(path, newline="", encoding="utf-8") as fh:
        # a column missing from an older file: empty
        return [{c: typed(c, r.get(c) or "") for c in columns} for r in csv.DictReader(fh)]


def write_results(root, rows: list[dict]) -> None:
    """Write ``root/results.csv`` and ``root/results.parquet`` (atomically) from the rows."""
    from pathlib import Path

    root = Path(root)
    atomic_write_text(root / RESULTS_CSV, csv_text(rows, COLUMNS))
    atomic_write_bytes(root / RESULTS_PARQUET, parquet_bytes(rows, COLUMNS, _TYPES))


def read_results_csv(path) -> list[dict]:
    """The rows of a ``results.csv`` with typed values (None for empty cells)."""
    return read_csv_rows(path, COLUMNS, _TYPES)


def served(row: dict) -> bool:
    """A unit is served by its strategy's controller when it is proven stable with it (both ways where
    applicable; a design that is not verified leaves its units unproven) and its table, if any, converges."""
    return (row["stable_dsa"] is True and row["stable_vcm_only"] is not False
            and row.get("learning_converges") is not False)


def split_parts(d: Path, label: str) -> list[tuple[str, Path]]:
    """The parts of a split cluster's design directory ``d`` (``part-<i>``, split again inside:
    :func:`frdsynth.fleet.tasks._split`) that hold a design, as (``<label>.<i>[.<j>...]``, directory), in
    order; empty for a cluster that was not split."""
    out = []
    for sub in sorted(d.glob("part-*"), key=lambda p: int(p.name.removeprefix("part-"))):
        name = f"{label}.{sub.name.removeprefix('part-')}"
        out.extend(split_parts(sub, name) or [(name, sub)])
    return out


def unit_design(design: dict, unit: str) -> dict:
    """The design (task result) that serves ``unit``: the part of a split group holding it
    (:func:`frdsynth.fleet.tasks._split`), else the group's own."""
    for p in design.get("parts") or ():
        if unit in p["members"]:
            return p
    return design


def row_reason(row: dict, design: dict | None) -> str:
    """Why the unit of ``row`` is not served, one line (empty when it is): the status and reason of its
    design (``design``: the design task's result; None for a given controller) when that is not verified,
    else what its check found."""
    if design is not None and design.get("status") != "verified":
        return f"design {design.get('status')}: {design.get('message') or 'no reason recorded'}"
    if served(row):
        return ""
    found = [what for col, what in (("stable_dsa", "not proven stable with every actuator"),
                                     ("stable_vcm_only", "not proven stable with the PZT failed (VCM alone)"),
                                     ("learning_converges", "the RRO-learning table diverges")) if row.get(col) is False]
    return "; ".join(found) or "not proven stable"


def strategy_summary(name: str, kind: str, clusters: int | None, rows: list[dict], designs: dict) -> dict:
    """One entry of ``summary.json``'s ``strategies`` (module docstring): ``rows`` of this strategy,
    ``designs`` its design tasks' results by task key (``design/<strategy>/<group>``)."""
    scores = np.array([r["three_sigma_pct"] for r in rows if r["three_sigma_pct"] is not None], dtype=float)
    every = scores.size == len(rows) and len(rows) > 0
    learning = [r["learning_converges"] for r in rows if r.get("learning_converges") is not None]
    # (a split cluster: each of its parts that is not verified, as <strategy>/<cluster>.<part>)
    failures = []
    for key, d in designs.items():
        named = [(f"{name}/{p['cluster']}", p) for p in d["parts"]] if d.get("parts") else \
            [(key.removeprefix("design/"), d)]
        failures += [{"design": what, "status": p["status"], "reason": p.get("message") or ""}
                     for what, p in named if p["status"] != "verified"]
    unserved = [r for r in rows if not served(r)]
    if not failures and not unserved and rows:
        status = "passed"
    elif (all(f["status"] == "unverified" for f in failures)
          and all(str(r["controller"]).endswith(UNVERIFIED_CONTROLLER_FILE) for r in unserved)):
        status = "unverified"  # nothing failed: the only units not served are those of designs not decided
    else:
        status = "failed"
    splits = [{"design": key.removeprefix("design/"), "parts": [p["cluster"] for p in d["parts"]],
               "sizes": [len(p["members"]) for p in d["parts"]]} for key, d in designs.items() if d.get("parts")]
    return {
        "name": name, "kind": kind, "clusters": clusters,
        "designs": sum(len(d["parts"]) if d.get("parts") else 1 for d in designs.values()), "splits": splits,
        "mean_three_sigma_pct": float(scores.mean()) if scores.size else None,
        "p95_three_sigma_pct": float(np.percentile(scores, 95)) if scores.size else None,
        "worst_three_sigma_pct": float(scores.max()) if every else None,
        # a measured unit's vcm-only stability is empty (not applicable) when the data have no vcm channel
        "all_stable": bool(not failures and rows and all(r["stable_dsa"] is True for r in rows)
                           and all(r["stable_vcm_only"] is not False for r in rows)),
        "learning_converges_fraction": float(np.mean(learning)) if learning else None,
        "design_time_s": float(sum(d.get("design_time_s") or 0.0 for d in designs.values())),
        "failures": failures, "unserved": [r["drive"] for r in unserved], "status": status,
    }


def overall_status(strategies: list[dict]) -> str:
    """The worst status of the strategies: failed, else unverified, else passed."""
    statuses = {s["status"] for s in strategies}
    return next((s for s in ("failed", "unverified") if s in statuses), "passed")


def write_summary(root, *, drives: int, scheduler: str, strategies: list[dict]) -> dict:
    """Write ``root/summary.json`` (atomically) and return its content."""
    from pathlib import Path

    doc = {"drives": int(drives), "scheduler": scheduler, "status": overall_status(strategies),
           "strategies": strategies}
    write_json(Path(root) / SUMMARY, doc)
    return doc
