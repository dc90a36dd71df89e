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
    label -> object with ``crossover_hz``, ``phase_margin_deg``, ``gain_margin_db`` (shown in legend)."""
    fig, (ax_m, ax_p) = _new(2, size=(9.0, 6.5))
    for i, (label, L) in enumerate(L_by_case.items()):
        text = label
        if margins and label in margins:
            m = margins[label]
            text += f" (fc {m.crossover_hz:.0f} Hz, PM {m.phase_margin_deg:.1f}°, GM {m.gain_margin_db:.1f} dB)"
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
