"""``frdsynth identify``: an FRD with std from time-domain records."""

from __future__ import annotations

import time
from pathlib import Path

import click

from ..errors import ValidationError
from ..formatting import hz_band
from .app import IntAtLeast, main, say

_HELP = """Estimate frequency responses with their standard deviation from time-domain records.

\b
FILE...: one experiment per file (CSV with a header, .npz, MATLAB .mat v5/v7.3), named after the
file's stem; or a MATLAB iddata struct (one plant per experiment). Each experiment excites one
actuator: the one input (of those --input names) that varies; the others must be constant or not
recorded. Several actuators: repeat --input; the k-th file exciting each actuator makes plant k
(e.g. op1_vcm.mat op1_pzt.mat op2_vcm.mat op2_pzt.mat --input u_vcm --input u_pzt: plants op1, op2,
channels u_vcm, u_pzt; --channel vcm --channel pzt renames them).

\b
Periodic excitation (PRBS, multisine; --period, an iddata Period, or found in the input): the
average over whole periods after --drop-periods, std from the period-to-period spread. Otherwise
Welch's H1 with the std from the coherence. With --reference (closed loop) the estimate goes through
r, never Y/U. Writes the FRD (.npz: freq_hz, response, Ts, names, std, and periods or coherence),
read by 'frdsynth design --frd'.
"""


@main.command("identify", help=_HELP)
@click.argument("files", nargs=-1, required=True, metavar="FILE...")
@click.option("--input", "inputs", multiple=True, metavar="NAME",
              help="An input (actuator) signal's name (default: u; an iddata's every input). Repeat for several "
                   "actuators: one experiment (file) per actuator, the others quiet.")
@click.option("--output", default=None, metavar="NAME", help="The output signal's name (default: y; an iddata's only "
                                                             "output).")
@click.option("--reference", default=None, metavar="NAME",
              help="The reference excitation r added in a closed loop: estimate G through r (S_yr/S_ur, or the "
                   "periodic average locked to r).")
@click.option("--ts", "Ts", type=float, default=None,
              help="Sampling time in s (needed for CSV without a time column; checked against the files' own).")
@click.option("--period", type=IntAtLeast(2), default=None,
              help="The excitation's period in samples (default: the file's, else found in the excitation).")
@click.option("--no-period", is_flag=True, help="Welch estimate even for a periodic excitation.")
@click.option("--drop-periods", type=IntAtLeast(0), default=1, show_default=True,
              help="Whole periods dropped at the start for the transient.")
@click.option("--segment", type=IntAtLeast(16), default=None,
              help="Welch segment length in samples (default: the largest power of two giving at least 15 segments "
                   "at 50 % overlap).")
@click.option("--channel", "channels", multiple=True, metavar="NAME",
              help="The FRD's channel names, one per --input in its order (default: the inputs' names).")
@click.option("--merge", is_flag=True,
              help="All experiments of an actuator make one plant (periods or segments pooled), e.g. the "
                   "experiments of one iddata object.")
@click.option("--out", "out_file", required=True, help="The FRD file to write (.npz).")
@click.option("--report", "report_dir", default=None,
              help="Also write DIR/identify.html: Bode with +-2 sigma bands, coherence, input spectrum, records.")
def identify_cmd(files, inputs, output, reference, Ts, period, no_period, drop_periods, segment, channels, merge,
                 out_file, report_dir):
    from ..identify import IdentifySettings, SignalNames, identify, read_records
    from ..io.files import check_output_dir, check_output_file
    from ..io.frd_files import write_npz

    if Path(out_file).suffix.lower() != ".npz":
        raise ValidationError(f"--out {out_file}: an identified FRD is written as .npz (freq_hz, response, Ts, names, "
                              "std); name a .npz file")
    check_output_file(out_file, "--out")
    if report_dir is not None:
        check_output_dir(report_dir, "--report")
    if channels and inputs and len(channels) != len(inputs):
        raise ValidationError(f"{len(channels)} --channel name(s) for {len(inputs)} --input(s): give one per input")
    settings = IdentifySettings(period=period, periodic=not no_period, drop_periods=drop_periods, segment=segment,
                                merge=merge, inputs=tuple(inputs) or None, channels=tuple(channels) or None)
    records = read_records(files, names=SignalNames(tuple(inputs) or None, output, reference), Ts=Ts)
    result = identify(records, settings)
    for e in result.estimates:
        say(_describe(e, result.frd.Ts), result=True)
    for note in result.notes:
        say(f"note: {note}")
    frd = result.frd
    write_npz(frd, out_file, extra=result.extra_arrays())
    extra = "periods" if result.method == "periodic" else "coherence"
    say(f"wrote {out_file} ({frd.n_plants} plant(s) x {frd.n_channels} channel(s) x {frd.omega.size} frequencies "
        f"{hz_band(frd.freq_hz[0], frd.freq_hz[-1], 4)}; std and {extra})")
    if report_dir is not None:
        from ..report.identify import render_identify_report

        t0 = time.perf_counter()
        path = render_identify_report(result, records, report_dir)
        say(f"wrote {path} ({time.perf_counter() - t0:.1f} s)")


def _describe(e, Ts: float) -> str:
    """One line per plant and channel: how it was estimated and how uncertain it is."""
    import numpy as np

    rel = np.median(e.std / np.maximum(np.abs(e.G), 1e-300)) * 100
    head = (f"{e.plant}, channel {e.channel}" + (f" (input {e.input_name})" if e.input_name != e.channel else "")
            + (" through the reference" if e.closed_loop else ""))
    if e.method == "periodic":
        how = (f"periodic, period {e.period} samples ({e.period * Ts:.4g} s, {e.period_source}), {e.periods} periods "
               f"averaged after dropping {e.periods_dropped} per record")
    else:
        how = (f"Welch, segments of {e.segment} samples ({e.segment * Ts:.4g} s), {e.segments} at 50 % overlap, "
               f"n_d = {e.n_d:.1f}")
    return (f"{head}: {how}; {e.freq_hz.size} excited bins {hz_band(e.freq_hz[0], e.freq_hz[-1], 4)}, median std "
            f"{rel:.2g} % of |G|")
