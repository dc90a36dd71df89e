"""The self-contained HTML page of an identification (``frdsynth identify --report DIR``).

Per channel: the Bode plot of every plant with its +-2 sigma band (the disk of radius 2 std around each
point: magnitude |G| +- 2 std, phase +- asin(2 std/|G|), the whole circle where the disk holds 0), the
coherence (Welch), the excitation's spectrum with its excited bins; then the records (decimated to what
the figure resolves), the settings and how each estimate was made. Figures are embedded PNG (the style
and the helpers of :mod:`.layout`); no text is smaller than 9 pt; the page loads nothing from outside.
"""

from __future__ import annotations

from datetime import UTC, datetime
from html import escape
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .. import __version__
from ..io.files import atomic_write_text
from .layout import (TRACE_BINS, axes_title, bode_labels, cycle_color, db, decimate, finish, mag_axis, phase_axis,
                     stacked_axes)
from .markup import CSS, fmt, img, table

REPORT_FILE = "identify.html"
BAND_SIGMA = 2.0
# the phase is unwrapped only across points known to about 15 deg (std <= |G|/4); noisier points take
# the branch nearest the last such point
PHASE_TRACK = 0.25


def banded_phase_deg(G, informative) -> np.ndarray:
    """The phase of ``G`` (N,) in deg, unwrapped across the ``informative`` points; a point whose phase is
    unknown takes the branch nearest the last informative one, so that noise there does not carry the
    curve away by multiples of 360 deg. The first point lies in (-360, 0]."""
    wrapped = np.degrees(np.angle(G))
    out = np.empty_like(wrapped)
    ref = None
    for k, ph in enumerate(wrapped):
        out[k] = ph if ref is None else ph + 360.0 * np.round((ref - ph) / 360.0)
        if informative[k] or ref is None:
            ref = out[k]
    return out - 360.0 * np.ceil(out[0] / 360.0)


def fig_bode_bands(freq_hz, G, std, labels, *, title: str):
    """Magnitude (dB) and unwrapped phase (deg) of ``G`` (plants, N) on ``freq_hz`` (Hz), each with its
    band of +-:data:`BAND_SIGMA` ``std`` (plants, N)."""
    fig, (ax_m, ax_p), grid = stacked_axes(2, size=(9.0, 7.0))
    f = np.asarray(freq_hz, dtype=float)
    mags, phases, bands, known = [], [], [], []
    for i, label in enumerate(labels):
        mag, radius = np.abs(G[i]), BAND_SIGMA * std[i]
        # where the disk holds 0, the magnitude has no lower bound and the phase is unknown
        inside = radius < mag
        known.append(inside)
        mags.append(db(G[i]))
        phases.append(banded_phase_deg(G[i], std[i] <= PHASE_TRACK * mag))
        ax_m.semilogx(f, mags[-1], color=cycle_color(i), lw=0.9, label=label)
        ax_p.semilogx(f, phases[-1], color=cycle_color(i), lw=0.9)
        half = np.where(inside, np.degrees(np.arcsin(np.minimum(radius / np.maximum(mag, 1e-300), 1.0))), 180.0)
        bands.append((np.where(inside, db(np.maximum(mag - radius, 1e-300)), -np.inf), db(mag + radius)))
        ax_p.fill_between(f, phases[-1] - half, phases[-1] + half, color=cycle_color(i), alpha=0.2, lw=0)
    mag_axis(ax_m, mags)
    bottom = ax_m.get_ylim()[0]
    for i, (lo, hi) in enumerate(bands):
        ax_m.fill_between(f, np.maximum(lo, bottom), hi, color=cycle_color(i), alpha=0.2, lw=0)
    ax_m.set_ylim(bottom, max(ax_m.get_ylim()[1], float(np.max([np.max(hi) for _, hi in bands]))))
    phase_axis(ax_p, phases, critical=False, relevant=known)
    bode_labels(ax_m, ax_p, ("|G| [dB]", "∠G [deg] (unwrapped)"), title, freq_hz=f)
    handles, names = ax_m.get_legend_handles_labels()
    grid.legend_below(handles + [Patch(color="0.5", alpha=0.3, lw=0)], names + [f"±{BAND_SIGMA:g}σ band"],
                      ncol=min(len(names) + 1, 5))
    return finish(fig)


def fig_coherence(freq_hz, coherence, labels, *, title: str):
    """gamma^2 (plants, N) on ``freq_hz`` (Hz)."""
    fig, (ax,), grid = stacked_axes(1, size=(9.0, 4.0))
    for i, label in enumerate(labels):
        ax.semilogx(freq_hz, coherence[i], color=cycle_color(i), lw=0.9, label=label)
    ax.set_ylim(0, 1.05)
    ax.set_xlim(freq_hz[0], freq_hz[-1])
    ax.set_ylabel("coherence γ²")
    ax.set_xlabel("frequency [Hz]")
    ax.grid(True, which="both", alpha=0.3)
    axes_title(ax, title)
    grid.legend_below(*ax.get_legend_handles_labels(), ncol=min(len(labels), 5))
    return finish(fig)


def fig_excitation(estimates, *, title: str):
    """The excitation's power per bin (dB re its largest) of each estimate; bins that are not excited
    as grey crosses."""
    fig, (ax,), grid = stacked_axes(1, size=(9.0, 4.2))
    lows = []
    for i, e in enumerate(estimates):
        rel = 10 * np.log10(np.maximum(e.power / e.power.max(), 1e-30))
        lows.append(rel[e.excited].min())
        ax.semilogx(e.freq_hz_all, rel, color=cycle_color(i), lw=0.8, marker="." if e.power.size <= 600 else None,
                    ms=3, label=e.plant)
        if not e.excited.all():
            ax.semilogx(e.freq_hz_all[~e.excited], np.maximum(rel[~e.excited], min(lows) - 20), "x", color="0.45",
                        ms=3, ls="none")
    handles, names = ax.get_legend_handles_labels()
    if any(not e.excited.all() for e in estimates):
        handles.append(Line2D([], [], marker="x", color="0.45", ls="none"))
        names.append("not excited (noise only)")
    ax.set_ylim(min(lows) - 25, 5)
    ax.set_xlim(estimates[0].freq_hz_all[0], estimates[0].freq_hz_all[-1])
    ax.set_ylabel("power [dB re largest]")
    ax.set_xlabel("frequency [Hz]")
    ax.grid(True, which="both", alpha=0.3)
    axes_title(ax, title)
    grid.legend_below(handles, names, ncol=min(len(names), 5))
    return finish(fig)


def fig_records(records, *, title: str):
    """The records' input(s), output and reference against time (s), each reduced to the extremes of
    :data:`.layout.TRACE_BINS` bins."""
    rows = ["input", "output"] + (["reference r"] if any(r.r is not None for r in records) else [])
    fig, axes, grid = stacked_axes(len(rows), size=(9.0, 1.9 * len(rows) + 1.6), left=1.0)
    for i, rec in enumerate(records):
        t = np.arange(rec.n_samples) * rec.Ts
        signals = [rec.inputs[:, j] for j in range(rec.inputs.shape[1])], [rec.y], [rec.r] if rec.r is not None else []
        for ax, group in zip(axes, signals):
            for x in group:
                ax.plot(*decimate(t, x, TRACE_BINS), color=cycle_color(i), lw=0.5,
                        label=rec.name if ax is axes[0] and x is group[0] else None)
    for ax, name in zip(axes, rows):
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    axes_title(axes[0], title)
    grid.legend_below(*axes[0].get_legend_handles_labels(), ncol=min(len(records), 5))
    return finish(fig)


def _how(e) -> str:
    if e.method == "periodic":
        return (f"periodic: period {e.period} samples ({escape(str(e.period_source))}), {e.periods} periods averaged, "
                f"{e.periods_dropped} dropped per record")
    return f"Welch: {e.segments} segments of {e.segment} samples, 50 % overlap, n_d = {e.n_d:.1f}"


def _estimates_table(result) -> str:
    rows = []
    for e in result.estimates:
        rel = e.std / np.maximum(np.abs(e.G), 1e-300) * 100
        rows.append([escape(e.plant), escape(e.channel), escape(e.input_name),
                     escape("; ".join(e.sources)), "through r" if e.closed_loop else "open loop", _how(e),
                     str(e.freq_hz.size), f"{fmt(e.freq_hz[0], '.4g')} – {fmt(e.freq_hz[-1], '.4g')}",
                     fmt(float(np.median(rel)), ".2g"), fmt(float(np.max(rel)), ".3g")])
    return table(["plant", "channel", "input", "records", "loop", "estimate", "bins", "band [Hz]",
                  "median std [% of |G|]", "largest std [% of |G|]"], rows, left=6)


def _settings_table(result) -> str:
    s = result.settings
    rows = [["period", "found in the excitation, or the file's" if s.period is None else f"{s.period} samples"],
            ["periodic estimate", "yes, when periodic" if s.periodic else "no (--no-period): Welch"],
            ["transient periods dropped", str(s.drop_periods)],
            ["Welch segment", "default" if s.segment is None else f"{s.segment} samples"],
            ["merge", "yes" if s.merge else "no"],
            ["sampling time", f"{result.frd.Ts:g} s"],
            ["FRD", f"{result.frd.n_plants} plant(s) x {result.frd.n_channels} channel(s) x {result.frd.omega.size} "
                    f"frequencies"]]
    return table(None, [[escape(a), escape(b)] for a, b in rows], left=2)


def _page(result, records, *, dpi: int, now: datetime) -> str:
    frd = result.frd
    parts = [f"<h2>Estimates</h2>{_estimates_table(result)}",
             "<p class=meta>std: the standard deviation of the complex value (E|Ĝ − G|² = std²); periodic: from "
             "the "
             "period-to-period spread, std(G_m)/√M with M − 1 degrees of freedom; Welch: from the coherence, "
             "|Ĝ| √(1 − γ²)/(|γ| √n_d).</p>"]
    if result.notes:
        parts.append("<ul>" + "".join(f"<li>{escape(n)}</li>" for n in result.notes) + "</ul>")
    for j, ch in enumerate(frd.channel_names):
        ests = [e for e in result.estimates if e.channel == ch]
        parts.append(f"<h2>Channel {escape(ch)}</h2>")
        parts.append(img(fig_bode_bands(frd.freq_hz, frd.response[:, j], frd.std[:, j], frd.plant_names,
                                        title=f"Identified G, channel {ch}, with ±{BAND_SIGMA:g}σ"),
                         "bode with bands", f"Magnitude and phase of the {frd.omega.size} estimated points per plant "
                         f"(lines through the points), shaded: the disk of radius {BAND_SIGMA:g} std around each "
                         "point (where it holds 0, the phase is unknown and the band spans it all).", dpi=dpi))
        if result.coherence is not None:
            parts.append(img(fig_coherence(frd.freq_hz, result.coherence[:, j], frd.plant_names,
                                           title=f"Coherence, channel {ch}"), "coherence",
                             "γ² of the Welch estimate (through r in a closed loop): 1 where the output is explained "
                             "by the excitation, 0 where it is noise.", dpi=dpi))
        parts.append(img(fig_excitation(ests, title=f"Excitation spectrum, channel {ch}"), "excitation spectrum",
                         "Power of the excitation (r in a closed loop, else the input) on every bin of the "
                         + ("period" if result.method == "periodic" else "segment")
                         + "; the FRD holds the excited bins common to all experiments.", dpi=dpi))
    parts.append("<h2>Records</h2>")
    parts.append(img(fig_records(records, title="Records"), "records",
                     f"The {len(records)} record(s), each reduced to the smallest and largest value of "
                     f"{TRACE_BINS} time bins.", dpi=dpi))
    parts.append(f"<h2>Settings</h2>{_settings_table(result)}")
    meta = f"generated {now.strftime('%Y-%m-%d %H:%M UTC')} by frdsynth {escape(__version__)}"
    return ("<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8><title>frdsynth identification</title>"
            f"<style>{CSS}</style></head><body><h1>frdsynth identification</h1><p class=meta>{meta}</p>"
            + "".join(parts) + "</body></html>\n")


def render_identify_report(result, records, out_dir, *, dpi: int = 100, now: datetime | None = None) -> Path:
    """Write ``out_dir/identify.html`` for an identification and return its path.

    Parameters
    ----------
    result : frdsynth.identify.Identification
    records : list of frdsynth.identify.Record
        The records it was made from (drawn decimated).
    out_dir : path
        Created if missing.
    dpi : int
        Resolution of the embedded figures.
    now : datetime, optional
        Time stamp printed (default: the current UTC time).
    """
    page = _page(result, records, dpi=dpi, now=now or datetime.now(UTC))
    path = Path(out_dir) / REPORT_FILE
    atomic_write_text(path, page)
    return path
