"""Leave-one-out on measured units (``frdsynth design ... --leave-one-out``): does a design hold on a unit
it has not seen?

For each of the n units (every plant of the FRD files), one fold designs on the other n - 1 with the
settings of the design itself (the spec file, order, H2 steps, design points, solver) and verifies on the
one left out with the checks of every design: H-infinity bounds on all its measured points and the winding
number with its own pole count at z = 1 (:func:`frdsynth.fleet.tasks.measured_fold`). A held-out unit
passes when the fold's design is verified on its own units and every check on the held-out unit passed.

The folds are tasks of the fleet's runner (:mod:`.runner`: one stored result per fold, written atomically,
so a rerun of the same command resumes and a lost worker loses nothing), on a local Dask cluster by
default or on any scheduler. Files, below the design directory ``OUT``::

    OUT/leave-one-out/folds/<unit>/    the fold's controller.json (or controller.unverified.json),
                                       metrics.json and frd.npz (its training units)
    OUT/leave-one-out/tasks/...        the stored fold results

The design record gets the extension ``leave_one_out`` (:func:`leave_one_out`'s result).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

from ..errors import ValidationError
from .runner import Task, run_tasks
from .store import file_sha256, fingerprint
from .tasks import measured_fold

DIRECTORY = "leave-one-out"


def check_units(files, Ts: float | None):
    """The units of ``files`` (:func:`frdsynth.fleet.measured_fleet.measured_units`), refused in one line
    when there are fewer than 2."""
    from .measured_fleet import measured_units

    full, payloads = measured_units(files, Ts)
    if len(payloads) < 2:
        raise ValidationError(f"--leave-one-out needs at least 2 units (plants); the FRD files hold {len(payloads)}")
    return full, payloads


def leave_one_out(out, files, spec_file, *, Ts: float | None = None, order: int | None = None,
                  iterations: int | None = None, design_points: int | None = None, solver: str | None = None,
                  scheduler: str | None = None, workers: int | None = None, client=None, quiet: bool = False,
                  say: Callable[[str], None] | None = None) -> dict:
    """Run the leave-one-out folds of the units of ``files`` into ``out/leave-one-out`` and return the
    record's ``leave_one_out`` block: ``units``, ``passed`` (held-out units that pass), ``fraction_passed``,
    ``elapsed_s``, ``scheduler`` and per fold ``held_out``, ``passed``, ``status``, ``design_status``,
    ``reason`` (one line) and ``controller`` (relative to ``out``; None when no design was computed).

    Parameters
    ----------
    order, iterations, design_points, solver : as for the design (None: the spec's, else the defaults).
    scheduler, workers, client, quiet, say : as :func:`frdsynth.fleet.workflow.run_fleet`.
    """
    say = say or (lambda _line: None)
    t0 = time.perf_counter()
    full, payloads = check_units(files, Ts)
    spec = Path(spec_file).resolve()
    common = {"spec": str(spec), "spec_sha256": file_sha256(spec),
              "settings": {"Ts": full.Ts, "order": order, "iterations": iterations, "design_points": design_points,
                           "solver": solver}}
    root = Path(out) / DIRECTORY
    tasks = []
    for i, held in enumerate(payloads):
        inputs = {"strategy": "leave-one-out", "cluster": held["name"], "out": f"folds/{held['name']}",
                  "train": [p for j, p in enumerate(payloads) if j != i], "held_out": held, **common}
        tasks.append(Task(f"fold/{held['name']}", fingerprint({"fn": measured_fold.__name__, "inputs": inputs}),
                          measured_fold, inputs))
    say(f"leave-one-out: {len(tasks)} folds (each designed on {len(tasks) - 1} units, verified on the one left out)")
    stats, address = run_tasks(root, tasks, scheduler=scheduler, workers=workers, client=client, quiet=quiet, say=say,
                               desc="leave-one-out")
    if stats.skipped:
        say(f"note: resumed: skipped {stats.skipped} of {len(tasks)} folds finished earlier, ran {stats.ran}")
    folds = []
    for t in tasks:
        r = stats.results[t.key]
        c = r["design"]["controller"]
        folds.append({"held_out": r["held_out"], "passed": r["passed"], "status": r["status"],
                      "design_status": r["design"]["status"], "reason": r["reason"],
                      "controller": None if c is None else f"{DIRECTORY}/{c}"})
    passed = sum(f["passed"] for f in folds)
    return {"units": len(folds), "passed": passed, "fraction_passed": passed / len(folds),
            "elapsed_s": time.perf_counter() - t0, "scheduler": address, "folds": folds}


def summary_lines(block: dict) -> list[str]:
    """The console's lines: how often a held-out unit passes, and each that does not, with its reason."""
    lines = [f"leave-one-out: {block['passed']} of {block['units']} held-out units pass "
             f"({100 * block['fraction_passed']:.0f} %, {block['elapsed_s']:.1f} s)"]
    lines += [f"leave-one-out: {f['held_out']} does not pass: {f['reason']}" for f in block["folds"] if not f["passed"]]
    return lines
