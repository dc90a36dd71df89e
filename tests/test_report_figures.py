import numpy as np
from matplotlib.figure import Figure

from frdsynth.analysis import closed_loop, margins
from frdsynth.hdd import benchmark_frd, design_grid, example_controller
from frdsynth.report import figures as F


def test_figures(tmp_path):
    frd = benchmark_frd(design_grid(300), [1, 2])
    cl = closed_loop(frd, example_controller())
    names = list(frd.plant_names)
    figs = [
        F.fig_plant_bode(frd),
        F.fig_spectra(frd.freq_hz, {"a": np.abs(cl.S[0])}),
        F.fig_time_traces(np.arange(10.0), {"y_c": np.ones(10), "y_cp": np.ones(10)}, limits={"y_cp": 50}),
        F.fig_case_bars([1, 2], [13.0, 14.0], [14.0, 15.0], reference=([13.1, 14.1], [14.1, 15.1])),
        F.fig_open_loop_bode(frd.freq_hz, dict(zip(names, cl.L)), margins=dict(zip(names, margins(cl)))),
        F.fig_loop_bode(frd.freq_hz, dict(zip(names, cl.L)), margins=dict(zip(names, margins(cl)))),
        F.fig_sensitivity(frd.freq_hz, dict(zip(names, cl.S)), inverse_weight=2 * np.ones(300)),
    ]
    legend = [t.get_text() for t in figs[5].axes[0].get_legend().get_texts()]
    assert all(" Hz, GM " in t and "disk α" in t for t in legend)
    for i, fig in enumerate(figs):
        assert isinstance(fig, Figure)
        F.save_figure(fig, tmp_path / f"f{i}.png")
        assert (tmp_path / f"f{i}.png").stat().st_size > 1000
