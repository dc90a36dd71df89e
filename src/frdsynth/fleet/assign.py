"""New units served from a fleet (``frdsynth fleet assign``): what a factory does with a unit off the line.

Per unit (a ``frdsynth.drive/1`` file for a benchmark fleet; each plant of a measured FRD file, on the
fleet's grid and channels, for a measured fleet):

1. its distance to the medoid of every cluster of the chosen clustering (``clusters-K``; default the
   finest), by the fleet's own distance (chordal, on the fleet's grid and band,
   :func:`frdsynth.fleet.distance.cross_distance`);
2. the clusters' controllers, nearest first, at most ``tries`` of them: each is verified on the unit with
   the checks of every design (drives: H-infinity bounds on the model's dense grid, refined on the model,
   and the closed-loop eigenvalues of its state-space model with both actuators and with the PZT failed;
   measured units: H-infinity bounds on every measured point and the winding number), and the first that
   passes every check serves it: ``served``. A cluster whose own design is not verified serves no one;
3. when none passes, a design for the unit alone with the fleet's settings: ``redesigned`` when it is
   verified, else (or without ``redesign``) ``refused``, with no controller.

A unit whose verification fails is never served the cluster's controller. The unit is then scored with
the controller it runs, as in ``results.csv``. Output directory ``OUT`` (every file written atomically; a
rerun of the same command skips the units already assigned)::

    OUT/assignments.csv                                 one row per unit (:data:`COLUMNS`)
    OUT/summary.json                                    counts per status; per unit the clusters tried,
                                                        their distance, verdict and reason
    OUT/clusters/<strategy>/<cluster>/controller.json   copies of the fleet's verified controllers
    OUT/designs/<unit>/                                 a unit's own design (controller, metrics.json)
    OUT/tasks/assign/<unit>.json                        the stored task of each unit
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import ValidationError
from ..frd import FRD
from ..io.controller_json import load_controller
from ..io.files import atomic_write_text
from ..io.jsonutil import write_json
from ..record import CONTROLLER_FILE, load_record
from .results import csv_text, read_csv_rows, split_parts
from .runner import Task, run_tasks
from .store import copy_file, file_sha256, fingerprint

ASSIGNMENTS = "assignments.csv"
SUMMARY = "summary.json"
COLUMNS = ("unit", "strategy", "cluster", "controller", "status", "three_sigma_pct", "max_abs_ycp_nm",
           "stable_dsa", "stable_vcm_only")
_TYPES = {"cluster": "int", "three_sigma_pct": "float", "max_abs_ycp_nm": "float", "stable_dsa": "bool",
          "stable_vcm_only": "bool"}
STATUSES = ("served", "redesigned", "refused")
DEFAULT_TRIES = 2  # the nearest cluster and the next-nearest


@dataclass(frozen=True)
class Group:
    """One cluster of the fleet's clustering: its index (``"<index>.<part>"`` for a part of a cluster that was
    split), its medoid's id and its design's status and controller file (relative to the fleet directory;
    None when there is no controller)."""

    cluster: int | str
    medoid: str
    status: str
    controller: str | None


@dataclass(frozen=True)
class FleetView:
    """What ``assign`` reads of a fleet directory ``root``: its manifest (``fleet.json``), the clustering
    ``strategy`` (an entry of ``clusters.json``) and its groups."""

    root: Path
    manifest: dict
    strategy: dict
    groups: tuple[Group, ...]

    @property
    def kind(self) -> str:
        return self.manifest["kind"]

    @property
    def distance(self) -> dict:
        return self.manifest["settings"]["distance"]


def _read_json(path: Path, what: str) -> dict:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValidationError(f"--fleet {path.parent}: no {path.name} ({what}): not a fleet directory") from None
    except (OSError, ValueError) as exc:
        raise ValidationError(f"{path}: cannot read ({exc})") from None
    if not isinstance(doc, dict):
        raise ValidationError(f"{path}: expected a JSON object")
    return doc


def load_fleet(root, strategy: str | None = None) -> FleetView:
    """The fleet in ``root`` and its clustering ``strategy`` (``clusters-K``; None: the one with the most
    clusters). One-line ``ValidationError`` for a directory that is no fleet or lacks the strategy."""
    from .workflow import CLUSTERS, FORMAT, MANIFEST

    root = Path(root)
    manifest = _read_json(root / MANIFEST, "written by 'frdsynth fleet' or 'frdsynth hdd fleet'")
    if manifest.get("format") != FORMAT:
        raise ValidationError(f"{root / MANIFEST}: not a frdsynth fleet manifest")
    clusterings = _read_json(root / CLUSTERS, "the fleet's clusters")["strategies"]
    if not clusterings:
        raise ValidationError(f"--fleet {root}: the fleet has no clustering strategy (clusters-K) to assign to")
    if strategy is None:
        chosen = max(clusterings, key=lambda c: c["clusters"])
    else:
        chosen = next((c for c in clusterings if c["name"] == strategy), None)
        if chosen is None:
            raise ValidationError(f"--strategy {strategy}: the fleet's clusterings are "
                                  f"{', '.join(c['name'] for c in clusterings)}")
    ids = manifest["unit_ids"]
    groups = []
    for g in chosen["groups"]:
        out = root / "designs" / chosen["name"] / str(g["cluster"])
        parts = split_parts(out, str(g["cluster"]))
        if not parts:
            groups.append(_group(root, out, int(g["cluster"]), ids[g["medoid"]]))
        # a cluster one controller could not serve: its parts (their medoids: their first design members)
        for label, sub in parts:
            try:
                medoid = load_record(sub)["extensions"]["fleet"]["design_members"][0]
            except (ValidationError, KeyError, IndexError, TypeError):
                medoid = ids[g["medoid"]]
            groups.append(_group(root, sub, label, medoid))
    return FleetView(root, manifest, chosen, tuple(groups))


def _group(root: Path, out: Path, cluster: int | str, medoid: str) -> Group:
    """The group of the design directory ``out``: its status and, verified, its controller file."""
    try:
        status = load_record(out)["status"]
    except (ValidationError, KeyError):
        status = "error"  # no record: the design could not be computed (or was never run)
    if status == "verified" and not (out / CONTROLLER_FILE).is_file():
        status = "error"
    path = (out / CONTROLLER_FILE).relative_to(root).as_posix()
    return Group(cluster, medoid, status, path if status == "verified" else None)


# ---------------------------------------------------------------- the units
@dataclass(frozen=True)
class NewUnits:
    """The units to assign: ``ids``, the task payload of each (a drive dictionary, or a measured unit's
    file, plant index and sha256) and their FRD on the fleet's grid (for the distance)."""

    ids: list[str]
    payloads: list[dict]
    frd: FRD


def _fleet_grid(fleet: FleetView) -> np.ndarray:
    from ..hdd.presets import preset_grid

    return preset_grid(fleet.manifest["settings"]["preset"]["points"])


def drive_units(fleet: FleetView, files, *, held_out: int = 0) -> NewUnits:
    """Drives from ``frdsynth.drive/1`` files, and the ``held_out`` drives that follow the fleet's in its
    population (ids not in the fleet)."""
    from ..hdd.population import drive_frd, generate_drive, load_drive

    drives = [load_drive(f) for f in files]
    first = int(fleet.manifest["units"])
    drives += [generate_drive(k, int(fleet.manifest["seed"])) for k in range(first, first + held_out)]
    return NewUnits([d.id for d in drives], [d.to_dict() for d in drives], drive_frd(drives, _fleet_grid(fleet)))


def _fleet_unit_data(fleet: FleetView, name: str) -> dict:
    """A measured fleet member's data (file, plant, sha256), checked unchanged."""
    if "unit_data" not in fleet.manifest:
        raise ValidationError(f"--fleet {fleet.root}: its fleet.json does not say where its units' data are (an "
                              "earlier frdsynth wrote it): rerun the fleet command there, which reuses its tasks")
    payload = fleet.manifest["unit_data"][fleet.manifest["unit_ids"].index(name)]
    try:
        digest = file_sha256(payload["file"])
    except OSError as exc:
        raise ValidationError(f"the fleet's unit {name}: cannot read {payload['file']} ({exc.strerror})") from None
    if digest != payload["sha256"]:
        raise ValidationError(f"the fleet's unit {name}: {payload['file']} changed since the fleet was run")
    return payload


def measured_units(fleet: FleetView, files) -> NewUnits:
    """Every plant of the measured FRD ``files`` as a unit; they must have the fleet's grid and channels
    (measured data are never interpolated)."""
    from .measured_fleet import measured_units as read_units
    from .tasks import load_units

    Ts = fleet.manifest["settings"]["settings"]["Ts"]
    frd, payloads = read_units(files, Ts)
    ref = load_units([_fleet_unit_data(fleet, fleet.groups[0].medoid)], Ts)
    if not np.array_equal(frd.omega, ref.omega):
        raise ValidationError(f"the units' {frd.omega.size} frequencies are not the fleet's {ref.omega.size}: "
                              "measure them on the fleet's grid (nothing is interpolated)")
    if set(frd.channel_names) != set(ref.channel_names):
        raise ValidationError(f"the units' channels ({', '.join(frd.channel_names)}) are not the fleet's "
                              f"({', '.join(ref.channel_names)})")
    return NewUnits([p["name"] for p in payloads], payloads, frd.select(channels=ref.channel_names))


def medoid_frd(fleet: FleetView, omega: np.ndarray) -> FRD:
    """The medoids' FRD (plants in cluster order) on the fleet's grid."""
    from ..hdd.population import drive_frd, load_drive
    from .tasks import load_units

    if fleet.kind == "hdd":
        return drive_frd([load_drive(fleet.root / "drives" / f"{g.medoid}.json") for g in fleet.groups], omega)
    Ts = fleet.manifest["settings"]["settings"]["Ts"]
    return load_units([_fleet_unit_data(fleet, g.medoid) for g in fleet.groups], Ts)


# ---------------------------------------------------------------- the task
def _assign(root, inputs: dict, verify: Callable, redesign: Callable, score: Callable) -> dict:
    """The assignment of one unit (module docstring): ``verify(K) -> Verification`` of a cluster's
    controller on the unit, ``redesign() -> design task result`` of its own design, ``score(K) -> dict``
    of the row's score columns."""
    tried = []
    nearest = inputs["candidates"][0]["cluster"]

    def row(status: str, cluster: int, controller: str | None) -> dict:
        scores = {"three_sigma_pct": None, "max_abs_ycp_nm": None, "stable_dsa": False,
                  "stable_vcm_only": False if inputs["vcm_only"] else None}
        if controller is not None:
            scores.update(score(load_controller(Path(root) / controller)))
        return {"unit": inputs["unit"], "strategy": inputs["strategy"], "cluster": cluster, "controller": controller,
                "status": status, **scores, "tried": tried}

    for cand in inputs["candidates"][:inputs["tries"]]:
        entry = {"cluster": cand["cluster"], "distance": cand["distance"]}
        if cand["controller"] is None:
            tried.append({**entry, "verdict": "no controller", "reason": f"the cluster's design is {cand['status']}"})
            continue
        ver = verify(load_controller(Path(root) / cand["controller"]))
        bad = ver.failures()
        tried.append({**entry, "verdict": ver.status.value, "reason": f"{bad[0].name}: {bad[0].detail}" if bad else ""})
        if ver.passed:
            return row("served", cand["cluster"], cand["controller"])
    if inputs["redesign"]:
        d = redesign()
        tried.append({"cluster": None, "distance": None, "verdict": d["status"], "reason": d["message"]})
        if d["status"] == "verified":
            return row("redesigned", nearest, d["controller"])
    return row("refused", nearest, None)


def _own_design(inputs: dict, payload: dict, extra: dict) -> dict:
    """The design task inputs of a unit's own design (the fleet's per-unit design)."""
    return {"strategy": "assign", "cluster": inputs["unit"], "out": inputs["out"], "design_members": [payload],
            "members": [payload], "settings": inputs["settings"], **extra}


def hdd_assign(root, inputs: dict) -> dict:
    """Assign one drive (:func:`_assign`). ``inputs``: ``unit``, ``drive`` (its dictionary), ``strategy``,
    ``candidates`` (clusters nearest first: ``cluster``, ``distance``, ``controller`` relative to ``root``
    or None, ``status``), ``tries``, ``redesign``, ``settings`` (the fleet preset), ``out`` (the unit's
    design directory), ``vcm_only`` (True)."""
    from ..hdd import params as P
    from ..hdd.lifting import CHANNELS
    from ..hdd.presets import get_preset, preset_grid
    from ..parametrization import Parametrization
    from ..pipeline import VERIFY_FACTOR
    from ..start import theta_of
    from .check import check_drive
    from ..hdd.population import Drive, drive_frd
    from .tasks import hdd_design, verify_on_drives

    drive = Drive.from_dict(inputs["drive"])
    s = inputs["settings"]
    spec = get_preset(s["spec"]).spec
    param = Parametrization(s["order"], CHANNELS, P.TS)
    omega = preset_grid(s["points"])
    # the dense grid every model design is verified on when its refinement left none (pipeline.design)
    dense = drive_frd([drive], np.union1d(np.linspace(omega[0], omega[-1], VERIFY_FACTOR * omega.size), omega))

    def verify(K):
        return verify_on_drives(theta_of(K, param), spec, param, [drive], dense)

    def score(K) -> dict:
        r = check_drive(K, drive).row()
        return {k: r[k] for k in COLUMNS if k in r}

    return _assign(root, inputs, verify, lambda: hdd_design(root, _own_design(inputs, inputs["drive"], {})), score)


def measured_assign(root, inputs: dict) -> dict:
    """Assign one measured unit (:func:`_assign`). ``inputs`` as :func:`hdd_assign` with ``unit_data``
    (:func:`frdsynth.fleet.tasks.load_units` dictionary) instead of ``drive``, and ``spec``,
    ``spec_sha256``, ``settings`` (the measured fleet's), ``vcm_only`` (the data have a ``vcm`` channel
    beside others)."""
    from ..start import theta_of
    from .tasks import MeasuredSettings, load_units, measured_design, measured_row, verify_on_units

    ms = MeasuredSettings.of(inputs)
    frd = load_units([inputs["unit_data"]], ms.Ts)
    param = ms.param(frd)

    def verify(K):
        return verify_on_units(theta_of(K, param), ms.sf.spec, param, frd)

    def score(K) -> dict:
        r = measured_row({}, K, frd, inputs["spec"])
        return {k: r.get(k) for k in ("three_sigma_pct", "stable_dsa", "stable_vcm_only")}

    extra = {"spec": inputs["spec"], "spec_sha256": inputs["spec_sha256"]}
    return _assign(root, inputs, verify, lambda: measured_design(root, _own_design(inputs, inputs["unit_data"], extra)),
                   score)


# ---------------------------------------------------------------- the run
@dataclass(frozen=True)
class AssignRun:
    """A finished assignment: ``rows`` (``assignments.csv``, each with its ``tried`` list), ``summary``
    (``summary.json``), the runner's stats."""

    rows: list[dict]
    summary: dict
    stats: object


def _copy_controllers(fleet: FleetView, out: Path) -> dict[int, tuple[str, str]]:
    """Copy the verified cluster controllers into ``out/clusters/...``; (path relative to ``out``, sha256)
    per cluster."""
    copies = {}
    for g in fleet.groups:
        if g.controller is not None:
            rel = f"clusters/{fleet.strategy['name']}/{g.cluster}/{CONTROLLER_FILE}"
            copies[g.cluster] = (rel, copy_file(fleet.root / g.controller, out / rel))
    return copies


def assign_units(fleet_dir, out, files=(), *, strategy: str | None = None, held_out: int = 0,
                 tries: int = DEFAULT_TRIES, redesign: bool = True, scheduler: str | None = None,
                 workers: int | None = None, client=None, quiet: bool = False,
                 say: Callable[[str], None] | None = None) -> AssignRun:
    """Assign the units of ``files`` (and, for a benchmark fleet, the ``held_out`` drives after the
    fleet's) to the fleet in ``fleet_dir``; write ``out`` (module docstring).

    Parameters
    ----------
    strategy : ``clusters-K`` of the fleet (default: the one with the most clusters).
    tries : how many clusters' controllers to verify, nearest first, before designing for the unit alone.
    redesign : design for a unit no cluster serves; False: such a unit is refused.
    scheduler, workers, client, quiet, say : as :func:`frdsynth.fleet.workflow.run_fleet`.
    """
    from .distance import cross_distance

    say = say or (lambda _line: None)
    t0 = time.perf_counter()
    if isinstance(tries, bool) or not isinstance(tries, int) or tries < 1:
        raise ValidationError(f"--tries must be a positive integer (got {tries!r})")
    fleet = load_fleet(fleet_dir, strategy)
    files = list(files)
    if not files and not held_out:
        raise ValidationError("no units to assign: give UNIT files (or --held-out N for a benchmark fleet)")
    if fleet.kind == "hdd":
        units = drive_units(fleet, files, held_out=held_out)
    elif held_out:
        raise ValidationError("--held-out draws drives of a benchmark fleet's population; this fleet is measured")
    else:
        units = measured_units(fleet, files)
    if len(set(units.ids)) != len(units.ids):
        dup = next(i for i in units.ids if units.ids.count(i) > 1)
        raise ValidationError(f"two units are named {dup!r}: each unit needs its own id")
    omega = units.frd.omega
    d = fleet.distance
    D = cross_distance(units.frd, medoid_frd(fleet, omega), band_hz=d["band_hz"], kind=d["name"])
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    copies = _copy_controllers(fleet, out)
    name = fleet.strategy["name"]
    say(f"assign: {len(units.ids)} unit(s) to {name} of {fleet.root} ({len(copies)} of {len(fleet.groups)} "
        f"cluster controllers verified), {d['name']} distance to the medoids")
    fn, common = _task_inputs(fleet, units.frd)
    tasks = []
    for i, uid in enumerate(units.ids):
        order = np.argsort(D[i], kind="stable")
        candidates = [{"cluster": fleet.groups[j].cluster, "distance": float(D[i, j]), "status": fleet.groups[j].status,
                       "controller": copies.get(fleet.groups[j].cluster, (None, None))[0],
                       "controller_sha256": copies.get(fleet.groups[j].cluster, (None, None))[1]} for j in order]
        inputs = {"unit": uid, common["unit_key"]: units.payloads[i], "strategy": name, "candidates": candidates,
                  "tries": tries, "redesign": redesign, "out": f"designs/{uid}", **common["inputs"]}
        tasks.append(Task(f"assign/{uid}", fingerprint({"fn": fn.__name__, "inputs": inputs}), fn, inputs))
    stats, _ = run_tasks(out, tasks, scheduler=scheduler, workers=workers, client=client, quiet=quiet, say=say,
                         desc="assign")
    if stats.skipped:
        say(f"note: resumed: skipped {stats.skipped} of {len(tasks)} units assigned earlier, ran {stats.ran}")
    rows = [stats.results[t.key] for t in tasks]
    atomic_write_text(out / ASSIGNMENTS, csv_text(rows, COLUMNS))
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    summary = {"fleet": str(fleet.root.resolve()), "kind": fleet.kind, "strategy": name, "distance": d["name"],
               "tries": tries, "redesign": redesign, "units": len(rows), **counts,
               "status": "failed" if counts["refused"] else "passed",
               "assignments": [{k: r[k] for k in ("unit", "status", "cluster", "controller", "tried")} for r in rows]}
    write_json(out / SUMMARY, summary)
    _closing(out, rows, summary, time.perf_counter() - t0, say)
    return AssignRun(rows, summary, stats)


def _task_inputs(fleet: FleetView, frd: FRD) -> tuple[Callable, dict]:
    """The task function and the inputs every unit's task shares, for the fleet's kind."""
    settings = fleet.manifest["settings"]
    if fleet.kind == "hdd":
        return hdd_assign, {"unit_key": "drive", "inputs": {"settings": settings["preset"], "vcm_only": True}}
    spec = Path(settings["spec"])
    try:
        digest = file_sha256(spec)
    except OSError as exc:
        raise ValidationError(f"the fleet's specification {spec}: cannot read ({exc.strerror})") from None
    ch = frd.channel_names
    return measured_assign, {"unit_key": "unit_data", "inputs": {
        "spec": str(spec), "spec_sha256": digest, "settings": settings["settings"],
        "vcm_only": "vcm" in ch and len(ch) > 1}}


def read_assignments(path) -> list[dict]:
    """The rows of an ``assignments.csv``, typed (None for empty cells)."""
    return read_csv_rows(path, COLUMNS, _TYPES)


def _fmt(x) -> str:
    return "—" if x is None else f"{x:.2f}"


def _closing(out: Path, rows: list[dict], summary: dict, wall_s: float, say) -> None:
    say("")
    say(f"{'unit':<16} {'status':<10} {'cluster':>7} {'3σ':>6}  controller")
    for r in rows:
        say(f"{r['unit']:<16} {r['status']:<10} {'—' if r['cluster'] is None else r['cluster']:>7} "
            f"{_fmt(r['three_sigma_pct']):>6}  {r['controller'] or '—'}")
        if r["status"] != "served":
            for t in r["tried"]:
                where = "own design" if t["cluster"] is None else f"cluster {t['cluster']}"
                say(f"  {where}: {t['verdict']}" + (f": {t['reason']}" if t["reason"] else ""))
    say(f"{summary['units']} unit(s) in {wall_s:.1f} s: {summary['served']} served by their cluster's controller, "
        f"{summary['redesigned']} redesigned, {summary['refused']} refused")
    say(f"wrote {out / ASSIGNMENTS}")
    say(f"wrote {out / SUMMARY}")
