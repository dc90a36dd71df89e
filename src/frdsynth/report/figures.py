"""Matplotlib figures of frequency responses, Nyquist plots, spectra, traces, closed-loop maps and iteration
histories: what the report of any design and the command line draw.

Each function takes plain arrays or result objects and returns a ``matplotlib.figure.Figure`` (Agg
backend, no pyplot state), so that callers can save it or embed it in an HTML report, laid out by
:mod:`.layout`. Legends with more than a few entries sit below the axes, where they hide no curve. Phases
are unwrapped and their axes scaled to the data. The benchmark's own figures are in :mod:`.hdd_figures`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..formatting import hz
from .layout import (
    MIN_FONT_PT,
    ROW_GAP_IN,
    SUPTITLE_IN,
    TITLE_IN,
    Grid,
    axes_title,
    bode_labels,
    cycle_color,
    db,
    decimate_log,
    finish,
    mag_axis,
    new_figure,
    phase_axis,
    stacked_axes,
)

# below this loop gain (dB) the phase decides no margin worth knowing (a gain margin above 40 dB) and
# measured phase is often noise: the phase axis of a loop is scaled to the frequencies above it
RELEVANT_LOOP_GAIN_DB = -40.0
# dashed styles of bounds (1/|W|), distinct from the solid plant curves and from each other
_BOUND_STYLES = (("k", (0, (6, 2))), ("navy", (0, (3, 1.5))), ("darkred", (0, (8, 2, 1.5, 2))),
                 ("darkgreen", (0, (2, 1.5))), ("purple", (0, (8, 3))))


def _margin_text(m) -> str:
    """Legend text of a :class:`frdsynth.analysis.Margins`: crossover, PM and GM with their frequencies,
    disk margin; "none" for a margin without crossing."""
    def at(value, freq_hz, unit):
        return f"{value:.1f}{unit} @ {hz(freq_hz)} Hz" if np.isfinite(freq_hz) else "none"
    fc = f"{hz(m.crossover_hz)} Hz" if np.isfinite(m.crossover_hz) else "none"
    return (f"fc {fc}, PM {at(m.phase_margin_deg, m.phase_margin_hz, '°')}, "
            f"GM {at(m.gain_margin_db, m.gain_margin_hz, ' dB')}, disk α {m.disk_margin:.2f}")


def unwrapped_phase_deg(H, freq_hz, *, at_hz: float | None = None, lowest: float = -360.0) -> np.ndarray:
    """The continuous phase of ``H`` (N,) in deg, shifted by a multiple of 360 deg so that at ``at_hz``
    (default: the first frequency of ``freq_hz``, Hz) it lies in (``lowest``, ``lowest`` + 360]. A
    wrapped phase would jump by 360 deg at each -180 deg passage and hide the phase crossings."""
    phase = np.degrees(np.unwrap(np.angle(H)))
    f = np.asarray(freq_hz, dtype=float)
    ref = phase[0] if at_hz is None or not np.isfinite(at_hz) else np.interp(np.log(at_hz), np.log(f), phase)
    return phase - 360.0 * math.ceil((ref - lowest - 360.0) / 360.0)


def std_band(H, std, k: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The band of every response within ``k`` standard deviations of ``H`` (a disk of radius k std around
    each point): its magnitude range in dB, (lower, upper), and its phase half-width in deg (180 where the
    disk holds 0, which leaves the phase undetermined; the lower magnitude is then -inf)."""
    H = np.asarray(H)
    r = k * np.asarray(std, dtype=float)
    mag = np.abs(H)
    lower = np.where(r < mag, db(mag - np.minimum(r, mag)), -np.inf)
    half = np.where(r < mag, np.degrees(np.arcsin(np.clip(r / np.where(mag > 0, mag, 1.0), 0.0, 1.0))), 180.0)
    return lower, db(mag + r), half


def fig_plant_bode(frd, *, title: str = "Plant frequency responses", sigma: float = 2.0) -> Figure:
    """Magnitude (dB) and unwrapped phase (deg, in (-360, 0] at the first frequency: a double integrator
    starts at -180 deg) of every plant and channel of an :class:`frdsynth.FRD`; when the data carry a
    ``std``, shaded bands hold every response within ``sigma`` standard deviations (:func:`std_band`)."""
    fig, (ax_m, ax_p), grid = stacked_axes(2, size=(9.0, 7.0))
    styles = ["-", "--", ":", "-."]
    phases, mags = [], []
    for j, ch in enumerate(frd.channel_names):
        for i, name in enumerate(frd.plant_names):
            h = frd.response[i, j]
            phases.append(unwrapped_phase_deg(h, frd.freq_hz))
            mags.append(db(h))
            ax_m.semilogx(frd.freq_hz, mags[-1], styles[j % 4], color=cycle_color(i), lw=0.8, label=f"{name} {ch}")
            ax_p.semilogx(frd.freq_hz, phases[-1], styles[j % 4], color=cycle_color(i), lw=0.8)
            if frd.has_std:
                lower, upper, half = std_band(h, frd.std[i, j], sigma)
                ax_m.fill_between(frd.freq_hz, np.maximum(lower, mags[-1] - 200.0), upper, color=cycle_color(i),
                                  alpha=0.2, lw=0)
                ax_p.fill_between(frd.freq_hz, phases[-1] - half, phases[-1] + half, color=cycle_color(i), alpha=0.2,
                                  lw=0)
    phase_axis(ax_p, phases, critical=False)
    mag_axis(ax_m, mags)
    if frd.has_std:
        handles, labels = ax_m.get_legend_handles_labels()
        grid.legend_below(handles + [Patch(color="0.5", alpha=0.3, lw=0)], labels + [f"within ±{sigma:g}σ"],
                          ncol=min(frd.n_plants * frd.n_channels + 1, 6))
    else:
        grid.legend_below(*ax_m.get_legend_handles_labels(), ncol=min(frd.n_plants * frd.n_channels, 6))
    bode_labels(ax_m, ax_p, ("magnitude [dB]", "phase [deg] (unwrapped)"), title)
    return finish(fig)


def fig_spectra(freq_hz, spectra: Mapping[str, np.ndarray], *, title: str = "Amplitude spectra",
                ylabel: str = "amplitude [nm/sqrt(Hz)]", xlim=None) -> Figure:
    """Log-log amplitude spectra: ``spectra`` maps a label to magnitudes on ``freq_hz`` (or to its own
    ``(freq_hz, magnitude)`` pair); ``xlim``: optional frequency range (Hz) shown. Each curve is
    reduced to the minimum and the maximum of 1500 log-spaced bins over the range (:func:`decimate_log`)."""
    fig = new_figure((9.0, 5.0))
    grid = Grid(fig, left=0.95)
    (ax,) = grid.subplots()
    for label, data in spectra.items():
        f, a = data if isinstance(data, tuple) else (freq_hz, data)
        f = np.asarray(f)
        a = np.asarray(a)
        keep = f > 0
        if xlim is not None:  # the points of the range and the neighbours that take its lines to the edges
            inside = np.flatnonzero(keep & (f >= xlim[0]) & (f <= xlim[1]))
            if inside.size:
                keep &= (np.arange(f.size) >= max(inside[0] - 1, 0)) & (np.arange(f.size) <= inside[-1] + 1)
        ax.loglog(*decimate_log(f[keep], a[keep]), lw=0.8, label=label)
    if xlim is not None:
        ax.set_xlim(*xlim)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(ylabel)
    axes_title(ax, title)
    ax.grid(True, which="both", alpha=0.3)
    if len(spectra) <= 3:
        ax.legend(fontsize=MIN_FONT_PT)
    else:
        grid.legend_right(*ax.get_legend_handles_labels())
    return finish(fig)


def fig_time_traces(t, traces: Mapping[str, np.ndarray], *, title: str = "Time traces",
                    ylabel: str = "position [nm]", limits=None) -> Figure:
    """One panel per trace (``traces``: label -> values on ``t`` in s); ``limits``: optional +-bounds
    per label drawn as dashed lines."""
    fig, axes, _ = stacked_axes(len(traces), size=(9.0, 2.4 * len(traces) + 0.6), left=1.0)
    for ax, (label, y) in zip(axes, traces.items()):
        ax.plot(t, y, lw=0.5)
        if limits and label in limits:
            for sgn in (-1, 1):
                ax.axhline(sgn * limits[label], color="r", ls="--", lw=0.8)
        ax.set_ylabel(f"{label}\n{ylabel}")
        ax.grid(True, alpha=0.3)
    axes_title(axes[0], title)
    axes[-1].set_xlabel("time [s]")
    return finish(fig)


def _mark_margins(ax_m, ax_p, f, phase, m, color) -> None:
    """Crossover (circle at 0 dB), gain margin (bar from 0 dB down to |L| at the phase crossing) and
    phase margin (bar from -180 deg + k 360 deg to the phase at the gain crossing) of one loop."""
    if np.isfinite(m.crossover_hz):
        ax_m.plot([m.crossover_hz], [0.0], "o", color=color, ms=6, mfc="none", mew=1.3)
    if np.isfinite(m.gain_margin_hz) and np.isfinite(m.gain_margin_db):
        ax_m.plot([m.gain_margin_hz] * 2, [0.0, -m.gain_margin_db], color=color, lw=2.2,
                  solid_capstyle="butt")
    if np.isfinite(m.phase_margin_hz) and np.isfinite(m.phase_margin_deg):
        ph = float(np.interp(np.log(m.phase_margin_hz), np.log(f), phase))
        ax_p.plot([m.phase_margin_hz] * 2, [ph - m.phase_margin_deg, ph], color=color, lw=2.2,
                  solid_capstyle="butt")


def fig_loop_bode(freq_hz, L_by_case: Mapping[str, np.ndarray], *, margins=None,
                  title: str = "Open loop L") -> Figure:
    """Bode plot of open loops (label -> complex L on ``freq_hz``, Hz), the phase unwrapped.

    ``margins``: optional label -> :class:`frdsynth.analysis.Margins`: the phase is shifted by a multiple
    of 360 deg to lie in (-360, 0] at the crossover; crossover, gain and phase margin are marked and
    listed, with their frequencies and the disk margin, in the legend (below the axes). The phase axis is
    scaled to the frequencies where |L| is above :data:`RELEVANT_LOOP_GAIN_DB` (measured phase far below
    unit gain is noise and decides no margin), the -180 deg lines are drawn where the phase reaches them.
    """
    fig, (ax_m, ax_p), grid = stacked_axes(2, size=(11.0, 7.6), top=TITLE_IN[11])
    f = np.asarray(freq_hz, dtype=float)
    handles, labels, mags, phases = [], [], [], []
    for i, (label, L) in enumerate(L_by_case.items()):
        m = margins.get(label) if margins else None
        phases.append(unwrapped_phase_deg(L, f, at_hz=m.crossover_hz if m is not None else None))
        mags.append(db(L))
        (line,) = ax_m.semilogx(f, mags[-1], color=cycle_color(i), lw=0.9)
        ax_p.semilogx(f, phases[-1], color=cycle_color(i), lw=0.9)
        handles.append(line)
        labels.append(label if m is None else f"{label}: {_margin_text(m)}")
        if m is not None:
            _mark_margins(ax_m, ax_p, f, phases[-1], m, cycle_color(i))
    ax_m.axhline(0, color="k", lw=0.8)
    mag_axis(ax_m, mags, include=(0.0,))
    phase_axis(ax_p, phases, critical=True, relevant=[m >= RELEVANT_LOOP_GAIN_DB for m in mags])
    if margins:
        handles += [Line2D([], [], marker="o", ls="none", mfc="none", color="k", mew=1.3),
                    Line2D([], [], color="k", lw=2.2)]
        labels += ["crossover (|L| = 1)", "margins: GM from 0 dB to |L|, PM from −180° to ∠L"]
    bode_labels(ax_m, ax_p, ("|L| [dB]", "∠L [deg] (unwrapped)"), title, freq_hz=f, fontsize=11)
    grid.legend_below(handles, labels, ncol=1 if len(L_by_case) <= 2 else 2)
    return finish(fig)


fig_open_loop_bode = fig_loop_bode  # the name ``frdsynth hdd simulate --plots`` calls


def fig_controller_bode(freq_hz, K_by_channel: Mapping[str, np.ndarray], *,
                        title: str = "Controller K") -> Figure:
    """Magnitude (dB) and unwrapped phase (deg, in (-180, 180] at the first frequency) of each controller
    channel (label -> complex K on ``freq_hz``, Hz)."""
    fig, (ax_m, ax_p), grid = stacked_axes(2, size=(11.0, 6.0), top=TITLE_IN[11])
    f = np.asarray(freq_hz, dtype=float)
    mags, phases = [], []
    for i, (label, K) in enumerate(K_by_channel.items()):
        mags.append(db(K))
        phases.append(unwrapped_phase_deg(K, f, lowest=-180.0))
        ax_m.semilogx(f, mags[-1], color=cycle_color(i), lw=1.0, label=label)
        ax_p.semilogx(f, phases[-1], color=cycle_color(i), lw=1.0)
    mag_axis(ax_m, mags)
    phase_axis(ax_p, phases, critical=False)
    bode_labels(ax_m, ax_p, ("|K| [dB]", "∠K [deg] (unwrapped)"), title, freq_hz=f, fontsize=11)
    grid.legend_below(*ax_m.get_legend_handles_labels(), ncol=min(len(K_by_channel), 6))
    return finish(fig)


def log_radius(z) -> np.ndarray:
    """``z`` with its modulus r mapped to log2(1 + r), the angle kept: the unit circle and -1 stay
    where they are, |z| = 10, 100, 1000 land at radius 3.5, 6.7, 10."""
    z = np.asarray(z, dtype=complex)
    r = np.abs(z)
    return np.where(r > 0, z / np.where(r > 0, r, 1.0) * np.log2(1.0 + r), 0.0)


def fig_nyquist(L_by_plant: Mapping[str, np.ndarray], *, s_bound_db: float | None = None,
                title: str = "Nyquist plot of L (positive frequencies)") -> Figure:
    """Nyquist curves of open loops (label -> complex L on the positive frequencies of a grid).

    Left: the region around the unit circle, linear, curves clipped at its border. Right: the whole curve
    with the radius compressed to log2(1 + |L|) (:func:`log_radius`; rings at |L| = 10^k), which keeps the
    unit circle and the critical point -1 in place. Both show -1, the unit circle, the point of each curve
    closest to -1 (the peak of |S|) and, when ``s_bound_db`` (a constant bound on |S|, dB) is given, the
    circle |1 + L| = 10^(-s_bound_db/20) the curves must stay outside of.
    """
    fig = new_figure((11.0, 6.4))
    grid = Grid(fig, 1, 2, left=0.75, right=0.2, top=SUPTITLE_IN, wspace=0.95)
    ax_z, ax_c = grid.subplots()
    circle = np.exp(1j * np.linspace(0.0, 2 * np.pi, 721))
    r_s = 10 ** (-s_bound_db / 20) if s_bound_db is not None else None
    handles, labels = [], []
    for i, (label, L) in enumerate(L_by_plant.items()):
        L = np.asarray(L)
        k = int(np.argmin(np.abs(1.0 + L)))
        for ax, z in ((ax_z, L), (ax_c, log_radius(L))):
            (line,) = ax.plot(z.real, z.imag, color=cycle_color(i), lw=0.9)
            ax.plot([z[k].real], [z[k].imag], "x", color=cycle_color(i), ms=7, mew=1.6)
        handles.append(line)
        labels.append(label)
    for ax, warp in ((ax_z, np.asarray), (ax_c, log_radius)):
        ax.plot(circle.real, circle.imag, color="0.45", lw=0.9)
        if r_s is not None:
            ring = warp(-1.0 + r_s * circle)
            ax.plot(ring.real, ring.imag, color="r", ls="--", lw=1.4)
        ax.plot([-1.0], [0.0], "+", color="r", ms=14, mew=2.2)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.axvline(0, color="0.6", lw=0.6)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
    half = max(2.0, 1.2 * (1.0 + (r_s or 0.0)))
    ax_z.set_xlim(-0.5 - half, -0.5 + half)
    ax_z.set_ylim(-half, half)
    ax_z.set_xlabel("Re L")
    ax_z.set_ylabel("Im L")
    axes_title(ax_z, "around the unit circle (linear)", fontsize=10)
    # the view: the curves' extent (with the unit circle), at least 0.8 times as high as wide; rings at
    # |L| = 10^k within the curves' reach
    warped = [log_radius(L) for L in L_by_plant.values()]
    lo = min([-1.5] + [float(np.min(z.real)) for z in warped])
    hi = max([1.5] + [float(np.max(z.real)) for z in warped])
    top = max([1.5, 0.4 * (hi - lo)] + [float(np.max(np.abs(z.imag))) for z in warped])
    r_max = max(float(np.max(np.abs(z))) for z in warped)
    pad = 0.06 * (hi - lo)
    for decade in range(1, 8):
        rho = math.log2(1 + 10.0 ** decade)
        if rho > r_max:
            break
        ax_c.plot(rho * circle.real, rho * circle.imag, color="0.6", lw=0.7, ls=":")
        # the label where the ring is in view, as near the top as possible
        for deg in (90, 60, 120, 30, 150, 0, 180):
            x, y = rho * math.cos(math.radians(deg)), rho * math.sin(math.radians(deg))
            if lo <= x <= hi and y <= top:
                ax_c.text(x, y, f"|L| = $10^{decade}$", fontsize=MIN_FONT_PT, color="0.35", ha="left",
                          va="bottom")
                break
    ax_c.set_xlim(lo - pad, hi + pad)
    ax_c.set_ylim(-top - pad, top + pad)
    ax_c.set_xlabel("Re, radius log₂(1 + |L|)")
    ax_c.set_ylabel("Im, radius log₂(1 + |L|)")
    axes_title(ax_c, "whole curve, radius log₂(1 + |L|)", fontsize=10)
    handles += [Line2D([], [], marker="+", ls="none", color="r", ms=12, mew=2.2), Line2D([], [], color="0.45"),
                Line2D([], [], marker="x", ls="none", color="k", ms=7, mew=1.6)]
    labels += ["critical point −1", "unit circle |L| = 1", "closest to −1 (peak |S|)"]
    if r_s is not None:
        handles.append(Line2D([], [], color="r", ls="--", lw=1.4))
        labels.append(f"|S| ≤ {s_bound_db:.1f} dB: |1 + L| ≥ {r_s:.2f}")
    grid.legend_below(handles, labels, ncol=min(len(labels), 5))
    # the left cell square, the right one the rest: the equal-aspect boxes then fill their cells
    width = fig.get_size_inches()[0] - grid.left - grid.right - grid.wspace
    height = fig.get_size_inches()[1] - grid.top - grid.bottom
    side = min(height, 0.5 * width)
    grid.set_width_ratios([side, width - side])
    fig.suptitle(title, fontsize=11)
    return finish(fig)


def fig_sensitivity(freq_hz, S_by_case: Mapping[str, np.ndarray], *, inverse_weight=None,
                    title: str = "Sensitivity |S|") -> Figure:
    """|S| in dB per case (label -> complex or magnitude on ``freq_hz``); ``inverse_weight``: optional
    bound |1/W_S| on the same grid, dashed."""
    fig, (ax,), grid = stacked_axes(1, size=(8.0, 5.5))
    for i, (label, S) in enumerate(S_by_case.items()):
        ax.semilogx(freq_hz, db(S), color=cycle_color(i), lw=0.8, label=label)
    if inverse_weight is not None:
        ax.semilogx(freq_hz, db(inverse_weight), "k--", lw=1.0, label="|1/W|")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|S| [dB]")
    axes_title(ax, title)
    ax.grid(True, which="both", alpha=0.3)
    grid.legend_below(*ax.get_legend_handles_labels(), ncol=5)
    return finish(fig)


def fig_closed_loop_maps(freq_hz, panels, *, title: str, ncols: int = 2, span_db: float = 140.0) -> Figure:
    """Magnitude plots of closed-loop maps, one panel per map, with their bounds.

    ``panels``: sequence of ``(panel_title, ylabel, responses, bounds)``; ``responses`` maps a label (a
    plant) to a complex response on ``freq_hz`` (Hz); ``bounds`` is a sequence of ``(label, freq_hz,
    bound_db)`` (inverse weights 1/|W| in dB, NaN where unbounded) drawn dashed, one style per label
    across the panels. Each y-axis spans at most ``span_db`` below its top; one legend below names the
    plants and the bounds.
    """
    f = np.asarray(freq_hz, dtype=float)
    nrows = -(-len(panels) // ncols)
    fig = new_figure((11.0, 3.4 * nrows + 0.9))
    grid = Grid(fig, nrows, ncols, top=SUPTITLE_IN, hspace=ROW_GAP_IN)
    axes = grid.subplots(len(panels))
    legend: dict[str, object] = {}
    styles: dict[str, tuple] = {}
    for ax, (panel_title, ylabel, responses, bounds) in zip(axes, panels):
        curves = []
        for i, (label, H) in enumerate(responses.items()):
            curves.append(db(H))
            (line,) = ax.semilogx(f, curves[-1], color=cycle_color(i), lw=0.9)
            legend.setdefault(label, line)
        for label, f_b, b_db in bounds:
            color, dashes = styles.setdefault(label, _BOUND_STYLES[len(styles) % len(_BOUND_STYLES)])
            (line,) = ax.semilogx(f_b, b_db, color=color, ls=dashes, lw=1.6)
            legend.setdefault(label, line)
            curves.append(np.asarray(b_db, dtype=float))
        mag_axis(ax, curves, span_db=span_db)
        axes_title(ax, panel_title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.set_xlabel("frequency [Hz]")
        ax.set_xlim(f[0], f[-1])
        ax.grid(True, which="both", alpha=0.3)
    grid.legend_below(legend.values(), legend.keys(), ncol=min(len(legend), 5))
    fig.suptitle(title, fontsize=11)
    return finish(fig)


def fig_iterations(objective, *, bounds=None, title: str = "Objective history") -> Figure:
    """The objective (and optional bounds, NaN where absent) per iteration; log scale when all
    values are positive."""
    fig, (ax,), _ = stacked_axes(1, size=(7.0, 3.6), left=1.0, right=0.2, top=TITLE_IN[11])
    y = np.asarray(objective, dtype=float)
    k = np.arange(y.size)
    ax.plot(k, y, "o-", color="C0", label="objective")
    if bounds is not None:
        b = np.asarray(bounds, dtype=float)
        ok = np.isfinite(b)
        if ok.any():
            ax.plot(k[ok], b[ok], "s--", color="C1", label="solver's bound")
            y = np.concatenate([y, b[ok]])
    if np.all(y[np.isfinite(y)] > 0):
        ax.set_yscale("log")
    ax.set_xticks(k)
    ax.set_xlabel("iteration")
    ax.set_ylabel("objective")
    axes_title(ax, title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=MIN_FONT_PT)
    return finish(fig)


def save_figure(fig: Figure, path, *, dpi: int = 110) -> None:
    """Write ``fig`` as an image (format from the suffix)."""
    fig.savefig(path, dpi=dpi)
