"""The layout of every report figure: axes on grids whose margins and gaps are fixed in inches
(:class:`Grid`), sized for the labels each figure has; only a legend's size is measured. No layout engine
runs: saving draws a figure once, without the text-measuring passes of constrained layout, which cost more
than the drawing. Minor ticks of log axes need no matplotlib tick object each (:class:`_LogMinorLocator`),
all tick marks and grid lines of an axis are drawn as one line (:class:`_TickMarks`); long curves are
reduced to what the figure's width resolves (:func:`decimate`). No text is smaller than
:data:`MIN_FONT_PT`.

Every figure is made by :func:`new_figure` or :func:`stacked_axes` and handed back through :func:`finish`
once its scales, limits and grids are set.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axis import Ticker
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import (
    Locator,
    LogLocator,
    MultipleLocator,
    NullFormatter,
    NullLocator,
)

MIN_FONT_PT = 9.0  # the smallest text of every figure: legible at the report's width

# ---------------------------------------------------------------- layout (inches)
# below the lowest axes: tick labels (10 pt, with superscripts on log axes) and an x label
X_LABELS_IN = 0.56
EDGE_IN = 0.06  # between a legend or a title and the figure's edge
LEFT_IN = 0.85  # y tick labels of up to five characters and a y label
TITLE_IN = {12: 0.36, 11: 0.34}  # one axes title of that size (pt) above the axes
SUPTITLE_IN = 0.58  # a figure title (11 pt) above axes titles (10 pt)
ROW_GAP_IN = 0.84  # between rows of axes that each have x tick labels, an x label and a title
TRACE_BINS = 1000  # bins of a time trace's extremes (fig_position_traces): its axes are ~940 pixels wide


class Grid:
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


def new_figure(size) -> Figure:
    fig = Figure(figsize=size, layout="none")
    FigureCanvasAgg(fig)
    return fig


def stacked_axes(nrows: int = 1, *, sharex: bool = True, size=(8.0, 5.0), **grid_kw):
    """A figure with ``nrows`` stacked axes (shared x: the gaps hold no tick labels)."""
    fig = new_figure(size)
    grid = Grid(fig, nrows, 1, **({"hspace": 0.18 if sharex else ROW_GAP_IN} | grid_kw))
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
        self._major = axis.get_major_locator()  # kept: an axis without labels is given none (finish)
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


def finish(fig: Figure) -> Figure:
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


def axes_title(ax, text: str, **kw) -> None:
    """An axes title at the top of the axes (no tick labels above any axes here): with its position
    given, matplotlib measures no tick labels to place it."""
    ax.set_title(text, y=1.0, **kw)


def bode_labels(ax_m, ax_p, ylabels: tuple[str, str], title: str, *, freq_hz=None, **title_kw) -> None:
    """The labels of a magnitude-over-phase pair (``ylabels``: magnitude's, phase's), the title above the
    magnitude (``title_kw``: e.g. its ``fontsize``), the grids and, with ``freq_hz``, its frequency range."""
    ax_m.set_ylabel(ylabels[0])
    ax_p.set_ylabel(ylabels[1])
    ax_p.set_xlabel("frequency [Hz]")
    axes_title(ax_m, title, **title_kw)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
        if freq_hz is not None:
            ax.set_xlim(freq_hz[0], freq_hz[-1])


def db(x):
    return 20 * np.log10(np.maximum(np.abs(x), 1e-300))


def cycle_color(i: int) -> str:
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


def phase_axis(ax, phases, *, critical: bool, relevant=None) -> None:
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


def mag_axis(ax, curves_db, *, include=(), span_db: float = 140.0) -> None:
    """Scale a dB axis to the curves (and the levels ``include``), at most ``span_db`` below the top:
    the low-frequency gain of an integrator would otherwise squeeze the interesting region."""
    vals = np.concatenate([np.asarray(c)[np.isfinite(c)] for c in curves_db] + [np.asarray(include, float)])
    hi = float(vals.max())
    lo = max(float(vals.min()), hi - span_db)
    pad = max(0.04 * (hi - lo), 2.0)
    ax.set_ylim(lo - pad, hi + pad)
