"""The benchmark's figures in its part of the report (:mod:`.hdd_sections`) and ``frdsynth hdd simulate
--plots``: per-case scores against references, the position traces and their envelopes over the scoring
window, the RRO-learning table. Laid out as every report figure (:mod:`.layout`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .layout import (
    MIN_FONT_PT,
    SUPTITLE_IN,
    TITLE_IN,
    TRACE_BINS,
    Grid,
    axes_title,
    cycle_color,
    decimate,
    finish,
    new_figure,
    stacked_axes,
)

def fig_case_bars(case_labels, three_sigma_pct, max_abs_ycp_nm, *, stroke_limit_nm: float = 50.0,
                  reference=None, title: str = "Per-case scores") -> Figure:
    """Bars of 3 sigma(y_c) [% Tp] and max |y_cp| [nm] per case; ``reference``: optional
    (three_sigma_pct, max_abs_ycp_nm) sequences drawn as markers."""
    fig, (ax1, ax2), _ = stacked_axes(2, size=(8.0, 5.5))
    x = np.arange(len(case_labels))
    ax1.bar(x, three_sigma_pct, color="C0")
    ax2.bar(x, max_abs_ycp_nm, color="C1")
    ax2.axhline(stroke_limit_nm, color="r", ls="--", lw=0.8, label="stroke limit")
    if reference is not None:
        ax1.plot(x, reference[0], "kx", label="reference")
        ax2.plot(x, reference[1], "kx", label="reference")
        ax1.legend(fontsize=MIN_FONT_PT)
    ax2.legend(fontsize=MIN_FONT_PT)
    ax1.set_ylabel("3σ(y_c) [% Tp]")
    ax2.set_ylabel("max |y_cp| [nm]")
    ax2.set_xticks(x, [str(c) for c in case_labels])
    ax2.set_xlabel("case")
    axes_title(ax1, title)
    for ax in (ax1, ax2):
        ax.grid(True, axis="y", alpha=0.3)
    return finish(fig)


def fig_score_comparison(case_numbers, series, *, stroke_limit_nm: float = 50.0,
                         title: str = "Per-case scores") -> Figure:
    """max |y_cp| [nm] (left) and 3 sigma(y_c) [% Tp] (right) per case for several controllers.

    ``series`` maps a label to ``(three_sigma_pct, max_abs_ycp_nm)`` sequences aligned with
    ``case_numbers`` (NaN where a value is missing); the PZT stroke limit is drawn as a red line.
    """
    fig = new_figure((11.0, 4.2))
    grid = Grid(fig, 1, 2, left=0.75, top=SUPTITLE_IN)
    ax_p, ax_c = grid.subplots()
    x = np.asarray(case_numbers)
    markers = ["o", "s", "^", "D", "v"]
    n = max(len(series), 1)
    for i, (label, (sigma, ycp)) in enumerate(series.items()):
        dx = (i - (n - 1) / 2) * 0.12
        style = {"marker": markers[i % 5], "ls": "none", "color": cycle_color(i), "ms": 6, "label": label}
        ax_p.plot(x + dx, ycp, **style)
        ax_c.plot(x + dx, sigma, **style)
    ax_p.axhline(stroke_limit_nm, color="r", ls="--", lw=1.0, label=f"stroke limit {stroke_limit_nm:g} nm")
    ax_p.set_ylim(0, stroke_limit_nm * 1.12)
    top = max((np.nanmax(np.asarray(s, dtype=float)) for s, _ in series.values()
               if np.isfinite(np.asarray(s, dtype=float)).any()), default=1.0)
    ax_c.set_ylim(0, top * 1.15)
    axes_title(ax_p, "max |y_cp|", fontsize=10)
    axes_title(ax_c, "3σ(y_c)", fontsize=10)
    ax_p.set_ylabel("[nm]")
    ax_c.set_ylabel("[% track pitch]")
    for ax in (ax_p, ax_c):
        ax.set_xticks(x)
        ax.set_xlabel("case")
        ax.grid(True, alpha=0.3)
    grid.legend_below(*ax_p.get_legend_handles_labels())
    fig.suptitle(title, fontsize=11)
    return finish(fig)


def fig_position_traces(t, y_cp_by_case, y_c_by_case, *, stroke_limit_nm: float = 50.0,
                        track_pitch_nm: float | None = None, title: str = "Time traces") -> Figure:
    """Overlaid traces of y_cp (top) and y_c (bottom), label -> values in nm on ``t`` (s).

    The stroke limit (+-``stroke_limit_nm``) is drawn dashed on the y_cp panel; when ``track_pitch_nm``
    is given, a right axis shows y_c in % of the track pitch. The cases are named below the axes.
    """
    fig, (ax_p, ax_c), grid = stacked_axes(2, size=(11.0, 6.0), top=TITLE_IN[11], right=0.75 if track_pitch_nm else 0.3)
    # about a point per pixel column: the extremes of 1000 bins over the ~940 pixels of the axes
    for i, (label, y) in enumerate(y_cp_by_case.items()):
        ax_p.plot(*decimate(t, y, TRACE_BINS), color=cycle_color(i), lw=0.5, label=label)
    for i, (label, y) in enumerate(y_c_by_case.items()):
        ax_c.plot(*decimate(t, y, TRACE_BINS), color=cycle_color(i), lw=0.5)
    for sgn in (-1, 1):
        ax_p.axhline(sgn * stroke_limit_nm, color="r", ls="--", lw=1.0)
    ax_p.set_ylabel("y_cp [nm]")
    ax_c.set_ylabel("y_c [nm]")
    if track_pitch_nm:
        sec = ax_c.secondary_yaxis("right", functions=(lambda v: v / track_pitch_nm * 100,
                                                        lambda p: p * track_pitch_nm / 100))
        sec.set_ylabel("[% Tp]")
    ax_c.set_xlabel("time [s]")
    axes_title(ax_p, title, fontsize=11)
    for ax in (ax_p, ax_c):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(t[0], t[-1])
    grid.legend_below(*ax_p.get_legend_handles_labels(), ncol=min(len(y_cp_by_case), 9))
    return finish(fig)


def fig_learning(revolutions, update_rms: Mapping[str, np.ndarray], table_nm, reference_nm=None, *,
                 title: str = "RRO-learning table") -> Figure:
    """Left: the RMS of the table's update per revolution (log scale), one line per case; right: the
    table after the last revolution and, dashed, the reference it should approach (when known)."""
    fig, axes, _ = stacked_axes(2, sharex=False, size=(9.0, 6.2), left=1.0, right=0.2, top=TITLE_IN[11])
    ax, bx = axes
    for i, (label, v) in enumerate(update_rms.items()):
        v = np.asarray(v, dtype=float)
        ok = v > 0
        ax.semilogy(np.asarray(revolutions)[ok], v[ok], lw=0.9, color=cycle_color(i), label=label)
    ax.set_xlabel("revolution")
    ax.set_ylabel("RMS update [nm]")
    axes_title(ax, title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    if len(update_rms) <= 3:
        ax.legend(fontsize=MIN_FONT_PT)
    sector = np.arange(np.asarray(table_nm).size)
    bx.plot(sector, table_nm, lw=0.9, color="C0", label="table during the last revolution")
    if reference_nm is not None:
        bx.plot(sector, reference_nm, "--", lw=0.9, color="C3", label="RRO at the learned harmonics")
    bx.set_xlabel("sector (sample within the revolution)")
    bx.set_ylabel("table [nm]")
    bx.grid(True, alpha=0.3)
    bx.legend(fontsize=MIN_FONT_PT)
    return finish(fig)


def _envelope(t, y, n_bins: int):
    """Per-bin minimum and maximum of ``y`` (on ``t``) in ``n_bins`` equal bins: the band a raw trace of
    10^6 samples fills at screen resolution, at 2 n_bins points."""
    n = (y.size // n_bins) * n_bins
    yb = y[:n].reshape(n_bins, -1)
    return t[:n].reshape(n_bins, -1)[:, 0], yb.min(axis=1), yb.max(axis=1)


def fig_case_envelopes(t, y_cp_by_case, y_c_by_case, *, stroke_limit_nm: float = 50.0,
                       subtitles=None, n_bins: int = 600, ncols: int = 3, scale: float = 1.0,
                       title: str = "Traces over the scoring window") -> Figure:
    """Small multiples, one panel per case: the min/max band of y_cp (orange) and y_c (blue) in nm over
    ``t`` (s), the +-stroke limit dashed red; ``subtitles``: optional label -> panel title; ``scale``
    (> 0): the factor from the traces' unit to nm (1e9 for m), applied to the bands, not the traces."""
    labels = list(y_cp_by_case)
    nrows = -(-len(labels) // ncols)
    fig = new_figure((11.0, 2.6 * nrows + 0.8))
    # titles of two 9 pt lines above each row; between the columns no y tick labels (shared), but the x
    # tick labels at the ends of two neighbouring axes
    grid = Grid(fig, nrows, ncols, left=0.75, top=0.78, hspace=0.48, wspace=0.32)
    axes = grid.subplots(len(labels), sharex=True, sharey=True)
    t = np.asarray(t)
    for ax, label in zip(axes, labels):
        # y_c on top: it is usually the narrower band
        for y, color, name in ((y_cp_by_case[label], "C1", "y_cp"), (y_c_by_case[label], "C0", "y_c")):
            tb, lo, hi = _envelope(t, np.asarray(y), n_bins)
            ax.fill_between(tb, scale * lo, scale * hi, color=color, alpha=0.7, lw=0, label=name)
        for sgn in (-1, 1):
            ax.axhline(sgn * stroke_limit_nm, color="r", ls="--", lw=0.8)
        axes_title(ax, subtitles.get(label, label) if subtitles else label, fontsize=MIN_FONT_PT)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=MIN_FONT_PT)
    axes[0].set_ylim(-1.2 * stroke_limit_nm, 1.2 * stroke_limit_nm)
    axes[0].set_xlim(t[0], t[-1])
    for ax in axes[max(len(labels) - ncols, 0):]:  # the lowest axes of each column
        ax.set_xlabel("time [s]", fontsize=MIN_FONT_PT)
    for ax in axes[::ncols]:
        ax.set_ylabel("[nm]", fontsize=MIN_FONT_PT)
    handles, names = axes[0].get_legend_handles_labels()
    handles.append(Line2D([], [], color="r", ls="--", lw=0.8))
    names.append(f"±{stroke_limit_nm:g} nm stroke limit")
    grid.legend_below(handles, names, ncol=3, x_labels=0.5)
    fig.suptitle(title, fontsize=11)
    return finish(fig)
