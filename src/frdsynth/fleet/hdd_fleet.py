"""The benchmark fleet (``frdsynth hdd fleet``): a seeded population of drives -> distances on the design
grid -> clusters -> one verified controller per cluster (and per drive) -> every drive scored by the
benchmark's time-domain simulation on its own model.

The drives are written as ``DIR/drives/drive-NNNN.json`` (:func:`frdsynth.hdd.population.save_drive`),
the rest as :mod:`.workflow` describes. The distance (:func:`frdsynth.fleet.distance.distance_matrix`) is
taken on the design grid of the fleet preset over :data:`BAND_HZ`, 100 Hz up to the grid's top (25.2 kHz):
the designs bound |S| over the whole band, and the PZT resonances that decide those bounds lie above
10 kHz (14.8-28 kHz and the folded 40-46 kHz modes). Over the servo band alone (100 Hz - 10 kHz) they
are invisible to the clustering and to the choice of design members, and a cluster's controller designed
on its members broke |S| <= 6 dB on other members at 24 kHz (measured with 200 drives of seed 1).
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import Callable

from ..errors import ValidationError
from .store import copy_file, file_sha256
from .tasks import BAND_HZ, FLEET_PRESET, HddFleetPreset, hdd_check, hdd_design, hdd_score
from .workflow import MAX_MEMBERS, FleetRun, Plan, Unit, check_dir, check_strategies, run_fleet

CONTROLLERS_DIR = "controllers"  # copies of the controllers a check strategy scores


def write_drives(out: Path, drives) -> int:
    """Write each drive's file unless an equal one is there; return how many were written."""
    from ..hdd.population import load_drive, drive_path, save_drive

    written = 0
    for d in drives:
        p = drive_path(out, d)
        if p.exists():
            try:
                if load_drive(p) == d:
                    continue
            except ValidationError:
                pass
        save_drive(d, p)
        written += 1
    return written


def check_controllers(paths) -> list[tuple[str, Path]]:
    """The check strategies of controller files: (name, path), the name the file's stem. Each file is read
    and checked for the benchmark (Ts, channels vcm and pzt) before any work; names must be unique, safe as
    file names and not those of the design strategies."""
    from ..hdd.stability import controller_ss
    from ..io.controller_json import load_controller
    from ..hdd.population import is_id

    out: list[tuple[str, Path]] = []
    for p in map(Path, paths):
        name = p.stem
        if not is_id(name) or name == "per-drive" or re.fullmatch(r"clusters-\d+", name):
            raise ValidationError(f"--controller {p}: the strategy is named after the file, and {name!r} cannot be "
                                  "one (letters, digits, '-', '_', '.'; not per-drive or clusters-K): rename the file")
        if name in (n for n, _ in out):
            raise ValidationError(f"--controller {p}: another controller file is also named {name!r}")
        try:
            controller_ss(load_controller(p))
        except ValidationError as exc:
            raise ValidationError(f"--controller {p}: {exc}") from None
        out.append((name, p))
    return out


def hdd_plan(*, drives: int, seed: int, clusters: tuple[int, ...], per_drive: bool,
             preset: HddFleetPreset = FLEET_PRESET, max_members: int = MAX_MEMBERS,
             checks: tuple[tuple[str, str, str], ...] = ()) -> tuple[list, Plan]:
    """The population of ``drives`` drives of ``seed`` and the plan of its fleet run (distances on the
    preset's design grid, strategies, task functions and settings; a cluster's controller designed on at
    most ``max_members`` of its drives, then verified on all; ``checks``: (name, controller file relative
    to the fleet directory, sha256) of the given controllers checked on every drive)."""
    from ..hdd.presets import preset_grid
    from .distance import describe, distance_matrix
    from ..hdd.population import drive_frd, generate

    if drives < 1:
        raise ValidationError(f"--drives must be a positive integer (got {drives})")
    check_strategies(drives, tuple(clusters), per_drive, "drives", len(checks))
    population = generate(drives, seed)
    omega = preset_grid(preset.points)
    D = distance_matrix(drive_frd(population, omega), band_hz=BAND_HZ)
    extra = {"checks": tuple(checks), "check_fn": hdd_check} if checks else {}
    plan = Plan(
        kind="hdd", units=[Unit(d.id, d.to_dict()) for d in population], D=D, clusters=tuple(clusters),
        per_unit="per-drive" if per_drive else None, seed=seed, design_fn=hdd_design, score_fn=hdd_score,
        design_inputs={"settings": preset.as_dict()}, score_inputs={}, unit_key="drive",
        describe={"preset": preset.as_dict(), "drives": drives, "seed": seed,
                  "distance": describe("chordal", BAND_HZ, omega.size)}, max_members=max_members, **extra)
    return population, plan


def _checks(controllers) -> tuple[tuple[str, str, str], ...]:
    """(name, the copy's path relative to the fleet directory, the file's sha256) per checked controller."""
    return tuple((name, f"{CONTROLLERS_DIR}/{name}.json", file_sha256(path)) for name, path in controllers)


def hdd_fleet(
    out,
    *,
    drives: int,
    seed: int,
    clusters: tuple[int, ...] = (1, 4, 16),
    per_drive: bool = False,
    preset: HddFleetPreset = FLEET_PRESET,
    order: int | None = None,
    controllers=(),
    scheduler: str | None = None,
    workers: int | None = None,
    quiet: bool = False,
    say: Callable[[str], None] | None = None,
    client=None,
    report: bool = True,
    max_members: int = MAX_MEMBERS,
    retry: bool | None = None,
) -> FleetRun:
    """Generate ``drives`` drives of population ``seed``, design per strategy, score, write ``out``.

    Parameters
    ----------
    clusters : the K of each ``clusters-K`` strategy.
    per_drive : also design one controller per drive (strategy ``per-drive``).
    preset : the designs' specification, order, grid, H2 steps and solver (:class:`.tasks.HddFleetPreset`);
        ``order`` overrides its order.
    controllers : controller files to check on every drive without designing, one strategy each, named
        after the file's stem (:func:`check_controllers`; :func:`frdsynth.fleet.check.check_drive`).
    scheduler, workers, quiet, say, client, report, retry : as :func:`.workflow.run_fleet`.
    max_members : design a cluster's controller on at most this many of its drives (verified on all).
    """
    say = say or (lambda _line: None)
    if order is not None:
        preset = replace(preset, order=order)
    given = check_controllers(controllers)
    out = Path(out)
    population, plan = hdd_plan(drives=drives, seed=seed, clusters=clusters, per_drive=per_drive, preset=preset,
                                max_members=max_members, checks=_checks(given))
    check_dir(out, plan)
    out.mkdir(parents=True, exist_ok=True)
    for name, path in given:  # the fleet directory holds what it checked
        copy_file(path, out / CONTROLLERS_DIR / f"{name}.json")
    n = write_drives(out, population)
    say(f"population: {drives} drives of seed {seed}, {n} drive file(s) written to {out / 'drives'}")
    return run_fleet(out, plan, scheduler=scheduler, workers=workers, quiet=quiet, say=say, client=client,
                     report=report, retry=retry)
