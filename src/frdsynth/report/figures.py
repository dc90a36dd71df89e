"""Matplotlib figures of frequency responses, spectra, traces and per-case scores.

Each function takes plain arrays or result objects and returns a ``matplotlib.figure.Figure`` (Agg
backend, no pyplot state), so that callers can save it or embed it in an HTML report.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure


def _new(nrows: int = 1, *, sharex: bool = True, size=(8.0, 5.0)):
    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, 1, sharex=sharex, squeeze=False)[:, 0]
    return fig, axes


def _db(x):
    return 20 * np.log10(np.maximum(np.abs(x), 1e-300))


def _margin_text(m) -> str:
    """Legend text of a :class:`frdsynth.analysis.Margins`: crossover, PM and GM with their frequencies,
    disk margin; "none" for a margin without crossing."""
    def at(value, hz, unit):
        return f"{value:.1f}{unit} @ {hz:.0f} Hz" if np.isfinite(hz) else "none"
    return (f"fc {m.crossover_hz:.0f} Hz, PM {at(m.phase_margin_deg, m.phase_margin_hz, '°')}, "
            f"GM {at(m.gain_margin_db, m.gain_margin_hz, ' dB')}, disk α {m.disk_margin:.2f}")


def fig_plant_bode(frd, *, title: str = "Plant frequency responses") -> Figure:
    """Magnitude (dB) and phase (deg) of every plant and channel of an :class:`frdsynth.FRD`."""
    fig, (ax_m, ax_p) = _new(2, size=(9.0, 6.5))
    styles = ["-", "--", ":", "-."]
    for j, ch in enumerate(frd.channel_names):
        for i, name in enumerate(frd.plant_names):
            h = frd.response[i, j]
            color = f"C{i % 10}"
            label = f"{name} {ch}"
            ax_m.semilogx(frd.freq_hz, _db(h), styles[j % 4], color=color, lw=0.8, label=label)
            ax_p.semilogx(frd.freq_hz, np.degrees(np.unwrap(np.angle(h))), styles[j % 4], color=color, lw=0.8)
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_m.set_title(title)
    ax_m.legend(fontsize=6, ncol=3)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    return fig


def fig_spectra(freq_hz, spectra: Mapping[str, np.ndarray], *, title: str = "Amplitude spectra",
                ylabel: str = "amplitude [nm/sqrt(Hz)]") -> Figure:
    """Log-log amplitude spectra: ``spectra`` maps a label to magnitudes on ``freq_hz`` (or to its own
    ``(freq_hz, magnitude)`` pair)."""
    fig, (ax,) = _new(1)
    for label, data in spectra.items():
        f, a = data if isinstance(data, tuple) else (freq_hz, data)
        f = np.asarray(f)
        a = np.asarray(a)
        keep = f > 0
        ax.loglog(f[keep], a[keep], lw=0.8, label=label)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def fig_time_traces(t, traces: Mapping[str, np.ndarray], *, title: str = "Time traces",
                    ylabel: str = "position [nm]", limits=None) -> Figure:
    """One panel per trace (``traces``: label -> values on ``t`` in s); ``limits``: optional +-bounds
    per label drawn as dashed lines."""
    fig, axes = _new(len(traces), size=(9.0, 2.4 * len(traces) + 0.6))
    for ax, (label, y) in zip(axes, traces.items()):
        ax.plot(t, y, lw=0.5)
        if limits and label in limits:
            for sgn in (-1, 1):
                ax.axhline(sgn * limits[label], color="r", ls="--", lw=0.8)
        ax.set_ylabel(f"{label}\n{ylabel}")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title)
    axes[-1].set_xlabel("time [s]")
    return fig


def fig_case_bars(case_labels, three_sigma_pct, max_abs_ycp_nm, *, stroke_limit_nm: float = 50.0,
                  reference=None, title: str = "Per-case scores") -> Figure:
    """Bars of 3 sigma(y_c) [% Tp] and max |y_cp| [nm] per case; ``reference``: optional
    (three_sigma_pct, max_abs_ycp_nm) sequences drawn as markers."""
    fig, (ax1, ax2) = _new(2, size=(8.0, 5.5))
    x = np.arange(len(case_labels))
    ax1.bar(x, three_sigma_pct, color="C0")
    ax2.bar(x, max_abs_ycp_nm, color="C1")
    ax2.axhline(stroke_limit_nm, color="r", ls="--", lw=0.8, label="stroke limit")
    if reference is not None:
        ax1.plot(x, reference[0], "kx", label="reference")
        ax2.plot(x, reference[1], "kx", label="reference")
        ax1.legend(fontsize=7)
    ax2.legend(fontsize=7)
    ax1.set_ylabel("3σ(y_c) [% Tp]")
    ax2.set_ylabel("max |y_cp| [nm]")
    ax2.set_xticks(x, [str(c) for c in case_labels])
    ax2.set_xlabel("case")
    ax1.set_title(title)
    for ax in (ax1, ax2):
        ax.grid(True, axis="y", alpha=0.3)
    return fig


def fig_open_loop_bode(freq_hz, L_by_case: Mapping[str, np.ndarray], *, margins=None,
                       title: str = "Open loop L") -> Figure:
    """Bode plot of open loops (label -> complex L on ``freq_hz``); ``margins``: optional mapping
    label -> :class:`frdsynth.analysis.Margins` (crossover, margins and their frequencies in the legend)."""
    fig, (ax_m, ax_p) = _new(2, size=(9.0, 6.5))
    for i, (label, L) in enumerate(L_by_case.items()):
        text = label
        if margins and label in margins:
            m = margins[label]
            text += f" ({_margin_text(m)})"
            if np.isfinite(m.crossover_hz):
                ax_m.axvline(m.crossover_hz, color=f"C{i % 10}", ls=":", lw=0.6)
        ax_m.semilogx(freq_hz, _db(L), color=f"C{i % 10}", lw=0.8, label=text)
        ax_p.semilogx(freq_hz, np.degrees(np.angle(L)), color=f"C{i % 10}", lw=0.6)
    ax_m.axhline(0, color="k", lw=0.6)
    ax_p.axhline(-180, color="k", lw=0.6)
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_m.set_title(title)
    ax_m.legend(fontsize=6)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    return fig


def fig_sensitivity(freq_hz, S_by_case: Mapping[str, np.ndarray], *, inverse_weight=None,
                    title: str = "Sensitivity |S|") -> Figure:
    """|S| in dB per case (label -> complex or magnitude on ``freq_hz``); ``inverse_weight``: optional
    bound |1/W_S| on the same grid, dashed."""
    fig, (ax,) = _new(1)
    for i, (label, S) in enumerate(S_by_case.items()):
        ax.semilogx(freq_hz, _db(S), color=f"C{i % 10}", lw=0.8, label=label)
    if inverse_weight is not None:
        ax.semilogx(freq_hz, _db(inverse_weight), "k--", lw=1.0, label="|1/W|")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|S| [dB]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return fig


def save_figure(fig: Figure, path, *, dpi: int = 110) -> None:
    """Write ``fig`` as an image (format from the suffix)."""
    fig.savefig(path, dpi=dpi)


# ---------------------------------------------------------------- figures of the HTML design report


def fig_closed_loop_pair(freq_hz, panels, *, ylabel: str, title: str, ylim=None,
                         size=(11.0, 4.2)) -> Figure:
    """Side-by-side magnitude plots of one closed-loop map for several loop configurations.

    ``panels``: sequence of ``(panel_title, responses, bounds)``; ``responses`` maps a label to a
    complex response on ``freq_hz`` (Hz); ``bounds`` is a sequence of ``(label, freq_hz, bound_db)``
    (inverse weights, dB) drawn dashed. The y-axis (``ylim`` in dB, optional) is shared; the cases are
    named in the last panel's legend, every panel names its own bounds.
    """
    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(1, len(panels), sharey=True, squeeze=False)[0]
    for p, (ax, (panel_title, responses, bounds)) in enumerate(zip(axes, panels)):
        last = p == len(panels) - 1
        for i, (label, H) in enumerate(responses.items()):
            ax.semilogx(freq_hz, _db(H), color=f"C{i % 10}", lw=0.8, label=label if last else None)
        for k, (label, f_b, b_db) in enumerate(bounds):
            ax.semilogx(f_b, b_db, ls="--", color="navy" if k == 0 else "k", lw=1.3, label=label)
        ax.set_title(panel_title, fontsize=10)
        ax.set_xlabel("frequency [Hz]")
        ax.set_xlim(freq_hz[0], freq_hz[-1])
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[1]:
            ax.legend(fontsize=6, ncol=2 if last else 1, loc="lower right")
    if ylim is not None:
        axes[0].set_ylim(*ylim)
    axes[0].set_ylabel(ylabel)
    fig.suptitle(title, fontsize=11)
    return fig


def fig_score_comparison(case_numbers, series, *, stroke_limit_nm: float = 50.0,
                         title: str = "Per-case scores") -> Figure:
    """max |y_cp| [nm] (left) and 3 sigma(y_c) [% Tp] (right) per case for several controllers.

    ``series`` maps a label to ``(three_sigma_pct, max_abs_ycp_nm)`` sequences aligned with
    ``case_numbers`` (NaN where a value is missing); the PZT stroke limit is drawn as a red line.
    """
    fig = Figure(figsize=(11.0, 4.0), layout="constrained")
    ax_p, ax_c = fig.subplots(1, 2)
    x = np.asarray(case_numbers)
    markers = ["o", "s", "^", "D", "v"]
    n = max(len(series), 1)
    for i, (label, (sigma, ycp)) in enumerate(series.items()):
        dx = (i - (n - 1) / 2) * 0.12
        style = dict(marker=markers[i % 5], ls="none", color=f"C{i % 10}", ms=6, label=label)
        ax_p.plot(x + dx, ycp, **style)
        ax_c.plot(x + dx, sigma, **style)
    ax_p.axhline(stroke_limit_nm, color="r", ls="--", lw=1.0, label=f"stroke limit {stroke_limit_nm:g} nm")
    ax_p.set_ylim(0, stroke_limit_nm * 1.12)
    top = max((np.nanmax(np.asarray(s, dtype=float)) for s, _ in series.values()
               if np.isfinite(np.asarray(s, dtype=float)).any()), default=1.0)
    ax_c.set_ylim(0, top * 1.15)
    ax_p.set_title("max |y_cp|", fontsize=10)
    ax_c.set_title("3σ(y_c)", fontsize=10)
    ax_p.set_ylabel("[nm]")
    ax_c.set_ylabel("[% track pitch]")
    for ax in (ax_p, ax_c):
        ax.set_xticks(x)
        ax.set_xlabel("case")
        ax.grid(True, alpha=0.3)
    fig.legend(*ax_p.get_legend_handles_labels(), loc="outside lower center", ncol=4, fontsize=8)
    fig.suptitle(title, fontsize=11)
    return fig


def fig_position_traces(t, y_cp_by_case, y_c_by_case, *, stroke_limit_nm: float = 50.0,
                        track_pitch_nm: float | None = None, title: str = "Time traces") -> Figure:
    """Overlaid traces of y_cp (top) and y_c (bottom), label -> values in nm on ``t`` (s).

    The stroke limit (+-``stroke_limit_nm``) is drawn dashed on the y_cp panel; when ``track_pitch_nm``
    is given, a right axis shows y_c in % of the track pitch.
    """
    fig, (ax_p, ax_c) = _new(2, size=(11.0, 5.6))
    for i, (label, y) in enumerate(y_cp_by_case.items()):
        ax_p.plot(t, y, color=f"C{i % 10}", lw=0.4, label=label)
    for i, (label, y) in enumerate(y_c_by_case.items()):
        ax_c.plot(t, y, color=f"C{i % 10}", lw=0.4, label=label)
    for sgn in (-1, 1):
        ax_p.axhline(sgn * stroke_limit_nm, color="r", ls="--", lw=1.0)
    ax_p.set_ylabel("y_cp [nm]")
    ax_c.set_ylabel("y_c [nm]")
    if track_pitch_nm:
        sec = ax_c.secondary_yaxis("right", functions=(lambda v: v / track_pitch_nm * 100,
                                                        lambda p: p * track_pitch_nm / 100))
        sec.set_ylabel("[% Tp]")
    ax_c.set_xlabel("time [s]")
    ax_p.set_title(title, fontsize=11)
    ax_p.legend(fontsize=6, ncol=9, loc="upper center")
    for ax in (ax_p, ax_c):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(t[0], t[-1])
    return fig


def fig_iterations(objective, *, bounds=None, title: str = "Objective history") -> Figure:
    """The objective (and optional bounds, NaN where absent) per iteration; log scale when all
    values are positive."""
    fig, (ax,) = _new(1, size=(6.0, 3.2))
    y = np.asarray(objective, dtype=float)
    k = np.arange(y.size)
    ax.plot(k, y, "o-", color="C0", label="objective")
    if bounds is not None:
        b = np.asarray(bounds, dtype=float)
        ok = np.isfinite(b)
        if ok.any():
            ax.plot(k[ok], b[ok], "s--", color="C1", label="bound")
            y = np.concatenate([y, b[ok]])
    if np.all(y[np.isfinite(y)] > 0):
        ax.set_yscale("log")
    ax.set_xticks(k)
    ax.set_xlabel("iteration")
    ax.set_ylabel("objective")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    return fig


def fig_loop_bode(freq_hz, L_by_case: Mapping[str, np.ndarray], *, margins=None,
                  title: str = "Open loop L", mag_range_db=(-40.0, 80.0)) -> Figure:
    """Open-loop Bode plot with the phase unwrapped (continuous through -180 deg) and shifted by a
    multiple of 360 deg so that it lies in (-360, 0] at the crossover; a wrapped phase would jump by
    360 deg at each -180 deg passage and hide the phase crossings that define the gain margin.

    ``L_by_case``: label -> complex L on ``freq_hz`` (Hz); ``margins``: optional label ->
    :class:`frdsynth.analysis.Margins`: the crossover is marked and the margins, with their
    frequencies, are listed in the legend. ``mag_range_db``: the magnitude axis range (the
    low-frequency gain of a double integrator would otherwise squeeze the crossover region).
    """
    fig, (ax_m, ax_p) = _new(2, size=(11.0, 6.4))
    f = np.asarray(freq_hz, dtype=float)
    for i, (label, L) in enumerate(L_by_case.items()):
        color = f"C{i % 10}"
        phase = np.degrees(np.unwrap(np.angle(L)))
        text = label
        m = margins.get(label) if margins else None
        if m is not None and np.isfinite(m.crossover_hz):
            ph_c = np.interp(m.crossover_hz, f, phase)
            phase -= 360.0 * np.floor(ph_c / 360.0 + 1.0 - 1e-9)
            ax_m.axvline(m.crossover_hz, color=color, ls=":", lw=0.6)
            ax_p.plot([m.crossover_hz], [np.interp(m.crossover_hz, f, phase)], "o", color=color, ms=3)
            text += f": {_margin_text(m)}"
        ax_m.semilogx(f, _db(L), color=color, lw=0.8, label=text)
        ax_p.semilogx(f, phase, color=color, lw=0.7)
    ax_m.axhline(0, color="k", lw=0.7)
    for level in (-180.0, -540.0):
        ax_p.axhline(level, color="k", lw=0.7)
    ax_m.set_ylim(*mag_range_db)
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("phase [deg] (unwrapped)")
    ax_p.set_xlabel("frequency [Hz]")
    ax_m.set_title(title, fontsize=11)
    ax_m.legend(fontsize=6.5, loc="upper right")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlim(f[0], f[-1])
    return fig


def _envelope(t, y, n_bins: int):
    """Per-bin minimum and maximum of ``y`` (on ``t``) in ``n_bins`` equal bins: the band a raw trace of
    10^6 samples fills at screen resolution, at 2 n_bins points."""
    n = (y.size // n_bins) * n_bins
    yb = y[:n].reshape(n_bins, -1)
    return t[:n].reshape(n_bins, -1)[:, 0], yb.min(axis=1), yb.max(axis=1)


def fig_case_envelopes(t, y_cp_by_case, y_c_by_case, *, stroke_limit_nm: float = 50.0,
                       subtitles=None, n_bins: int = 600, ncols: int = 3,
                       title: str = "Traces over the scoring window") -> Figure:
    """Small multiples, one panel per case: the min/max band of y_cp (orange) and y_c (blue) in nm over
    ``t`` (s), the +-stroke limit dashed red; ``subtitles``: optional label -> panel title."""
    labels = list(y_cp_by_case)
    nrows = -(-len(labels) // ncols)
    fig = Figure(figsize=(11.0, 2.3 * nrows + 0.5), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False).ravel()
    t = np.asarray(t)
    for ax, label in zip(axes, labels):
        # y_c on top: it is usually the narrower band
        for y, color, name in ((y_cp_by_case[label], "C1", "y_cp"), (y_c_by_case[label], "C0", "y_c")):
            tb, lo, hi = _envelope(t, np.asarray(y), n_bins)
            ax.fill_between(tb, lo, hi, color=color, alpha=0.7, lw=0, label=name)
        for sgn in (-1, 1):
            ax.axhline(sgn * stroke_limit_nm, color="r", ls="--", lw=0.8)
        ax.set_title(subtitles.get(label, label) if subtitles else label, fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=7)
    for ax in axes[len(labels):]:
        ax.set_visible(False)
    axes[0].set_ylim(-1.2 * stroke_limit_nm, 1.2 * stroke_limit_nm)
    axes[0].set_xlim(t[0], t[-1])
    axes[0].legend(fontsize=7, loc="lower right", ncol=2)
    for ax in axes[(nrows - 1) * ncols:]:
        ax.set_xlabel("time [s]", fontsize=8)
    for ax in axes[::ncols]:
        ax.set_ylabel("[nm]", fontsize=8)
    fig.suptitle(title, fontsize=11)
    return fig
