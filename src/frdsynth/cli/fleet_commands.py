"""``frdsynth fleet`` (measured units) and ``frdsynth hdd fleet`` (a generated benchmark population): one
controller per cluster of units (and per unit), designed, verified and scored on Dask."""

from __future__ import annotations

import click

from ..errors import ValidationError
from .app import _QUIET, IntAtLeast, allow_pickle_option, hdd, main, say

_SCHEMES = ("tcp://", "tls://", "ws://", "wss://", "ucx://", "inproc://")


def quiet() -> bool:
    ctx = click.get_current_context(silent=True)
    return bool(ctx is not None and ctx.meta.get(_QUIET))


def dask_target(scheduler: str | None, workers: int | None) -> None:
    if scheduler is not None and not scheduler.startswith(_SCHEMES):
        raise ValidationError(f"--scheduler {scheduler!r}: expected a Dask scheduler address such as "
                              "tcp://host:8786")
    if scheduler is not None and workers is not None:
        raise ValidationError("--workers sizes the local cluster; with --scheduler the cluster has its own workers")


def _finish_status(run, out_dir) -> None:
    """Exit status 1 (something failed) or 3 (nothing failed, a design unverified) from the run's summary,
    as a one-line error after the results."""
    from ..errors import UnverifiedError, VerificationError

    summary = run.summary
    if summary["status"] == "passed":
        return
    bad = [s["name"] for s in summary["strategies"] if s["status"] != "passed"]
    words = (f"{len(bad)} of {len(summary['strategies'])} strategies do not serve every unit with a verified "
             f"controller ({', '.join(bad)}); see {out_dir}/summary.json")
    if summary["status"] == "unverified":
        raise UnverifiedError(words)
    raise VerificationError(words)


def _fleet_opts(per_unit: str):
    def deco(f):
        f = click.option("--out", "out_dir", default="fleet", show_default=True,
                         help="Fleet directory (created if missing; a rerun of the same command resumes there).")(f)
        f = click.option("--retry-failed/--no-retry-failed", "retry", default=None,
                         help="Run again the designs of an earlier run in --out that are not verified (default: only "
                              "those the solver failed on; designs whose inputs changed always run again).")(f)
        f = click.option("--solver", type=click.Choice(["ipm", "clarabel"]), default=None,
                         help="Conic solver backend of every design (default: ipm; 'frdsynth fleet': the spec's "
                              "solver first).")(f)
        f = click.option("--report/--no-report", default=True, show_default=True, help="Write report.html too.")(f)
        f = click.option("--workers", type=IntAtLeast(1), default=None,
                         help="Worker processes of the local Dask cluster (default: one per core).")(f)
        f = click.option("--scheduler", default=None, metavar="ADDRESS",
                         help="Run on an existing Dask cluster (e.g. tcp://host:8786) instead of a local one; the "
                              "--out directory must be on a file system its workers share.")(f)
        f = click.option(f"--{per_unit}", "per_unit", is_flag=True,
                         help=f"Also design one controller per {per_unit.split('-')[1]} (strategy {per_unit}).")(f)
        f = click.option("--clusters", "clusters_arg", default=None,
                         help="Numbers of k-medoids clusters, one strategy each (clusters-K): one controller "
                              "per cluster (default: 1,4,16" + (", none with --controller" if per_unit == "per-drive"
                                                               else "") + ").")(f)
        return f
    return deco


class _FleetCommand(click.Command):
    """``frdsynth fleet ...`` runs a fleet of measured units; ``frdsynth fleet assign ...`` is a command of
    its own (it serves new units from a fleet), reached through this one so that ``fleet`` keeps its
    positional FRD files."""

    def make_context(self, info_name, args, parent=None, **extra):
        if args and args[0] == "assign":
            # the parent context names the command path ("frdsynth fleet assign") in usage lines and errors; a
            # group has no positional arguments to show in it
            here = click.Context(click.Group(info_name), info_name=info_name, parent=parent)
            return assign_cmd.make_context("assign", list(args[1:]), parent=here, **extra)
        return super().make_context(info_name, args, parent=parent, **extra)


@main.command("fleet", cls=_FleetCommand,
              epilog="frdsynth fleet assign --fleet DIR --out OUT UNIT...: serve new units from a fleet (see "
                     "'frdsynth fleet assign --help').")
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
              clusters_arg, per_unit, scheduler, workers, report, solver, retry, out_dir):
    """Design one controller per cluster of measured units (and per unit), verify each on every member,
    check and score every unit; write results.csv/.parquet, summary.json and report.html.

    \b
    Exit status: 0 every design verified and every unit served; 1 a design failed a check or could not
    be computed, or a unit is not served (each reason printed, and in summary.json and the report); 3
    nothing failed but a design could not be verified; 2 bad input; 130 interrupted (a rerun resumes)."""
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
    dask_target(scheduler, workers)
    check_output_dir(out_dir)
    run = measured_fleet(out_dir, files=files, spec_file=spec_file, Ts=Ts,
                         clusters=parse_clusters("1,4,16" if clusters_arg is None else clusters_arg),
                         per_unit=per_unit, order=order, iterations=iterations, design_points=design_points,
                         solver=solver, seed=seed, scheduler=scheduler, workers=workers, quiet=quiet(), say=say,
                         report=report, retry=retry, allow_pickle=allow_pickle)
    _finish_status(run, out_dir)


@hdd.command("fleet")
@click.option("--drives", type=IntAtLeast(1), required=True, help="Number of drives in the population.")
@click.option("--seed", type=IntAtLeast(0), default=0, show_default=True,
              help="Population seed (drive k depends on (seed, k) only); also seeds the clustering.")
@click.option("--controller", "controllers", multiple=True, metavar="FILE",
              help="Check this controller on every drive without designing (repeatable; one strategy per file, "
                   "named after its stem): stability both ways, the table's convergence when it has one, scores.")
@click.option("--order", type=IntAtLeast(1), default=None,
              help="Controller order p of every design (default: the fleet preset's, 16).")
@click.option("--points", type=IntAtLeast(10), default=None, hidden=True,
              help="Design grid points (default: the fleet preset's, 200).")
@click.option("--iterations", type=IntAtLeast(0), default=None, hidden=True,
              help="H2 steps (default: the fleet preset's, 3).")
@click.option("--intersample", type=click.Choice(["1", "2", "4", "5", "10", "20"]), default=None,
              help="The objective's position at this many instants a sampling period, the score's y_c (default: "
                   "the fleet preset's, 5); 1: the sampled position alone.")
@_fleet_opts("per-drive")
def hdd_fleet_cmd(drives, seed, controllers, order, points, iterations, intersample, clusters_arg, per_unit,
                  scheduler, workers, report, solver, retry, out_dir):
    """Generate a population of benchmark drives, design one controller per cluster (and per drive),
    verify each on every member, and score every drive with the benchmark's simulation on its own model;
    with --controller, check given controllers on every drive as well (or instead).

    \b
    Exit status: 0 every design verified and every drive served (proven stable with its strategy's
    controller with both actuators and with the PZT failed, its table converging); 1 a design failed a
    check or could not be computed, or a drive is not served (each reason printed, and in summary.json
    and the report); 3 nothing failed but a design could not be verified; 2 bad input; 130 interrupted."""
    from dataclasses import replace

    from ..io.files import check_input_file, check_output_dir
    from ..fleet.hdd_fleet import hdd_fleet
    from ..fleet.tasks import FLEET_PRESET
    from ..fleet.workflow import parse_clusters

    dask_target(scheduler, workers)
    check_output_dir(out_dir)
    for c in controllers:
        check_input_file(c, "controller file")
    given = {"points": points, "iterations": iterations, "solver": solver,
             "intersample": None if intersample is None else int(intersample)}
    preset = replace(FLEET_PRESET, **{k: v for k, v in given.items() if v is not None})
    clusters = parse_clusters(clusters_arg if clusters_arg is not None else "" if controllers else "1,4,16")
    run = hdd_fleet(out_dir, drives=drives, seed=seed, clusters=clusters, per_drive=per_unit, preset=preset,
                    order=order, controllers=controllers, scheduler=scheduler, workers=workers, quiet=quiet(),
                    say=say, report=report, retry=retry)
    _finish_status(run, out_dir)


@click.command("assign")
@click.argument("units", nargs=-1, metavar="UNIT...")
@click.option("--fleet", "fleet_dir", required=True,
              help="The fleet directory (of 'frdsynth fleet' or 'frdsynth hdd fleet').")
@click.option("--out", "out_dir", required=True,
              help="Output directory (created if missing; a rerun of the same command resumes there).")
@click.option("--strategy", default=None, metavar="clusters-K",
              help="The fleet's clustering to serve from (default: the one with the most clusters).")
@click.option("--held-out", type=IntAtLeast(0), default=0, show_default=True,
              help="A benchmark fleet: also assign the next N drives of its population (ids not in the fleet).")
@click.option("--tries", type=IntAtLeast(1), default=2, show_default=True,
              help="How many clusters' controllers to verify on a unit, nearest first, before designing for it.")
@click.option("--redesign/--no-redesign", default=True, show_default=True,
              help="Design for a unit no cluster's controller serves (else it is refused).")
@click.option("--workers", type=IntAtLeast(1), default=None,
              help="Worker processes of the local Dask cluster (default: one per core).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run on an existing Dask cluster (e.g. tcp://host:8786); --out must be on a shared file system.")
def assign_cmd(units, fleet_dir, out_dir, strategy, held_out, tries, redesign, workers, scheduler):
    """Serve new units from a fleet: each UNIT (a frdsynth.drive/1 file, or a measured FRD file on the
    fleet's grid: each of its plants) goes to its nearest medoid by the fleet's distance (chordal); the
    cluster's controller is verified on it with the checks of every design, and if it fails (also the
    next-nearest cluster's, --tries), a controller is designed for the unit alone. Writes
    OUT/assignments.csv (unit, strategy, cluster, controller, status: served, redesigned or refused, scores,
    stability) and OUT/summary.json.

    \b
    Exit status: 0 every unit served or redesigned; 1 a unit refused (no verified controller; each reason
    printed and in summary.json); 2 bad input; 130 interrupted (a rerun resumes)."""
    from ..errors import VerificationError
    from ..io.files import check_input_file, check_output_dir
    from ..fleet.assign import assign_units

    dask_target(scheduler, workers)
    check_output_dir(out_dir)
    for u in units:
        check_input_file(u, "unit file")
    run = assign_units(fleet_dir, out_dir, units, strategy=strategy, held_out=held_out, tries=tries,
                       redesign=redesign, scheduler=scheduler, workers=workers, quiet=quiet(), say=say)
    if run.summary["refused"]:
        refused = [r["unit"] for r in run.rows if r["status"] == "refused"]
        raise VerificationError(f"{len(refused)} of {len(run.rows)} unit(s) refused: no verified controller "
                                f"({', '.join(refused[:10])}{' ...' if len(refused) > 10 else ''}); see "
                                f"{out_dir}/summary.json")
