"""The report's figures: every text at least 9 pt, none cut off or overlapping another, long legends below
the axes, phases unwrapped and their axes scaled to the data, the Nyquist plot's reference curves; the
cheap ticks draw exactly matplotlib's, decimated curves keep their extremes."""

from __future__ import annotations

import io

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.text import Text
from PIL import Image

from frdsynth.analysis import closed_loop, margins
from frdsynth.frd import FRD
from frdsynth.hdd import benchmark_frd, design_grid, example_controller
from frdsynth.report import figures as F
from frdsynth.report import hdd_figures as H
from frdsynth.report import layout as L
from frdsynth.report import markup as M


@pytest.fixture(scope="module")
def loops():
    frd = benchmark_frd(design_grid(300), [1, 2, 3])
    cl = closed_loop(frd, example_controller())
    return frd, cl, list(frd.plant_names)


def _all_figures(loops) -> dict[str, Figure]:
    frd, cl, names = loops
    f = frd.freq_hz
    L = dict(zip(names, cl.L))
    m = dict(zip(names, margins(cl)))
    t = np.linspace(0.1, 0.2, 6000)
    bound = (f, np.full(f.size, 6.0))
    panels = [("|S|", "|S| [dB]", dict(zip(names, cl.S)), [("S ≤ 6 dB", *bound)]),
              ("|T|", "|T| [dB]", dict(zip(names, cl.T)), []),
              ("|U_vcm|", "|U_vcm| [dB]", dict(zip(names, cl.U[:, 0])), [("U bound", f, np.full(f.size, 30.0))])]
    with_std = FRD(frd.omega, frd.response, frd.Ts, frd.plant_names, frd.channel_names,
                   std=np.abs(frd.response) * np.geomspace(0.01, 2.0, f.size))  # 2σ beyond |G| at the top
    return {
        "plant_bode": F.fig_plant_bode(frd),
        "plant_bode_std": F.fig_plant_bode(with_std),
        "spectra": F.fig_spectra(f, {f"s{i}": np.abs(cl.S[0]) * (i + 1) for i in range(5)}),
        "time_traces": F.fig_time_traces(np.arange(10.0), {"y_c": np.ones(10), "y_cp": np.ones(10)},
                                         limits={"y_cp": 50}),
        "case_bars": H.fig_case_bars([1, 2], [13.0, 14.0], [14.0, 15.0], reference=([13.1, 14.1], [14.1, 15.1])),
        "loop_bode": F.fig_loop_bode(f, L, margins=m),
        "open_loop_bode": F.fig_open_loop_bode(f, L),
        "controller_bode": F.fig_controller_bode(f, dict(zip(frd.channel_names, cl.U[0] / cl.S[0]))),
        "nyquist": F.fig_nyquist(L, s_bound_db=6.0),
        "sensitivity": F.fig_sensitivity(f, dict(zip(names, cl.S)), inverse_weight=2 * np.ones(f.size)),
        "closed_loop_maps": F.fig_closed_loop_maps(f, panels, title="maps"),
        "score_comparison": H.fig_score_comparison([1, 2], {"a": ([9.0, 9.1], [15.0, 14.0]),
                                                            "b": ([13.0, 13.1], [14.0, 14.5])}),
        "position_traces": H.fig_position_traces(t, {"case 1": np.sin(t * 900)}, {"case 1": np.cos(t * 900)},
                                                 track_pitch_nm=52.7),
        "iterations": F.fig_iterations([3.0, 2.0, 1.5], bounds=[np.nan, 2.1, 1.6]),
        # one decade tick in view over about a decade: matplotlib labels some minor ticks
        "iterations_decade": F.fig_iterations([21.6, 3.35, 2.47], bounds=[np.nan, 3.7, 2.55]),
        "case_envelopes": H.fig_case_envelopes(t, {"case 1": np.sin(t * 900)}, {"case 1": np.cos(t * 900)},
                                               subtitles={"case 1": "case 1\n3σ 9 %"}),
        "case_envelopes_7": H.fig_case_envelopes(  # a partly filled last row
            t, {f"case {i}": np.sin(t * 900 + i) for i in range(7)}, {f"case {i}": np.cos(t * 900) for i in range(7)},
            scale=1.0, subtitles={f"case {i}": f"case {i}\n3σ 9 %" for i in range(7)}),
    }


@pytest.fixture(scope="module")
def figures(loops):
    return _all_figures(loops)


def drawn_texts(fig: Figure):
    """(text, window extent in pixels) of every text ``fig`` draws (after drawing it): of the tick labels
    only those of the ticks in the view."""
    renderer = fig.canvas.get_renderer()
    tick_labels, drawn = set(), []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            tol = 1e-9 * abs(hi - lo)
            for ticks, locs in ((axis.majorTicks, axis.get_majorticklocs()), (axis.minorTicks, axis.get_minorticklocs())):
                for i, tick in enumerate(ticks):
                    tick_labels.update((tick.label1, tick.label2))
                    if i < len(locs) and lo - tol <= locs[i] <= hi + tol:
                        drawn += [t for t in (tick.label1, tick.label2) if t.get_visible() and t.get_text().strip()]
    drawn += [t for t in fig.findobj(Text) if t not in tick_labels and t.get_visible() and t.get_text().strip()]
    return [(t.get_text(), t.get_window_extent(renderer)) for t in drawn]


def layout_faults(fig: Figure, dpi: int = 100) -> list:
    """Texts of ``fig`` drawn at ``dpi`` that stick out of the figure or overlap another text."""
    M.figure_pixels(fig, dpi=dpi)
    width, height = fig.bbox.width, fig.bbox.height
    texts = drawn_texts(fig)
    faults = [("cut off", s, b.bounds) for s, b in texts
              if b.x0 < -0.5 or b.y0 < -0.5 or b.x1 > width + 0.5 or b.y1 > height + 0.5]
    for i, (s, a) in enumerate(texts):
        for t, b in texts[i + 1:]:
            if min(a.x1, b.x1) - max(a.x0, b.x0) > 0.5 and min(a.y1, b.y1) - max(a.y0, b.y0) > 0.5:
                faults.append(("overlap", s, t))
    return faults


def test_figures_render(figures, tmp_path):
    for name, fig in figures.items():
        assert isinstance(fig, Figure)
        F.save_figure(fig, tmp_path / f"{name}.png")
        assert (tmp_path / f"{name}.png").stat().st_size > 1000, name


def test_every_text_is_at_least_9_pt(figures):
    for name, fig in figures.items():
        fig.draw_without_rendering()  # creates the tick labels
        texts = [t for t in fig.findobj(Text) if t.get_text().strip() and t.get_visible()]
        assert texts, name
        small = [(t.get_text(), t.get_fontsize()) for t in texts if t.get_fontsize() < L.MIN_FONT_PT]
        assert not small, (name, small)
        for legend in fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]:
            assert all(t.get_fontsize() >= 9 for t in legend.get_texts()), name


def test_long_legends_sit_below_the_axes(figures):
    for name in ("loop_bode", "nyquist", "closed_loop_maps", "plant_bode", "sensitivity", "position_traces",
                 "controller_bode", "score_comparison", "case_envelopes"):
        fig = figures[name]
        assert len(fig.legends) == 1, name
        assert not any(ax.get_legend() for ax in fig.axes), name
        fig.draw_without_rendering()
        legend_top = fig.legends[0].get_window_extent().y1
        plot_bottom = min(ax.get_window_extent().y0 for ax in fig.axes if ax.get_visible())
        assert legend_top <= plot_bottom, name


def test_loop_bode_phase_is_unwrapped_and_scaled_to_the_data(figures, loops):
    _, _, names = loops
    fig = figures["loop_bode"]
    _, ax_p = fig.axes
    curves = [ln for ln in ax_p.get_lines() if len(ln.get_ydata()) > 2]
    assert len(curves) == len(names)
    lo, hi = ax_p.get_ylim()
    for ln in curves:
        assert np.max(np.abs(np.diff(ln.get_ydata()))) < 180  # no wrapping spike
    span = max(np.ptp(ln.get_ydata()) for ln in curves)
    assert hi - lo < span + 200  # no reference line far outside the data stretches the axis
    levels = [ln.get_ydata()[0] for ln in ax_p.get_lines() if len(ln.get_ydata()) == 2
              and ln.get_ydata()[0] == ln.get_ydata()[1] and ln.get_xdata()[0] == 0]
    assert levels and all(lo <= v <= hi and (v + 180) % 360 == 0 for v in levels)
    legend = [t.get_text() for t in fig.legends[0].get_texts()][:len(names)]
    assert all(" Hz, GM " in t and "disk α" in t for t in legend)


def test_phase_anchor():
    f = np.geomspace(1, 1000, 400)
    H = np.exp(-1j * (np.pi + 2 * np.pi * f / 200))  # -180 deg falling 360 deg per 200 Hz
    ph = F.unwrapped_phase_deg(H, f, at_hz=130.0)
    assert -360 < np.interp(130.0, f, ph) <= 0
    assert np.max(np.abs(np.diff(ph))) < 180
    assert -180 < F.unwrapped_phase_deg(H, f, lowest=-180.0)[0] <= 180


def test_nyquist_reference_curves_and_views(figures):
    fig = figures["nyquist"]
    ax_z, ax_c = fig.axes
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "critical point −1" in labels and "unit circle |L| = 1" in labels
    assert "|S| ≤ 6.0 dB: |1 + L| ≥ 0.50" in labels
    x0, x1 = ax_z.get_xlim()
    y0, y1 = ax_z.get_ylim()
    assert x0 <= -2 and x1 >= 1 and y0 <= -1.5 and y1 >= 1.5 and x1 - x0 <= 5  # around the unit circle
    # the compressed view keeps -1 and the unit circle in place and shows the whole curve
    assert np.isclose(F.log_radius(np.array([-1.0]))[0], -1.0)
    assert np.isclose(abs(F.log_radius(np.array([1j]))[0]), 1.0)
    curve = next(ln for ln in ax_c.get_lines() if len(ln.get_xdata()) > 100)
    cx0, cx1 = ax_c.get_xlim()
    assert cx0 <= np.min(curve.get_xdata()) and np.max(curve.get_xdata()) <= cx1


def test_no_text_is_cut_off_or_overlaps_another(figures):
    # the margins are fixed in inches (no layout engine): every text must still fit
    for name, fig in figures.items():
        assert not layout_faults(fig), (name, layout_faults(fig))


def test_partly_filled_grid_labels_the_lowest_axes_of_each_column(figures):
    fig = figures["case_envelopes_7"]
    assert len(fig.axes) == 7  # no hidden placeholder axes
    fig.draw_without_rendering()
    labelled = [ax for ax in fig.axes if ax.get_xlabel()]
    assert labelled == fig.axes[4:]  # case 4, 5 (row 2 has only case 6 in the first column)
    for ax in fig.axes:
        shown = any(t.get_visible() for t in ax.get_xticklabels())
        assert shown == (ax in labelled)


# one figure of each kind of axes the cheap ticks draw: log frequency axes with a std band, linear time axes,
# bars, the Nyquist plot's equal axes, a log axis over about a decade (matplotlib labels minor ticks) and a
# partly filled grid of axes (the others under the slow marker: 6.5 s for all 17, rendered twice)
TICK_KINDS = ("plant_bode_std", "time_traces", "case_bars", "nyquist", "iterations_decade", "case_envelopes_7")


@pytest.mark.parametrize("which", [pytest.param("kinds"), pytest.param("all", marks=pytest.mark.slow)])
def test_cheap_ticks_draw_what_matplotlib_draws(loops, figures, monkeypatch, which):
    """The tick marks and grid lines drawn as one line per axis (and the log axes' minor ticks without
    tick objects) give the pixels of matplotlib's own ticks."""
    ours = {k: v for k, v in figures.items() if which == "all" or k in TICK_KINDS}
    for module in (F, H):  # layout.finish, as the figure modules call it
        monkeypatch.setattr(module, "finish", lambda fig: fig)
    native = _all_figures(loops)
    assert set(TICK_KINDS) <= set(native)
    for name, fig in ours.items():
        a = np.asarray(M.figure_pixels(fig, dpi=100), dtype=int)
        b = np.asarray(M.figure_pixels(native[name], dpi=100), dtype=int)
        assert a.shape == b.shape, name
        assert (np.abs(a - b) > 8).mean() < 1e-4, name


def test_figure_pixels_are_those_of_savefig(figures):
    fig = figures["nyquist"]
    for dpi in (100, 130):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        ref = np.asarray(Image.open(buf))
        assert (ref[..., 3] == 255).all()  # opaque: the RGB image loses nothing
        assert np.array_equal(np.asarray(M.figure_pixels(fig, dpi=dpi)), ref[..., :3])
    png = Image.open(io.BytesIO(__import__("base64").b64decode(M.png_base64(M.figure_pixels(fig, dpi=100), dpi=100))))
    assert png.mode == "RGB" and png.size == (1100, 640)


def test_std_band_holds_every_response_within_k_sigma():
    """The shaded band of the plants: sampled responses within the disk |G' - G| <= k std fall inside its
    magnitude range and phase half-width, and its edges are reached (the radial and tangent points)."""
    rng = np.random.default_rng(5)
    G = np.array([1.0 + 0.5j, -0.2 + 0.1j, 3.0j, 0.05])
    std = np.array([0.1, 0.2, 0.4, 0.05])  # 2σ: inside, beyond |G|, inside, beyond
    lower, upper, half = F.std_band(G, std, 2.0)
    r = 2 * std[:, None] * np.sqrt(rng.uniform(size=(4, 4000)))
    samples = G[:, None] + r * np.exp(2j * np.pi * rng.uniform(size=(4, 4000)))
    mag_db = 20 * np.log10(np.abs(samples))
    dphase = np.degrees(np.abs(np.angle(samples / G[:, None])))
    assert np.all(mag_db <= upper[:, None] + 1e-9) and np.all(mag_db >= lower[:, None] - 1e-9)
    assert np.all(dphase <= half[:, None] + 1e-9)
    inside = 2 * std < np.abs(G)
    np.testing.assert_allclose(upper, 20 * np.log10(np.abs(G) + 2 * std), rtol=1e-12)
    np.testing.assert_allclose(lower[inside], 20 * np.log10(np.abs(G[inside]) - 2 * std[inside]), rtol=1e-12)
    np.testing.assert_allclose(half[inside], np.degrees(np.arcsin(2 * std[inside] / np.abs(G[inside]))), rtol=1e-12)
    assert np.all(lower[~inside] == -np.inf) and np.all(half[~inside] == 180.0)  # the disk holds 0: any phase
    # the figure shades one band per plant and channel, on magnitude and phase, and says what it is
    frd = FRD(2 * np.pi * np.geomspace(1, 400, 50), np.ones((2, 1, 50)) * (1 + 1j), 1e-3, std=0.1 * np.ones((2, 1, 50)))
    fig = F.fig_plant_bode(frd, sigma=2.0)
    assert [len(ax.collections) for ax in fig.axes] == [2, 2]
    assert any("±2σ" in t.get_text() for t in fig.legends[0].get_texts())


def test_decimate_keeps_the_extremes_in_order():
    rng = np.random.default_rng(0)
    x = np.geomspace(10.0, 1e5, 20_000)
    y = rng.standard_normal(x.size).cumsum()
    y[1234] = 1e3  # a spike and a notch survive
    y[15_000] = -1e3
    y[777] = np.nan
    for log in (False, True):
        xd, yd = L.decimate(x, y, 500, log=log)
        assert xd.size <= 1000 and np.all(np.diff(xd) > 0)
        edges = np.geomspace(x[0], x[-1], 501) if log else np.linspace(x[0], x[-1], 501)
        k = np.minimum(np.searchsorted(edges, x, side="right") - 1, 499)
        kd = np.minimum(np.searchsorted(edges, xd, side="right") - 1, 499)
        for b in (0, 17, 250, 499):
            assert np.nanmax(y[k == b]) == np.max(yd[kd == b]) and np.nanmin(y[k == b]) == np.min(yd[kd == b])
        assert 1e3 in yd and -1e3 in yd and not np.isnan(yd).any()
    short = np.arange(10.0)
    assert L.decimate(short, short, 500)[0] is not None and L.decimate(short, short, 500)[0].size == 10
