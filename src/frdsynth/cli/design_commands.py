"""``frdsynth hdd design`` (the embedded benchmark) and ``frdsynth design`` (measured FRD files)."""

from __future__ import annotations

import time
from pathlib import Path

import click

from ..errors import FrdsynthError, ValidationError
from .app import IntAtLeast, allow_pickle_option, conclude, hdd, main, map_channels_option, parse_channel_map, say


def _echo(line: str) -> None:
    say(line)


def _show_checks(verification) -> None:
    for c in verification.checks:
        _echo(f"check: {c.status.word:<10s} {c.name}: {c.detail}")


def _solver_opts(f):
    f = click.option("--solver", type=click.Choice(["ipm", "clarabel"]), default=None,
                     help="Conic solver backend (default: ipm; 'frdsynth design': the spec's solver first).")(f)
    f = click.option("--verbose", is_flag=True, help="One line per interior-point iteration.")(f)
    return f


def _settings(verbose: bool):
    from ..solvers.base import SolverSettings

    return SolverSettings(verbose=verbose, log=_echo if verbose else None)


@hdd.command("design")
@click.option("--preset", type=click.Choice(["best", "paper", "learning"]), default=None,
              help="best (the default): S bounds, RRO in the objective, order 30, 5 H2 steps, no integrator; "
                   "paper: the paper's specification (S and U_vcm bounds), order 12, 2 H2 steps, no integrator; "
                   "learning (the default with --rro-learning): best at order 44 with the PZT stroke bound "
                   "3σ ≤ 35 nm on each case.")
@click.option("--order", type=IntAtLeast(1), default=None,
              help="Controller order p (default: the spec file's, else the preset's: best 30, paper 12, learning 44).")
@click.option("--points", type=IntAtLeast(10), default=300, show_default=True,
              help="Equally spaced design frequencies up to 25.2 kHz (plus 20 log-spaced ones below the first).")
@click.option("--iterations", type=IntAtLeast(0), default=None,
              help="Linearised H2 steps after the initial design (default: the spec file's, else the "
                   "preset's: best 5, paper 2, learning 5).")
@click.option("--integrator/--no-integrator", default=None,
              help="Fixed integrator (1 - z^-1) in Y (default: the spec file's, else the preset's: none).")
@click.option("--spec", "spec_file", default=None,
              help="A TOML specification replacing the preset's constraints and objective; its [design] "
                   "table may set order, iterations and integrator.")
@click.option("--out", "out_dir", default="results", show_default=True,
              help="Output directory (created if missing).")
@click.option("--report/--no-report", default=True, show_default=True, help="Write report.html too.")
@click.option("--rro-learning", is_flag=True,
              help="Also design an RRO-learning table (per-revolution update from the error, gains per harmonic "
                   "from the FRD), verify its convergence on every case with both actuators and with the PZT "
                   "failed, and simulate with it running; the controller file carries it (rro_learning).")
@click.option("--rho-max", type=click.FloatRange(0, 1, min_open=True, max_open=True), default=None,
              help="With --rro-learning: the largest convergence factor per revolution accepted on any case "
                   "and mode (default 0.995).")
@click.option("--cases-only", is_flag=True,
              help="Design on the 9 cases alone: without the preset's population drives (best and learning bound "
                   "|S| on a few drives of a wide population model too, for stability on the drives they will "
                   "meet; the cases' score is 0.06-0.1 % Tp lower without them).")
@click.option("--intersample", type=click.Choice(["1", "2", "4", "5", "10", "20"]), default=None,
              help="The objective's position at this many instants a sampling period (the exact responses between "
                   "the samples), the score's y_c; 1: the sampled y_d alone. Default the preset's: best 10, "
                   "learning 10, paper 1.")
@click.option("--population", "population_drives", type=IntAtLeast(0), default=100, show_default=True,
              help="Check the controller on this many drives of the fleet's population model (stability both ways, "
                   "the learning's convergence on all, the score on the first 20) for the record and the report's "
                   "Population section; 0: no check. It does not change the exit status.")
@click.option("--population-seed", type=IntAtLeast(0), default=1, show_default=True,
              help="The seed of that population (drive k depends on (seed, k) only).")
@_solver_opts
def hdd_design(preset, order, points, iterations, integrator, spec_file, out_dir, report, rro_learning, rho_max,
               cases_only, intersample, population_drives, population_seed, solver, verbose):
    """Design one controller for the 9 benchmark cases, verify, simulate and write the results."""
    from ..io.files import check_output_dir
    check_output_dir(out_dir)
    from ..hdd.design import EXTENSION_KEY, design, metrics_dict, simulate_example
    from ..hdd.rro_learning import DEFAULT_RHO_MAX
    from ..record import set_aside_stale, write_design

    if rho_max is not None and not rro_learning:
        raise ValidationError("--rho-max needs --rro-learning")
    preset = preset or ("learning" if rro_learning else "best")

    if order is not None and order < 1:
        raise ValidationError(f"--order must be a positive integer (got {order})")
    out = Path(out_dir)
    try:
        res = design(preset=preset, order=order, points=points, iterations=iterations, integrator=integrator,
                     spec_file=spec_file, solver=solver or "ipm", progress=_echo, settings=_settings(verbose),
                     rro_learning=rro_learning, rho_max=rho_max or DEFAULT_RHO_MAX, cases_only=cases_only,
                     intersample=None if intersample is None else int(intersample))
    except FrdsynthError as exc:
        if not isinstance(exc, ValidationError) and out.is_dir():
            set_aside_stale(out, say=_echo)
        raise
    example = simulate_example() if res.sim is not None else None
    population = None
    if population_drives and res.verification.passed:  # a controller that failed here goes nowhere else
        from dataclasses import replace

        from ..fleet.check import DEFAULT_SCORED, check_population

        pc = check_population(res.controller, drives=population_drives, seed=population_seed,
                              scored=min(DEFAULT_SCORED, population_drives), progress=_echo)
        population = pc.as_dict()
        t = res.timing_s
        res = replace(res, timing_s={**t, "population": pc.elapsed_s, "total": t["total"] + pc.elapsed_s})
    metrics = metrics_dict(res, example=example, population=population)
    _show_checks(res.verification)
    path = write_design(out, res.controller, metrics, say=_echo)
    if res.sim is not None:
        _scores_table(metrics["extensions"][EXTENSION_KEY], example, res.timing_s["synthesis"])
    _finish(out, path, report, res.verification)


def _scores_table(bench: dict, example, design_time_s: float) -> None:
    """The closing table of ``hdd design``: per case 3σ(y_c) and max |y_cp| (and without learning)."""
    _echo("")
    learn = bench.get("rro_learning")
    without = [c["three_sigma_pct"] for c in learn["without_learning"]["cases"]] if learn else None
    _echo(f"{'case':>4} {'temp':>4} {'PZT gain':>8} {'3σ(y_c) %Tp':>12} {'max|y_cp| nm':>13}"
          + (f" {'without learning':>17}" if without else ""))
    for i, c in enumerate(bench["cases"]):
        _echo(f"{c['case']:>4} {c['temperature']:>4} {c['pzt_gain']:>8.2f} {c['three_sigma_pct']:>12.3f} "
              f"{c['max_abs_ycp_nm']:>13.2f}" + (f" {without[i]:>17.3f}" if without else ""))
    w = bench["worst"]
    _echo(f"worst: 3σ(y_c) = {w['three_sigma_pct']:.3f} % Tp, max|y_cp| = {w['max_abs_ycp_nm']:.2f} nm "
          f"(example controllers: {example.worst_three_sigma_pct:.2f} % Tp); design time {design_time_s:.1f} s")


def _finish(out: Path, path: Path, report: bool, verification) -> None:
    """Say what was written, write the report (every design has one: its banner says FAILED or
    UNVERIFIED when it is not verified), then exit with the verification's status (:func:`conclude`)."""
    from ..record import METRICS_FILE

    _echo(f"wrote {path}" + ("" if verification.passed else " (not verified: kept for inspection)"))
    _echo(f"wrote {out / METRICS_FILE}")
    if report:
        from ..report.html import render_report

        t0 = time.perf_counter()
        _echo(f"wrote {render_report(out)} ({time.perf_counter() - t0:.1f} s)")
    conclude(verification, "the design")


@main.command("design")
@click.option("--frd", "frd_files", multiple=True, required=True,
              help="FRD file(s): CSV (one per plant), .npz, .mat, .pkl (python-control, with --allow-pickle); "
                   "--frd a.csv b.csv ... or repeated.")
@click.argument("more_frd", nargs=-1)
@allow_pickle_option
@click.option("--spec", "spec_file", required=True, help="The TOML specification.")
@click.option("--ts", "Ts", type=float, default=None,
              help="Sampling time in s (required for CSV, which holds none; checked against the file's own Ts "
                   "otherwise).")
@click.option("--order", type=IntAtLeast(1), default=None, help="Controller order p (default: the spec's, else 8).")
@click.option("--iterations", type=IntAtLeast(0), default=None,
              help="Linearised H2 steps after the initial design (default: the spec's, else 2).")
@click.option("--design-points", type=IntAtLeast(10), default=None,
              help="Design on this many of the measured frequencies (default: the spec's design_points, else "
                   "a quarter of them, at least 10); verify on all of them.")
@click.option("--initial", "initial_file", default=None,
              help="Start from this stabilising controller (controller JSON; order at most the design order; "
                   "its channels named as the data's, or mapped with --map-channels).")
@map_channels_option("--initial controller's")
@click.option("--out", "out_dir", default="results", show_default=True,
              help="Output directory (created if missing).")
@click.option("--report/--no-report", default=True, show_default=True, help="Write report.html too.")
@click.option("--periodic", type=IntAtLeast(3), default=None,
              help="Also design a learning table for a periodic disturbance of this period (samples), e.g. a "
                   "spindle or cogging disturbance: per-period update from the error, gains per harmonic from the "
                   "data, convergence checked on every plant and actuator subset.")
@click.option("--harmonics", default=None,
              help="With --periodic: the harmonics to learn, e.g. 1-20,25 (default: all in the measured band).")
@click.option("--rho", type=click.FloatRange(0, 0.95, min_open=True, max_open=True), default=0.7, show_default=True,
              help="With --periodic: the convergence factor per period asked for on every plant and subset.")
@click.option("--leave-one-out", is_flag=True,
              help="Also, for each unit, design on all the others and verify on the one left out (H-infinity bounds "
                   "on its measured points, the winding number): how often a held-out unit passes goes into the "
                   "record and the report (it does not change the exit status). The folds run on Dask.")
@click.option("--workers", type=IntAtLeast(1), default=None,
              help="With --leave-one-out: worker processes of the local Dask cluster (default: one per core).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="With --leave-one-out: run the folds on an existing Dask cluster (e.g. tcp://host:8786); --out "
                   "must be on a file system its workers share.")
@_solver_opts
def design_cmd(frd_files, more_frd, allow_pickle, spec_file, Ts, order, iterations, design_points, initial_file,
               map_channels, out_dir, report, periodic, harmonics, rho, leave_one_out, workers, scheduler, solver,
               verbose):
    """Design a controller from measured frequency responses (no benchmark involved)."""
    from ..io.files import check_output_dir
    check_output_dir(out_dir)
    if not leave_one_out and (workers is not None or scheduler is not None):
        raise ValidationError("--workers and --scheduler run the folds of --leave-one-out: give --leave-one-out")
    if leave_one_out:
        from .fleet_commands import dask_target

        dask_target(scheduler, workers)
        if initial_file is not None:
            raise ValidationError("--leave-one-out designs every fold from its own start: it does not take --initial")
        from ..fleet.leave_one_out import check_units

        check_units(list(frd_files) + list(more_frd), Ts)
    from ..io.controller_json import load_controller
    from ..periodic.measured import parse_harmonics
    from ..record import save_design, set_aside_stale
    from ..workflow import design_from_files

    if periodic is None and harmonics is not None:
        raise ValidationError("--harmonics needs --periodic")
    wanted = parse_harmonics(harmonics)
    if order is not None and order < 1:
        raise ValidationError(f"--order must be a positive integer (got {order})")
    channel_map = parse_channel_map(map_channels)
    if channel_map and not initial_file:
        raise ValidationError("--map-channels maps the channels of the --initial controller: give --initial too")
    initial = load_controller(initial_file) if initial_file else None
    out = Path(out_dir)
    try:
        res = design_from_files(list(frd_files) + list(more_frd), spec_file, Ts=Ts, order=order,
                                iterations=iterations, design_points=design_points, solver=solver, progress=_echo,
                                settings=_settings(verbose), initial=initial, map_channels=channel_map,
                                allow_pickle=allow_pickle, periodic=periodic, harmonics=wanted, rho=rho)
    except FrdsynthError as exc:
        if not isinstance(exc, ValidationError) and out.is_dir():
            set_aside_stale(out, say=_echo)
        raise
    if leave_one_out:
        res = _with_leave_one_out(res, out, list(frd_files) + list(more_frd), spec_file, Ts=Ts, order=order,
                                  iterations=iterations, design_points=design_points, solver=solver, workers=workers,
                                  scheduler=scheduler)
    _show_checks(res.verification)
    # the measured data go beside the record, so that the report (and anyone) can rebuild every figure
    path = save_design(out, res, say=_echo)
    _finish(out, path, report, res.verification)


def _with_leave_one_out(res, out: Path, files: list, spec_file, **options):
    """The design with the leave-one-out folds' block (:mod:`frdsynth.fleet.leave_one_out`) in its record."""
    from dataclasses import replace

    from ..fleet.leave_one_out import leave_one_out, summary_lines
    from .fleet_commands import quiet

    block = leave_one_out(out, files, spec_file, quiet=quiet(), say=_echo, **options)
    for line in summary_lines(block):
        say(line, result=True)
    return replace(res, extensions={**res.extensions, "leave_one_out": block},
                   timing_s={**res.timing_s, "leave_one_out": block["elapsed_s"]})
