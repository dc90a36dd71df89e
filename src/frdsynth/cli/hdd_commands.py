"""``frdsynth hdd simulate`` and ``frdsynth hdd analyze``."""

from __future__ import annotations

import math
from pathlib import Path

import click

from ..errors import ValidationError
from ..formatting import hz
from .app import hdd


def parse_cases(text: str | None):
    """``"1,4,9"``, ``"1-3"`` or a mix -> a tuple of case numbers; None -> None (all)."""
    if text is None:
        return None
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                if lo > hi:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise ValidationError(f"--cases: cannot read {part!r} (use e.g. 1,4,9 or 1-3)") from None
    from ..hdd.plants import resolve_cases

    return tuple(c.number for c in resolve_cases(out))


def load_controller_option(value: str):
    """``"example"`` -> the benchmark's example controllers; otherwise a controller JSON file."""
    if value == "example":
        from ..hdd import example_controller

        return example_controller()
    from ..io.controller_json import load_controller

    return load_controller(value)


_controller_opt = click.option(
    "--controller", "controller_arg", default="example", show_default=True, metavar="example|FILE",
    help="The benchmark's example controllers or a frdsynth controller JSON file.",
)


@hdd.command("simulate")
@_controller_opt
@click.option("--rro-file", type=click.Path(), default=None, help="The official Data_RRO.txt (default: built-in RRO).")
@click.option("--cases", "cases_arg", default=None, help="Cases, e.g. 1,4,9 or 1-3 (default all 9).")
@click.option("--json", "json_path", default=None, type=click.Path(), help="Write the results as JSON.")
@click.option("--plots", "plots_dir", default=None, type=click.Path(), help="Write PNG figures into this directory.")
@click.option("--no-learning", is_flag=True,
              help="Ignore the controller's rro_learning block: simulate the feedback alone.")
def simulate_cmd(controller_arg, rro_file, cases_arg, json_path, plots_dir, no_learning):
    """Run the benchmark's exact multi-rate simulation and print 3σ(y_c) and max |y_cp| per case.

    A controller file with an ``rro_learning`` block runs its learning table from t = 0 (the table sees
    the error only, never the RRO)."""
    from ..hdd import load_rro, result_to_json, simulate
    from ..io.files import check_output_dir, check_output_file

    if json_path:
        check_output_file(json_path, "--json")
    if plots_dir:
        check_output_dir(plots_dir, "--plots")
    cases = parse_cases(cases_arg)
    ctrl = load_controller_option(controller_arg)
    rro = load_rro(rro_file) if rro_file else None
    sim = simulate(ctrl, cases=cases, rro=rro, keep_traces=plots_dir is not None, learning=not no_learning)
    law = ctrl.rro_learning
    if law is not None:
        click.echo(f"RRO learning: {'off (--no-learning)' if no_learning else 'on'}, {law.harmonics.size} harmonics "
                   f"of {hz(1 / (law.period * ctrl.Ts))} Hz")
    click.echo(f"{'case':>4}  {'temp':>4}  {'PZT gain':>8}  {'3σ(y_c) [% Tp]':>15}  {'max|y_cp| [nm]':>14}")
    for r in sim.cases:
        click.echo(f"{r.case.number:>4}  {r.case.temperature:>4}  {r.case.pzt_gain:>8.2f}  "
                   f"{r.three_sigma_pct:>15.4f}  {r.max_abs_ycp_nm:>14.3f}")
    click.echo(f"worst: 3σ(y_c) = {sim.worst_three_sigma_pct:.4f} % Tp, "
               f"max|y_cp| = {sim.worst_max_abs_ycp_nm:.3f} nm (RRO: {rro_file or 'built-in'})")
    if json_path:
        from ..io.jsonutil import write_json

        write_json(json_path, result_to_json(sim))
    if plots_dir:
        _write_plots(Path(plots_dir), ctrl, sim)
        click.echo(f"figures written to {plots_dir}")


def _write_plots(out: Path, ctrl, sim) -> None:
    from ..analysis import amplitude_spectral_density, closed_loop, margins
    from ..hdd import benchmark_frd, design_grid
    from ..hdd import params as P
    from ..hdd.disturbances import df_signal, dp_signal
    from ..hdd.simulate import WINDOW
    from ..report import figures as F
    from ..report import hdd_figures as H

    out.mkdir(parents=True, exist_ok=True)
    names = [r.case.name for r in sim.cases]
    omega = design_grid(4000)
    frd = benchmark_frd(omega, [r.case for r in sim.cases])
    F.save_figure(F.fig_plant_bode(frd, title="Slow-rate plants u -> y_d (all cases)"), out / "plants_bode.png")
    worst = max(sim.cases, key=lambda r: r.three_sigma_pct)
    spectra = {
        "d_p": amplitude_spectral_density(dp_signal()[WINDOW] * 1e9, P.TS_FAST),
        f"y_c ({worst.case.name})": amplitude_spectral_density(worst.y_c * 1e9, P.TS_FAST),
    }
    F.save_figure(F.fig_spectra(None, spectra, title="Amplitude spectra of d_p and y_c"), out / "spectra_dp_yc.png")
    F.save_figure(
        F.fig_spectra(None, {"d_f": amplitude_spectral_density(df_signal()[WINDOW], P.TS_FAST)},
                      title="Amplitude spectrum of d_f (VCM input)", ylabel="amplitude [1/sqrt(Hz)]"),
        out / "spectrum_df.png",
    )
    n = 5 * P.SECTORS * P.MR_P  # five revolutions
    t = sim.time_window[:n]
    F.save_figure(
        F.fig_time_traces(t, {"y_c": worst.y_c[:n] * 1e9, "y_cp": worst.y_cp[:n] * 1e9},
                          title=f"{worst.case.name}: head position and PZT output",
                          limits={"y_cp": P.PZT_STROKE_LIMIT_NM}),
        out / "traces.png",
    )
    F.save_figure(
        H.fig_case_bars([r.case.number for r in sim.cases], [r.three_sigma_pct for r in sim.cases],
                        [r.max_abs_ycp_nm for r in sim.cases]),
        out / "case_scores.png",
    )
    cl = closed_loop(frd, ctrl)
    m = dict(zip(names, margins(cl)))
    F.save_figure(F.fig_open_loop_bode(frd.freq_hz, dict(zip(names, cl.L)), margins=m), out / "open_loop_bode.png")
    F.save_figure(F.fig_sensitivity(frd.freq_hz, dict(zip(names, cl.S))), out / "sensitivity.png")


@hdd.command("analyze")
@_controller_opt
@click.option("--cases", "cases_arg", default=None, help="Cases, e.g. 1,4,9 or 1-3 (default all 9).")
@click.option("--json", "json_path", default=None, type=click.Path(), help="Write the analysis as JSON.")
def analyze_cmd(controller_arg, cases_arg, json_path):
    """Stability (DSA, VCM only), margins, |S| peak and predicted 3σ(y_d) per disturbance, per case.

    GM: the phase crossing closest to 0 dB, PM: the gain crossing of smallest |PM| (python-control's
    ``stability_margins``), each with its frequency; disk: the balanced disk margin alpha and the
    gain (±dB) and phase (±deg) variations it allows. No prediction for an unstable DSA loop.

    A controller with an ``rro_learning`` table: the RRO term of the prediction is the learning's, and
    its convergence is checked (per harmonic on the FRD, and the exact per-revolution map, both actuators
    and PZT failed).

    \b
    Exit status: 0 every case stable with both actuators and with the PZT failed (and the table
    converging); 1 a loop is UNSTABLE (closed-loop eigenvalues) or the table diverges, after the table
    and the JSON are written; 2 bad input.
    """
    from ..hdd import analyze
    from ..io.files import check_output_file
    from ..io.jsonutil import write_json

    if json_path:
        check_output_file(json_path, "--json")
    cases = parse_cases(cases_arg)
    ctrl = load_controller_option(controller_arg)
    res = analyze(ctrl, cases=cases)
    learning = []
    if ctrl.rro_learning is not None:
        from ..hdd.rro_learning import learning_checks

        learning = learning_checks(ctrl)
    click.echo(f"{'case':>4} {'DSA':>8} {'VCMonly':>8} {'fc [Hz]':>8} {'PM [deg] @ Hz':>14} "
               f"{'GM [dB] @ Hz':>14} {'disk α':>6} {'±dB':>5} {'±deg':>5} {'|S|max dB':>9} {'at [Hz]':>8} "
               f"| predicted 3σ(y_d) [% Tp]: d_p, d_f, RRO, total")
    for a in res:
        m, p = a.margins, a.predicted_three_sigma
        pred = "unstable: no prediction" if p is None else f"{p.d_p:7.3f} {p.d_f:7.3f} {p.rro:7.3f} {p.total:7.3f}"
        click.echo(
            f"{a.case.number:>4} {_stab(a.stable_dsa):>8} {_stab(a.stable_vcm_only):>8} {m.crossover_hz:>8.0f} "
            f"{_at(m.phase_margin_deg, m.phase_margin_hz):>14} {_at(m.gain_margin_db, m.gain_margin_hz):>14} "
            f"{m.disk_margin:>6.3f} {m.disk_gain_margin_db:>5.2f} {m.disk_phase_margin_deg:>5.1f} "
            f"{m.peak_sensitivity_db:>9.2f} {m.peak_sensitivity_hz:>8.0f} | {pred}"
        )
    for c in learning:
        click.echo(f"check: {c.status.word:<10s} {c.name}: {c.detail}")
    if json_path:
        out = {"cases": [a.as_dict() for a in res]}
        if ctrl.rro_learning is not None:
            out["rro_learning"] = {"law": ctrl.rro_learning.to_dict(), "checks": [c.as_dict() for c in learning]}
        write_json(json_path, out)
    from ..errors import VerificationError

    unstable = [f"case {a.case.number} ({loop})" for a in res
                for loop, ok in (("DSA", a.stable_dsa), ("VCM only", a.stable_vcm_only)) if not ok]
    if unstable:
        raise VerificationError(f"the closed loop is unstable: {', '.join(unstable)}")
    bad = [c for c in learning if not c.passed]
    if bad:
        raise VerificationError(f"the controller's RRO learning does not converge: {bad[0].name} ({bad[0].detail})")


def _at(margin: float, freq_hz: float) -> str:
    """``"57.0 @ 2905"``; ``"∞"`` when there is no crossing (margin inf, frequency NaN)."""
    return "∞" if math.isnan(freq_hz) else f"{margin:.1f} @ {freq_hz:.0f}"


def _stab(flag: bool) -> str:
    return "stable" if flag else "UNSTABLE"
