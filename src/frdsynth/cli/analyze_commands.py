"""``frdsynth analyze``: a controller on your own measured FRD, plant by plant (computed by
:mod:`frdsynth.verify.controller`: margins, and stability by the winding number with the data's pole
count). Margins of a loop that is not known to be stable are printed, but never called stability margins.
The exit status is that of the stability checks, as for ``frdsynth design``: 1 when one failed, 3 when
none failed but one is unverified.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import click

from ..formatting import hz
from .app import allow_pickle_option, conclude, main, map_channels_option, parse_channel_map

if TYPE_CHECKING:  # imported in the command: the package's modules load NumPy, which --help does not need
    from ..controller import Controller
    from ..frd import FRD
    from ..verify.controller import PlantAnalysis

FORMAT = "frdsynth.analysis/1"
# words of the table for a loop's stability status (CheckStatus values)
_WORD = {"passed": "stable", "failed": "UNSTABLE", "unverified": "unverified"}
PLOTS = ("loop_bode", "sensitivity", "nyquist")
# paths checked by the readers and writers (one-line messages of their own); click.Path for shell completion
_FILE = click.Path()


# ---------------------------------------------------------------------------------------------- printing
def _at(margin: float, freq_hz: float) -> str:
    """``"57.0 @ 2905"``, ``"77.1 @ 0.614"``; ``"∞"`` when there is no crossing."""
    return "∞" if math.isnan(freq_hz) else f"{margin:.1f} @ {hz(freq_hz)}"


def _table(results: list[PlantAnalysis]) -> list[str]:
    width = max(8, *(len(r.plant) for r in results))
    subsets = results[0].subsets
    head = ", ".join("+".join(s) if i == 0 else f"{s[0]} alone" for i, s in enumerate(subsets))
    header = (f"{'plant':<{width}} {'fc [Hz]':>8} {'PM [deg] @ Hz':>14} {'GM [dB] @ Hz':>14} {'disk α':>6} "
              f"{'±dB':>5} {'±deg':>5} {'|S|max dB':>9} {'at [Hz]':>8}  closed loop ({head})")
    lines = [header]
    for r in results:
        m = r.margins
        fc = "none" if math.isnan(m.crossover_hz) else hz(m.crossover_hz)
        words = ", ".join(_WORD[c.status.value] for c in r.stability)
        if r.status.value == "failed":
            words += "; loop unstable: these are no stability margins"
        elif r.status.value == "unverified":
            words += "; stability unverified: these may be no stability margins"
        lines.append(
            f"{r.plant:<{width}} {fc:>8} {_at(m.phase_margin_deg, m.phase_margin_hz):>14} "
            f"{_at(m.gain_margin_db, m.gain_margin_hz):>14} {m.disk_margin:>6.3f} {m.disk_gain_margin_db:>5.2f} "
            f"{m.disk_phase_margin_deg:>5.1f} {m.peak_sensitivity_db:>9.2f} {hz(m.peak_sensitivity_hz):>8}  {words}"
        )
    return lines


def _crossings(r: PlantAnalysis) -> str:
    gain = ", ".join(f"{hz(c.freq_hz)} Hz (PM {c.margin:.1f}°)" for c in r.margins.gain_crossings) or "none"
    phase = ", ".join(f"{hz(c.freq_hz)} Hz (GM {c.margin:.1f} dB)" for c in r.margins.phase_crossings) or "none"
    return f"{r.plant}: gain crossings {gain}; phase crossings {phase}"


def _write_plots(out: Path, frd: FRD, controller: Controller, results: list[PlantAnalysis]) -> list[Path]:
    from ..analysis import closed_loop
    from ..report import figures as F

    cl = closed_loop(frd, controller)
    labels = [r.plant + ("" if r.status.value == "passed" else f" ({_WORD[r.status.value].lower()} loop)")
              for r in results]
    L = dict(zip(labels, cl.L))
    figures = {
        "loop_bode": F.fig_loop_bode(frd.freq_hz, L, margins={k: r.margins for k, r in zip(labels, results)},
                                     title="Open loop L (every channel acting)"),
        "sensitivity": F.fig_sensitivity(frd.freq_hz, dict(zip(labels, cl.S)), title="Sensitivity |S|"),
        "nyquist": F.fig_nyquist(L, title="Nyquist plot of L (every channel acting)"),
    }
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in PLOTS:
        for suffix in (".png", ".svg"):
            F.save_figure(figures[name], out / f"{name}{suffix}")
            written.append(out / f"{name}{suffix}")
    return written


@main.command("analyze")
@click.option("--frd", "frd_files", multiple=True, required=True, type=_FILE,
              help="FRD file(s): CSV (one per plant), .npz, .mat, .pkl (python-control, with --allow-pickle); "
                   "--frd a.csv b.csv ... or repeated.")
@click.argument("more_frd", nargs=-1, type=_FILE)
@allow_pickle_option
@click.option("--controller", "controller_file", required=True, type=_FILE,
              help="The controller: a frdsynth.controller/1 JSON file (any of its forms, any order).")
@map_channels_option("controller's")
@click.option("--ts", "Ts", type=float, default=None,
              help="Sampling time in s (default for CSV: the controller's; checked against the files' own Ts).")
@click.option("--json", "json_path", default=None, type=_FILE,
              help="Write the analysis as JSON (format frdsynth.analysis/1).")
@click.option("--plots", "plots_dir", default=None, type=click.Path(),
              help="Write loop_bode, sensitivity and nyquist figures (PNG and SVG) into this directory.")
def analyze_cmd(frd_files, more_frd, allow_pickle, controller_file, map_channels, Ts, json_path, plots_dir):
    """Margins, |S| peak and closed-loop stability of a controller on measured FRD, per plant.

    Margins of the loop with every channel acting, on the measured grid: crossover, PM at the gain
    crossing of smallest |PM| and GM at the phase crossing closest to 0 dB (python-control's
    stability_margins), each with its frequency; every crossing; the balanced disk margin alpha and the
    gain (±dB) and phase (±deg) variations it allows; the peak of |S|. Stability: the winding number of
    P~ with the plant's own pole count at z = 1 from its data, with every channel acting and with each
    channel alone; stable, UNSTABLE, or unverified when the data cannot decide (the reason is printed).
    Exit status 1 when a check failed, 3 when none failed but one is unverified.
    """
    from ..io.controller_json import load_controller
    from ..io.files import check_output_dir, check_output_file
    from ..io.frd_files import read_frd
    from ..io.jsonutil import write_json
    from ..verify import Verification
    from ..verify.controller import analyze_frd, match_channels

    if json_path:
        check_output_file(json_path, "--json")
    if plots_dir:
        check_output_dir(plots_dir, "--plots")
    channel_map = parse_channel_map(map_channels)
    files = [*frd_files, *more_frd]
    controller = load_controller(controller_file)
    if Ts is None and any(Path(f).suffix.lower() in (".csv", ".txt") for f in files):
        Ts = controller.Ts
    frd = read_frd(files if len(files) > 1 else files[0], Ts=Ts, allow_pickle=allow_pickle)
    controller, note = match_channels(controller, frd, channel_map)
    if note:
        click.echo(note)
    results = analyze_frd(frd, controller)
    for line in _table(results):
        click.echo(line)
    for r in results:
        click.echo(_crossings(r))
    for r in results:
        for c in r.stability:
            click.echo(f"check: {c.status.word:<10s} {c.name}: {c.detail}")
    if json_path:
        write_json(json_path, {
            "format": FORMAT,
            "controller": str(controller_file),
            "frd": [str(f) for f in files],
            "Ts": frd.Ts,
            "channels": list(frd.channel_names),
            "plants": [r.as_dict() for r in results],
            "stability": [{"plant": r.plant, "channels": list(s), **c.as_dict()}
                          for r in results for s, c in zip(r.subsets, r.stability)],
        })
        click.echo(f"wrote {json_path}")
    if plots_dir:
        written = _write_plots(Path(plots_dir), frd, controller, results)
        click.echo(f"wrote {len(written)} figures to {plots_dir} ({', '.join(p.name for p in written)})")
    conclude(Verification(tuple(c for r in results for c in r.stability)), "the controller")
