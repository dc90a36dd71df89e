"""``frdsynth fleet`` (measured units) and ``frdsynth hdd fleet`` (a generated benchmark population): one
controller per cluster of units (and per unit), designed, verified and scored on Dask."""

from __future__ import annotations

import click

from ..errors import ValidationError
from . import _QUIET, IntAtLeast, allow_pickle_option, hdd, main, say

_SCHEMES = ("tcp://", "tls://", "ws://", "wss://", "ucx://", "inproc://")


def _quiet() -> bool:
    ctx = click.get_current_context(silent=True)
    return bool(ctx is not None and ctx.meta.get(_QUIET))


def _dask_target(scheduler: str | None, workers: int | None) -> None:
    if scheduler is not None and not scheduler.startswith(_SCHEMES):
        raise ValidationError(f"--scheduler {scheduler!r}: expected a Dask scheduler address such as "
                              "tcp://host:8786")
    if scheduler is not None and workers is not None:
        raise ValidationError("--workers sizes the local cluster; with --scheduler the cluster has its own workers")


def _fleet_opts(per_unit: str):
    def deco(f):
        f = click.option("--out", "out_dir", default="fleet", show_default=True,
                         help="Fleet directory (created if missing; a rerun of the same command resumes there).")(f)
        f = click.option("--report/--no-report", default=True, show_default=True, help="Write report.html too.")(f)
        f = click.option("--workers", type=IntAtLeast(1), default=None,
                         help="Worker processes of the local Dask cluster (default: one per core).")(f)
        f = click.option("--scheduler", default=None, metavar="ADDRESS",
                         help="Run on an existing Dask cluster (e.g. tcp://host:8786) instead of a local one; the "
                              "--out directory must be on a file system its workers share.")(f)
        f = click.option(f"--{per_unit}", "per_unit", is_flag=True,
                         help=f"Also design one controller per {per_unit.split('-')[1]} (strategy {per_unit}).")(f)
        f = click.option("--clusters", "clusters_arg", default="1,4,16", show_default=True,
                         help="Numbers of k-medoids clusters, one strategy each (clusters-K): one controller "
                              "per cluster.")(f)
        return f
    return deco


@main.command("fleet")
@click.option("--frd", "frd_files", multiple=True,
              help="The units' FRD files (CSV: one unit each; .npz/.mat/.pkl may hold several; .pkl with "
                   "--allow-pickle): --frd a.csv b.csv ... or repeated.")
@click.argument("more_frd", nargs=-1)
@allow_pickle_option
@click.option("--frd-dir", default=None,
              help="Every FRD file in this directory instead (sorted by name; .csv, .txt, .npz, .mat: pickles "
                   "are never read from a directory).")
@click.option("--spec", "spec_file", required=True, help="The TOML specification (as for 'frdsynth design').")
@click.option("--ts", "Ts", type=float, default=None, help="Sampling time in s (required for CSV).")
@click.option("--order", type=IntAtLeast(1), default=None, help="Controller order p (default: the spec's, else 8).")
@click.option("--iterations", type=IntAtLeast(0), default=None,
              help="Linearised H2 steps (default: the spec's, else 2).")
@click.option("--design-points", type=IntAtLeast(10), default=None,
              help="Design on this many of the measured frequencies (default: the spec's, else a quarter).")
@click.option("--seed", type=IntAtLeast(0), default=0, show_default=True, help="Seed of the k-medoids clustering.")
@_fleet_opts("per-unit")
def fleet_cmd(frd_files, more_frd, allow_pickle, frd_dir, spec_file, Ts, order, iterations, design_points, seed,
              clusters_arg, per_unit, scheduler, workers, report, out_dir):
    """Design one controller per cluster of measured units (and per unit), verify each on every member,
    check and score every unit; write results.csv/.parquet, summary.json and report.html."""
    from ..io.files import check_output_dir
    from ..fleet.measured_fleet import frd_dir_files, measured_fleet, skipped_pickles_words
    from ..fleet.workflow import parse_clusters

    files = list(frd_files) + list(more_frd)
    if frd_dir is not None and files:
        raise ValidationError("give either --frd FILES... or --frd-dir DIR, not both")
    if frd_dir is not None:
        files, pickles = frd_dir_files(frd_dir)
        if pickles:
            say(f"note: --frd-dir {frd_dir}: {skipped_pickles_words(pickles)}")
    if not files:
        raise ValidationError("no FRD files given (--frd FILES... or --frd-dir DIR)")
    _dask_target(scheduler, workers)
    check_output_dir(out_dir)
    measured_fleet(out_dir, files=files, spec_file=spec_file, Ts=Ts, clusters=parse_clusters(clusters_arg),
                   per_unit=per_unit, order=order, iterations=iterations, design_points=design_points, seed=seed,
                   scheduler=scheduler, workers=workers, quiet=_quiet(), say=say, report=report,
                   allow_pickle=allow_pickle)


@hdd.command("fleet")
@click.option("--drives", type=IntAtLeast(1), required=True, help="Number of drives in the population.")
@click.option("--seed", type=IntAtLeast(0), default=0, show_default=True,
              help="Population seed (drive k depends on (seed, k) only); also seeds the clustering.")
@click.option("--order", type=IntAtLeast(1), default=None,
              help="Controller order p of every design (default: the fleet preset's, 16).")
@click.option("--points", type=IntAtLeast(10), default=None, hidden=True,
              help="Design grid points (default: the fleet preset's, 200).")
@click.option("--iterations", type=IntAtLeast(0), default=None, hidden=True,
              help="H2 steps (default: the fleet preset's, 3).")
@_fleet_opts("per-drive")
def hdd_fleet_cmd(drives, seed, order, points, iterations, clusters_arg, per_unit, scheduler, workers, report,
                  out_dir):
    """Generate a population of benchmark drives, design one controller per cluster (and per drive),
    verify each on every member, and score every drive with the benchmark's simulation on its own model."""
    from dataclasses import replace

    from ..io.files import check_output_dir
    from ..fleet.hdd_fleet import hdd_fleet
    from ..fleet.tasks import FLEET_PRESET
    from ..fleet.workflow import parse_clusters

    _dask_target(scheduler, workers)
    check_output_dir(out_dir)
    preset = replace(FLEET_PRESET, **{k: v for k, v in (("points", points), ("iterations", iterations)) if v is not None})
    hdd_fleet(out_dir, drives=drives, seed=seed, clusters=parse_clusters(clusters_arg), per_drive=per_unit,
              preset=preset, order=order, scheduler=scheduler, workers=workers, quiet=_quiet(), say=say,
              report=report)
