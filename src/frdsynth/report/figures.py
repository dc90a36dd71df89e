"""Matplotlib figures of frequency responses, Nyquist plots, spectra, traces and per-case scores.

Each function takes plain arrays or result objects and returns a ``matplotlib.figure.Figure`` (Agg
backend, no pyplot state), so that callers can save it or embed it in an HTML report. No text is
smaller than :data:`MIN_FONT_PT`; legends with more than a few entries sit below the axes, where they
hide no curve. Phases are unwrapped and their axes scaled to the data.

The axes sit on grids whose margins and gaps are fixed in inches (:class:`_Grid`), sized for the
labels each figure has; only a legend's size is measured. No layout engine runs: saving draws a figure
once, without the text-measuring passes of constrained layout, which cost more than the drawing. Minor
ticks of log axes need no matplotlib tick object each (:class:`_LogMinorLocator`), all tick marks and grid
lines of an axis are drawn as one line (:class:`_TickMarks`); long curves are reduced to what the figure's
width resolves (:func:`decimate`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axis import Ticker
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import (
    Locator,
    LogLocator,
    MultipleLocator,
    NullFormatter,
    NullLocator,
)

MIN_FONT_PT = 9.0  # the smallest text of every figure: legible at the report's width
# below this loop gain (dB) the phase decides no margin worth knowing (a gain margin above 40 dB) and
# measured phase is often noise: the phase axis of a loop is scaled to the frequencies above it
RELEVANT_LOOP_GAIN_DB = -40.0
# dashed styles of bounds (1/|W|), distinct from the solid plant curves and from each other
_BOUND_STYLES = (("k", (0, (6, 2))), ("navy", (0, (3, 1.5))), ("darkred", (0, (8, 2, 1.5, 2))),
                 ("darkgreen", (0, (2, 1.5))), ("purple", (0, (8, 3))))

# ---------------------------------------------------------------- layout (inches)
# below the lowest axes: tick labels (10 pt, with superscripts on log axes) and an x label
X_LABELS_IN = 0.56
EDGE_IN = 0.06  # between a legend or a title and the figure's edge
LEFT_IN = 0.85  # y tick labels of up to five characters and a y label
TITLE_IN = {12: 0.36, 11: 0.34}  # one axes title of that size (pt) above the axes
SUPTITLE_IN = 0.58  # a figure title (11 pt) above axes titles (10 pt)
ROW_GAP_IN = 0.84  # between rows of axes that each have x tick labels, an x label and a title
TRACE_BINS = 1000  # bins of a time trace's extremes (fig_position_traces): its axes are ~940 pixels wide


class _Grid:
    """Axes on an ``nrows`` x ``ncols`` grid whose margins and gaps are given in inches.

    Nothing is measured except a legend (:meth:`legend_below`, :meth:`legend_right`), which moves the
    grid's edge to make room for it; the figure has no layout engine, so that saving it draws it once.
    """

    def __init__(self, fig: Figure, nrows: int = 1, ncols: int = 1, *, left: float = LEFT_IN,
                 right: float = 0.3, top: float = TITLE_IN[12], bottom: float = X_LABELS_IN + EDGE_IN,
                 hspace: float = 0.18, wspace: float = 0.9, **gridspec_kw):
        self.fig = fig
        self.nrows, self.ncols = nrows, ncols
        self.left, self.right, self.top, self.bottom = left, right, top, bottom
        self.hspace, self.wspace = hspace, wspace
        self.gs = fig.add_gridspec(nrows, ncols, **gridspec_kw)
        self.axes: list = []
        self._apply()

    def subplots(self, n: int | None = None, *, sharex: bool = False, sharey: bool = False) -> list:
        """The first ``n`` cells (row by row, default all) as axes; shared axes label only the outer
        ones: x tick labels where no axes lies below, y tick labels in the first column."""
        n = self.nrows * self.ncols if n is None else n
        for i in range(n):
            r, c = divmod(i, self.ncols)
            first = self.axes[0] if self.axes else None
            ax = self.fig.add_subplot(self.gs[r, c], sharex=first if sharex else None,
                                      sharey=first if sharey else None)
            if sharex and i + self.ncols < n:
                ax.tick_params(axis="x", labelbottom=False)
            if sharey and c > 0:
                ax.tick_params(axis="y", labelleft=False)
            self.axes.append(ax)
        return self.axes

    def set_width_ratios(self, ratios) -> None:
        self.gs.set_width_ratios(ratios)
        self._apply()

    def _apply(self) -> None:
        w, h = self.fig.get_size_inches()
        ax_h = (h - self.top - self.bottom - (self.nrows - 1) * self.hspace) / self.nrows
        ax_w = (w - self.left - self.right - (self.ncols - 1) * self.wspace) / self.ncols
        if ax_h <= 0 or ax_w <= 0:
            raise ValueError(f"figure of {w:g} x {h:g} in too small for its margins")
        self.gs.update(left=self.left / w, right=1 - self.right / w, bottom=self.bottom / h, top=1 - self.top / h,
                       hspace=self.hspace / ax_h, wspace=self.wspace / ax_w)
        for ax in self.axes:  # GridSpec.update moves only the axes of pyplot figures
            ax.set_position(ax.get_subplotspec().get_position(self.fig))

    def _size_in(self, artist) -> tuple[float, float]:
        bb = artist.get_window_extent(self.fig.canvas.get_renderer())
        return bb.width / self.fig.dpi, bb.height / self.fig.dpi

    def legend_below(self, handles, labels, *, ncol: int | None = None, x_labels: float = X_LABELS_IN):
        """One legend for the whole figure at its bottom edge; the grid's bottom moves up to the legend
        plus ``x_labels`` (the height of the lowest axes' tick labels and x label)."""
        labels = list(labels)
        if not labels:
            return None
        h = self.fig.get_size_inches()[1]
        leg = self.fig.legend(list(handles), labels, loc="lower center", bbox_to_anchor=(0.5, EDGE_IN / h),
                              borderaxespad=0.0, ncol=ncol or min(len(labels), 4), fontsize=MIN_FONT_PT,
                              frameon=False)
        self.bottom = EDGE_IN + self._size_in(leg)[1] + 0.04 + x_labels
        self._apply()
        return leg

    def legend_right(self, handles, labels):
        """One legend for the whole figure at its right edge, level with the top of the axes."""
        w, h = self.fig.get_size_inches()
        leg = self.fig.legend(list(handles), list(labels), loc="upper right",
                              bbox_to_anchor=(1 - EDGE_IN / w, 1 - self.top / h), borderaxespad=0.0,
                              fontsize=MIN_FONT_PT, frameon=False)
        self.right = EDGE_IN + self._size_in(leg)[0] + 0.15
        self._apply()
        return leg


def _figure(size) -> Figure:
    fig = Figure(figsize=size, layout="none")
    FigureCanvasAgg(fig)
    return fig


def _new(nrows: int = 1, *, sharex: bool = True, size=(8.0, 5.0), **grid_kw):
    """A figure with ``nrows`` stacked axes (shared x: the gaps hold no tick labels)."""
    fig = _figure(size)
    grid = _Grid(fig, nrows, 1, **({"hspace": 0.18 if sharex else ROW_GAP_IN} | grid_kw))
    return fig, grid.subplots(sharex=sharex), grid


class _LogMinorLocator(LogLocator):
    """matplotlib's minor ticks of a log axis, except where they carry no label (an axis with more than
    one decade in view): there :class:`_TickMarks` draws them and matplotlib makes no tick object for
    them, which would cost as much as the rest of the axes."""

    def __init__(self):
        super().__init__(base=10.0, subs="auto")

    def _in_view(self) -> np.ndarray:
        lo, hi = sorted(self.axis.get_view_interval())
        locs = np.asarray(super().__call__(), dtype=float)
        return locs[(locs >= lo * (1 - 1e-9)) & (locs <= hi * (1 + 1e-9))]

    def marks(self):
        """The minor positions in the view that :class:`_TickMarks` draws, or None where matplotlib's
        minor ticks are labelled (the axis' minor formatter decides, as it does when drawing)."""
        lo, hi = sorted(self.axis.get_view_interval())
        if not (lo > 0 and np.isfinite(hi)):
            return None
        locs = self._in_view()
        formatter = self.axis.get_minor_formatter()
        formatter.set_locs(locs)
        if any(formatter(v, i) for i, v in enumerate(locs)):
            return None
        return locs

    def __call__(self):
        return [] if self.marks() is not None else self._in_view()


class _TickMarks(Artist):
    """All tick marks and grid lines of one axis (``which``: "major" or "minor") as one line each, styled
    as matplotlib's ticks, which are left to draw their labels only: matplotlib draws every mark and grid
    line as a line of its own, at a tenth of a millisecond apiece (a report has several hundred)."""

    def __init__(self, axis, which: str):
        super().__init__()
        self._axis, self._which = axis, which
        self._major = axis.get_major_locator()  # kept: an axis without labels is given none (_finish)
        ax = axis.axes
        self.set_zorder(axis.get_zorder())
        tick = (axis.majorTicks if which == "major" else axis.minorTicks)[0]
        self._lines = {}
        for kind, src in (("tick1", tick.tick1line), ("tick2", tick.tick2line), ("grid", tick.gridline)):
            if src.get_visible():
                line = Line2D([], [])
                line.update_from(src)  # style, transform and clipping of matplotlib's own line
                line.set_figure(ax.get_figure(root=False))
                line.axes = ax
                self._lines[kind] = line
        axis.set_tick_params(which=which, tick1On=False, tick2On=False, gridOn=False)

    def _locs(self) -> np.ndarray:
        major = np.asarray(self._major(), dtype=float)  # within the view: _InView
        if self._which == "major":
            return major
        locator = self._axis.get_minor_locator()
        marks = locator.marks() if isinstance(locator, _LogMinorLocator) else None
        locs = np.asarray(locator() if marks is None else marks, dtype=float)
        # as matplotlib: no minor tick where a major one is
        return locs[~np.isclose(locs[:, None], major[None, :], rtol=1e-10, atol=0).any(axis=1)] if major.size else locs

    def draw(self, renderer):
        if not self.get_visible() or not self._lines:
            return
        locs = self._locs()
        if not locs.size:
            return
        n = locs.size
        across = (np.repeat(locs, 3), np.tile([0.0, 1.0, np.nan], n))
        at = {"tick1": (locs, np.zeros(n)), "tick2": (locs, np.ones(n)), "grid": across}
        for kind, line in self._lines.items():
            x, y = at[kind]
            line.set_data(*((x, y) if self._axis.axis_name == "x" else (y, x)))
            line.draw(renderer)
        self.stale = False


class _InView(Locator):
    """The ticks of ``base`` within the view. matplotlib makes a tick object (two texts, three lines) for
    every location a locator returns, and most return one or two beyond each end, never drawn."""

    def __init__(self, base: Locator):
        self.base = base

    def set_axis(self, axis):
        super().set_axis(axis)
        self.base.set_axis(axis)

    def __call__(self):
        locs = np.asarray(self.base(), dtype=float)
        if not locs.size:
            return locs
        tr = self.axis.get_transform()
        lo, hi = sorted(tr.transform(np.asarray(self.axis.get_view_interval(), dtype=float)))
        with np.errstate(divide="ignore", invalid="ignore"):
            v = tr.transform(locs)
        tol = 1e-9 * (hi - lo)  # matplotlib draws the ticks within 1e-10 of the view's span
        return locs[(v >= lo - tol) & (v <= hi + tol)]

    def tick_values(self, vmin, vmax):
        return self.base.tick_values(vmin, vmax)

    def view_limits(self, vmin, vmax):
        return self.base.view_limits(vmin, vmax)


def _finish(fig: Figure) -> Figure:
    """Once the axes' scales, limits and grids are set (``semilogx`` resets the locators): major ticks only
    within the view (:class:`_InView`), the cheap minor ticks of log axes (:class:`_LogMinorLocator`) and
    all tick marks and grid lines drawn by :class:`_TickMarks`."""
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if not isinstance(axis.get_major_locator(), _InView):  # shared axes share their locators
                axis.set_major_locator(_InView(axis.get_major_locator()))
            if axis.get_scale() == "log" and not isinstance(axis.get_minor_locator(), _LogMinorLocator):
                axis.set_minor_locator(_LogMinorLocator())
        done = {(a._axis, a._which) for a in ax.artists if isinstance(a, _TickMarks)}
        for axis in (ax.xaxis, ax.yaxis):
            for which in ("major", "minor") if axis.get_scale() == "log" else ("major",):
                if (axis, which) not in done:
                    ax.add_artist(_TickMarks(axis, which))
    # an axis that shows no tick label (the inner axes of a shared grid) needs no tick objects at all: its
    # marks know their locator; it gets a ticker of its own (shared axes share one) that locates nothing
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            tick = axis.majorTicks[0]
            if not (tick.label1.get_visible() or tick.label2.get_visible()) and \
                    not isinstance(axis.get_major_locator(), NullLocator):
                axis.major = Ticker()
                axis.set_major_locator(NullLocator())
                axis.set_major_formatter(NullFormatter())
    return fig


def _title(ax, text: str, **kw) -> None:
    """An axes title at the top of the axes (no tick labels above any axes here): with its position
    given, matplotlib measures no tick labels to place it."""
    ax.set_title(text, y=1.0, **kw)


def _db(x):
    return 20 * np.log10(np.maximum(np.abs(x), 1e-300))


def _color(i: int) -> str:
    return f"C{i % 10}"


def decimate(x, y, n_bins: int, *, log: bool = False):
    """``(x, y)`` reduced to the smallest and the largest ``y`` (in their order) of each of ``n_bins``
    equal bins over ``x`` (increasing; log-spaced bins when ``log``, x > 0): at one or two bins per pixel
    of the figure, a line through them fills the same band as one through all points, peaks and notches
    kept. Curves of at most 2 ``n_bins`` points are returned as they are."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.size <= 2 * n_bins:
        return x, y
    u = np.log(x) if log else x
    k = np.minimum(((u - u[0]) / (u[-1] - u[0]) * n_bins).astype(int), n_bins - 1)
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    bins = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, x.size]))
    idx = np.arange(x.size)
    keep = [idx[:0]]
    for reduce, void in ((np.minimum, np.inf), (np.maximum, -np.inf)):  # NaN: neither minimum nor maximum
        yy = np.where(np.isfinite(y), y, void)
        best = reduce.reduceat(yy, starts)
        keep.append(np.minimum.reduceat(np.where(yy == best[bins], idx, x.size), starts))
    keep = np.unique(np.concatenate(keep))
    keep = keep[keep < x.size]
    return x[keep], y[keep]


def decimate_log(f, y, n_bins: int = 1500):
    """:func:`decimate` on log-spaced bins: spectra of many points on a log frequency axis."""
    return decimate(f, y, n_bins, log=True)


def _margin_text(m) -> str:
    """Legend text of a :class:`frdsynth.analysis.Margins`: crossover, PM and GM with their frequencies,
    disk margin; "none" for a margin without crossing."""
    def at(value, hz, unit):
        return f"{value:.1f}{unit} @ {hz:.0f} Hz" if np.isfinite(hz) else "none"
    fc = f"{m.crossover_hz:.0f} Hz" if np.isfinite(m.crossover_hz) else "none"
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


def _phase_axis(ax, phases, *, critical: bool, relevant=None) -> None:
    """Scale a phase axis (deg) to the curves ``phases`` (where the boolean arrays ``relevant`` are True,
    when given), ticks at a multiple of 15 deg; ``critical``: draw the -180 deg + k 360 deg lines that
    lie within that range."""
    masks = relevant if relevant is not None else [np.ones(np.shape(p), bool) for p in phases]
    vals = np.concatenate([np.asarray(p)[np.isfinite(p) & m] for p, m in zip(phases, masks)])
    if not vals.size:
        vals = np.concatenate([np.asarray(p)[np.isfinite(p)] for p in phases])
    lo, hi = float(vals.min()), float(vals.max())
    pad = max(0.04 * (hi - lo), 10.0)
    ax.set_ylim(lo - pad, hi + pad)
    span = hi - lo + 2 * pad
    ax.yaxis.set_major_locator(MultipleLocator(next((s for s in (15, 30, 45, 90, 180, 360, 720) if span / s <= 9),
                                                    1440)))
    if critical:
        for k in range(math.ceil((lo + 180) / 360), math.floor((hi + 180) / 360) + 1):
            ax.axhline(-180.0 + 360.0 * k, color="k", lw=0.8)


def _mag_axis(ax, curves_db, *, include=(), span_db: float = 140.0) -> None:
    """Scale a dB axis to the curves (and the levels ``include``), at most ``span_db`` below the top:
    the low-frequency gain of an integrator would otherwise squeeze the interesting region."""
    vals = np.concatenate([np.asarray(c)[np.isfinite(c)] for c in curves_db] + [np.asarray(include, float)])
    hi = float(vals.max())
    lo = max(float(vals.min()), hi - span_db)
    pad = max(0.04 * (hi - lo), 2.0)
    ax.set_ylim(lo - pad, hi + pad)


def std_band(H, std, k: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The band of every response within ``k`` standard deviations of ``H`` (a disk of radius k std around
    each point): its magnitude range in dB, (lower, upper), and its phase half-width in deg (180 where the
    disk holds 0, which leaves the phase undetermined; the lower magnitude is then -inf)."""
    H = np.asarray(H)
    r = k * np.asarray(std, dtype=float)
    mag = np.abs(H)
    lower = np.where(r < mag, _db(mag - np.minimum(r, mag)), -np.inf)
    half = np.where(r < mag, np.degrees(np.arcsin(np.clip(r / np.where(mag > 0, mag, 1.0), 0.0, 1.0))), 180.0)
    return lower, _db(mag + r), half


def fig_plant_bode(frd, *, title: str = "Plant frequency responses", sigma: float = 2.0) -> Figure:
    """Magnitude (dB) and unwrapped phase (deg, in (-360, 0] at the first frequency: a double integrator
    starts at -180 deg) of every plant and channel of an :class:`frdsynth.FRD`; when the data carry a
    ``std``, shaded bands hold every response within ``sigma`` standard deviations (:func:`std_band`)."""
    fig, (ax_m, ax_p), grid = _new(2, size=(9.0, 7.0))
    styles = ["-", "--", ":", "-."]
    phases, mags = [], []
    for j, ch in enumerate(frd.channel_names):
        for i, name in enumerate(frd.plant_names):
            h = frd.response[i, j]
            phases.append(unwrapped_phase_deg(h, frd.freq_hz))
            mags.append(_db(h))
            ax_m.semilogx(frd.freq_hz, mags[-1], styles[j % 4], color=_color(i), lw=0.8, label=f"{name} {ch}")
            ax_p.semilogx(frd.freq_hz, phases[-1], styles[j % 4], color=_color(i), lw=0.8)
            if frd.has_std:
                lower, upper, half = std_band(h, frd.std[i, j], sigma)
                ax_m.fill_between(frd.freq_hz, np.maximum(lower, mags[-1] - 200.0), upper, color=_color(i),
                                  alpha=0.2, lw=0)
                ax_p.fill_between(frd.freq_hz, phases[-1] - half, phases[-1] + half, color=_color(i), alpha=0.2,
                                  lw=0)
    _phase_axis(ax_p, phases, critical=False)
    _mag_axis(ax_m, mags)
    if frd.has_std:
        handles, labels = ax_m.get_legend_handles_labels()
        grid.legend_below(handles + [Patch(color="0.5", alpha=0.3, lw=0)], labels + [f"within ±{sigma:g}σ"],
                          ncol=min(frd.n_plants * frd.n_channels + 1, 6))
    else:
        grid.legend_below(*ax_m.get_legend_handles_labels(), ncol=min(frd.n_plants * frd.n_channels, 6))
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg] (unwrapped)")
    ax_p.set_xlabel("frequency [Hz]")
    _title(ax_m, title)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    return _finish(fig)



def fig_spectra(freq_hz, spectra: Mapping[str, np.ndarray], *, title: str = "Amplitude spectra",
                ylabel: str = "amplitude [nm/sqrt(Hz)]", xlim=None) -> Figure:
    """Log-log amplitude spectra: ``spectra`` maps a label to magnitudes on ``freq_hz`` (or to its own
    ``(freq_hz, magnitude)`` pair); ``xlim``: optional frequency range (Hz) shown. Each curve is
    reduced to the minimum and the maximum of 1500 log-spaced bins over the range (:func:`decimate_log`)."""
    fig = _figure((9.0, 5.0))
    grid = _Grid(fig, left=0.95)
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
    _title(ax, title)
    ax.grid(True, which="both", alpha=0.3)
    if len(spectra) <= 3:
        ax.legend(fontsize=MIN_FONT_PT)
    else:
        grid.legend_right(*ax.get_legend_handles_labels())
    return _finish(fig)


def fig_time_traces(t, traces: Mapping[str, np.ndarray], *, title: str = "Time traces",
                    ylabel: str = "position [nm]", limits=None) -> Figure:
    """One panel per trace (``traces``: label -> values on ``t`` in s); ``limits``: optional +-bounds
    per label drawn as dashed lines."""
    fig, axes, _ = _new(len(traces), size=(9.0, 2.4 * len(traces) + 0.6), left=1.0)
    for ax, (label, y) in zip(axes, traces.items()):
        ax.plot(t, y, lw=0.5)
        if limits and label in limits:
            for sgn in (-1, 1):
                ax.axhline(sgn * limits[label], color="r", ls="--", lw=0.8)
        ax.set_ylabel(f"{label}\n{ylabel}")
        ax.grid(True, alpha=0.3)
    _title(axes[0], title)
    axes[-1].set_xlabel("time [s]")
    return _finish(fig)


def fig_case_bars(case_labels, three_sigma_pct, max_abs_ycp_nm, *, stroke_limit_nm: float = 50.0,
                  reference=None, title: str = "Per-case scores") -> Figure:
    """Bars of 3 sigma(y_c) [% Tp] and max |y_cp| [nm] per case; ``reference``: optional
    (three_sigma_pct, max_abs_ycp_nm) sequences drawn as markers."""
    fig, (ax1, ax2), _ = _new(2, size=(8.0, 5.5))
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
    _title(ax1, title)
    for ax in (ax1, ax2):
        ax.grid(True, axis="y", alpha=0.3)
    return _finish(fig)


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
    fig, (ax_m, ax_p), grid = _new(2, size=(11.0, 7.6), top=TITLE_IN[11])
    f = np.asarray(freq_hz, dtype=float)
    handles, labels, mags, phases = [], [], [], []
    for i, (label, L) in enumerate(L_by_case.items()):
        m = margins.get(label) if margins else None
        phases.append(unwrapped_phase_deg(L, f, at_hz=m.crossover_hz if m is not None else None))
        mags.append(_db(L))
        (line,) = ax_m.semilogx(f, mags[-1], color=_color(i), lw=0.9)
        ax_p.semilogx(f, phases[-1], color=_color(i), lw=0.9)
        handles.append(line)
        labels.append(label if m is None else f"{label}: {_margin_text(m)}")
        if m is not None:
            _mark_margins(ax_m, ax_p, f, phases[-1], m, _color(i))
    ax_m.axhline(0, color="k", lw=0.8)
    _mag_axis(ax_m, mags, include=(0.0,))
    _phase_axis(ax_p, phases, critical=True, relevant=[m >= RELEVANT_LOOP_GAIN_DB for m in mags])
    if margins:
        handles += [Line2D([], [], marker="o", ls="none", mfc="none", color="k", mew=1.3),
                    Line2D([], [], color="k", lw=2.2)]
        labels += ["crossover (|L| = 1)", "margins: GM from 0 dB to |L|, PM from −180° to ∠L"]
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("∠L [deg] (unwrapped)")
    ax_p.set_xlabel("frequency [Hz]")
    _title(ax_m, title, fontsize=11)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlim(f[0], f[-1])
    grid.legend_below(handles, labels, ncol=1 if len(L_by_case) <= 2 else 2)
    return _finish(fig)


fig_open_loop_bode = fig_loop_bode  # the name ``frdsynth hdd simulate --plots`` calls


def fig_controller_bode(freq_hz, K_by_channel: Mapping[str, np.ndarray], *,
                        title: str = "Controller K") -> Figure:
    """Magnitude (dB) and unwrapped phase (deg, in (-180, 180] at the first frequency) of each controller
    channel (label -> complex K on ``freq_hz``, Hz)."""
    fig, (ax_m, ax_p), grid = _new(2, size=(11.0, 6.0), top=TITLE_IN[11])
    f = np.asarray(freq_hz, dtype=float)
    mags, phases = [], []
    for i, (label, K) in enumerate(K_by_channel.items()):
        mags.append(_db(K))
        phases.append(unwrapped_phase_deg(K, f, lowest=-180.0))
        ax_m.semilogx(f, mags[-1], color=_color(i), lw=1.0, label=label)
        ax_p.semilogx(f, phases[-1], color=_color(i), lw=1.0)
    _mag_axis(ax_m, mags)
    _phase_axis(ax_p, phases, critical=False)
    ax_m.set_ylabel("|K| [dB]")
    ax_p.set_ylabel("∠K [deg] (unwrapped)")
    ax_p.set_xlabel("frequency [Hz]")
    _title(ax_m, title, fontsize=11)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlim(f[0], f[-1])
    grid.legend_below(*ax_m.get_legend_handles_labels(), ncol=min(len(K_by_channel), 6))
    return _finish(fig)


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
    fig = _figure((11.0, 6.4))
    grid = _Grid(fig, 1, 2, left=0.75, right=0.2, top=SUPTITLE_IN, wspace=0.95)
    ax_z, ax_c = grid.subplots()
    circle = np.exp(1j * np.linspace(0.0, 2 * np.pi, 721))
    r_s = 10 ** (-s_bound_db / 20) if s_bound_db is not None else None
    handles, labels = [], []
    for i, (label, L) in enumerate(L_by_plant.items()):
        L = np.asarray(L)
        k = int(np.argmin(np.abs(1.0 + L)))
        for ax, z in ((ax_z, L), (ax_c, log_radius(L))):
            (line,) = ax.plot(z.real, z.imag, color=_color(i), lw=0.9)
            ax.plot([z[k].real], [z[k].imag], "x", color=_color(i), ms=7, mew=1.6)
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
    _title(ax_z, "around the unit circle (linear)", fontsize=10)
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
    _title(ax_c, "whole curve, radius log₂(1 + |L|)", fontsize=10)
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
    return _finish(fig)


def fig_sensitivity(freq_hz, S_by_case: Mapping[str, np.ndarray], *, inverse_weight=None,
                    title: str = "Sensitivity |S|") -> Figure:
    """|S| in dB per case (label -> complex or magnitude on ``freq_hz``); ``inverse_weight``: optional
    bound |1/W_S| on the same grid, dashed."""
    fig, (ax,), grid = _new(1, size=(8.0, 5.5))
    for i, (label, S) in enumerate(S_by_case.items()):
        ax.semilogx(freq_hz, _db(S), color=_color(i), lw=0.8, label=label)
    if inverse_weight is not None:
        ax.semilogx(freq_hz, _db(inverse_weight), "k--", lw=1.0, label="|1/W|")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|S| [dB]")
    _title(ax, title)
    ax.grid(True, which="both", alpha=0.3)
    grid.legend_below(*ax.get_legend_handles_labels(), ncol=5)
    return _finish(fig)


def save_figure(fig: Figure, path, *, dpi: int = 110) -> None:
    """Write ``fig`` as an image (format from the suffix)."""
    fig.savefig(path, dpi=dpi)


# ---------------------------------------------------------------- figures of the HTML design report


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
    fig = _figure((11.0, 3.4 * nrows + 0.9))
    grid = _Grid(fig, nrows, ncols, top=SUPTITLE_IN, hspace=ROW_GAP_IN)
    axes = grid.subplots(len(panels))
    legend: dict[str, object] = {}
    styles: dict[str, tuple] = {}
    for ax, (panel_title, ylabel, responses, bounds) in zip(axes, panels):
        curves = []
        for i, (label, H) in enumerate(responses.items()):
            curves.append(_db(H))
            (line,) = ax.semilogx(f, curves[-1], color=_color(i), lw=0.9)
            legend.setdefault(label, line)
        for label, f_b, b_db in bounds:
            color, dashes = styles.setdefault(label, _BOUND_STYLES[len(styles) % len(_BOUND_STYLES)])
            (line,) = ax.semilogx(f_b, b_db, color=color, ls=dashes, lw=1.6)
            legend.setdefault(label, line)
            curves.append(np.asarray(b_db, dtype=float))
        _mag_axis(ax, curves, span_db=span_db)
        _title(ax, panel_title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.set_xlabel("frequency [Hz]")
        ax.set_xlim(f[0], f[-1])
        ax.grid(True, which="both", alpha=0.3)
    grid.legend_below(legend.values(), legend.keys(), ncol=min(len(legend), 5))
    fig.suptitle(title, fontsize=11)
    return _finish(fig)


def fig_score_comparison(case_numbers, series, *, stroke_limit_nm: float = 50.0,
                         title: str = "Per-case scores") -> Figure:
    """max |y_cp| [nm] (left) and 3 sigma(y_c) [% Tp] (right) per case for several controllers.

    ``series`` maps a label to ``(three_sigma_pct, max_abs_ycp_nm)`` sequences aligned with
    ``case_numbers`` (NaN where a value is missing); the PZT stroke limit is drawn as a red line.
    """
    fig = _figure((11.0, 4.2))
    grid = _Grid(fig, 1, 2, left=0.75, top=SUPTITLE_IN)
    ax_p, ax_c = grid.subplots()
    x = np.asarray(case_numbers)
    markers = ["o", "s", "^", "D", "v"]
    n = max(len(series), 1)
    for i, (label, (sigma, ycp)) in enumerate(series.items()):
        dx = (i - (n - 1) / 2) * 0.12
        style = {"marker": markers[i % 5], "ls": "none", "color": _color(i), "ms": 6, "label": label}
        ax_p.plot(x + dx, ycp, **style)
        ax_c.plot(x + dx, sigma, **style)
    ax_p.axhline(stroke_limit_nm, color="r", ls="--", lw=1.0, label=f"stroke limit {stroke_limit_nm:g} nm")
    ax_p.set_ylim(0, stroke_limit_nm * 1.12)
    top = max((np.nanmax(np.asarray(s, dtype=float)) for s, _ in series.values()
               if np.isfinite(np.asarray(s, dtype=float)).any()), default=1.0)
    ax_c.set_ylim(0, top * 1.15)
    _title(ax_p, "max |y_cp|", fontsize=10)
    _title(ax_c, "3σ(y_c)", fontsize=10)
    ax_p.set_ylabel("[nm]")
    ax_c.set_ylabel("[% track pitch]")
    for ax in (ax_p, ax_c):
        ax.set_xticks(x)
        ax.set_xlabel("case")
        ax.grid(True, alpha=0.3)
    grid.legend_below(*ax_p.get_legend_handles_labels())
    fig.suptitle(title, fontsize=11)
    return _finish(fig)


def fig_position_traces(t, y_cp_by_case, y_c_by_case, *, stroke_limit_nm: float = 50.0,
                        track_pitch_nm: float | None = None, title: str = "Time traces") -> Figure:
    """Overlaid traces of y_cp (top) and y_c (bottom), label -> values in nm on ``t`` (s).

    The stroke limit (+-``stroke_limit_nm``) is drawn dashed on the y_cp panel; when ``track_pitch_nm``
    is given, a right axis shows y_c in % of the track pitch. The cases are named below the axes.
    """
    fig, (ax_p, ax_c), grid = _new(2, size=(11.0, 6.0), top=TITLE_IN[11], right=0.75 if track_pitch_nm else 0.3)
    # about a point per pixel column: the extremes of 1000 bins over the ~940 pixels of the axes
    for i, (label, y) in enumerate(y_cp_by_case.items()):
        ax_p.plot(*decimate(t, y, TRACE_BINS), color=_color(i), lw=0.5, label=label)
    for i, (label, y) in enumerate(y_c_by_case.items()):
        ax_c.plot(*decimate(t, y, TRACE_BINS), color=_color(i), lw=0.5)
    for sgn in (-1, 1):
        ax_p.axhline(sgn * stroke_limit_nm, color="r", ls="--", lw=1.0)
    ax_p.set_ylabel("y_cp [nm]")
    ax_c.set_ylabel("y_c [nm]")
    if track_pitch_nm:
        sec = ax_c.secondary_yaxis("right", functions=(lambda v: v / track_pitch_nm * 100,
                                                        lambda p: p * track_pitch_nm / 100))
        sec.set_ylabel("[% Tp]")
    ax_c.set_xlabel("time [s]")
    _title(ax_p, title, fontsize=11)
    for ax in (ax_p, ax_c):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(t[0], t[-1])
    grid.legend_below(*ax_p.get_legend_handles_labels(), ncol=min(len(y_cp_by_case), 9))
    return _finish(fig)


def fig_iterations(objective, *, bounds=None, title: str = "Objective history") -> Figure:
    """The objective (and optional bounds, NaN where absent) per iteration; log scale when all
    values are positive."""
    fig, (ax,), _ = _new(1, size=(7.0, 3.6), left=1.0, right=0.2, top=TITLE_IN[11])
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
    _title(ax, title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=MIN_FONT_PT)
    return _finish(fig)


def fig_learning(revolutions, update_rms: Mapping[str, np.ndarray], table_nm, reference_nm=None, *,
                 title: str = "RRO-learning table") -> Figure:
    """Left: the RMS of the table's update per revolution (log scale), one line per case; right: the
    table after the last revolution and, dashed, the reference it should approach (when known)."""
    fig, axes, _ = _new(2, sharex=False, size=(9.0, 6.2), left=1.0, right=0.2, top=TITLE_IN[11])
    ax, bx = axes
    for i, (label, v) in enumerate(update_rms.items()):
        v = np.asarray(v, dtype=float)
        ok = v > 0
        ax.semilogy(np.asarray(revolutions)[ok], v[ok], lw=0.9, color=_color(i), label=label)
    ax.set_xlabel("revolution")
    ax.set_ylabel("RMS update [nm]")
    _title(ax, title, fontsize=10)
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
    return _finish(fig)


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
    fig = _figure((11.0, 2.6 * nrows + 0.8))
    # titles of two 9 pt lines above each row; between the columns no y tick labels (shared), but the x
    # tick labels at the ends of two neighbouring axes
    grid = _Grid(fig, nrows, ncols, left=0.75, top=0.78, hspace=0.48, wspace=0.32)
    axes = grid.subplots(len(labels), sharex=True, sharey=True)
    t = np.asarray(t)
    for ax, label in zip(axes, labels):
        # y_c on top: it is usually the narrower band
        for y, color, name in ((y_cp_by_case[label], "C1", "y_cp"), (y_c_by_case[label], "C0", "y_c")):
            tb, lo, hi = _envelope(t, np.asarray(y), n_bins)
            ax.fill_between(tb, scale * lo, scale * hi, color=color, alpha=0.7, lw=0, label=name)
        for sgn in (-1, 1):
            ax.axhline(sgn * stroke_limit_nm, color="r", ls="--", lw=0.8)
        _title(ax, subtitles.get(label, label) if subtitles else label, fontsize=MIN_FONT_PT)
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
    return _finish(fig)
