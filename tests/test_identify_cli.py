"""``frdsynth identify`` at the command line: the FRD file it writes (read back by ``read_frd`` with its
std), what it prints, the options refused with one line and exit 2, and the report (self-contained,
every figure's text at least 9 pt, matplotlib only in the report layer)."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.text import Text
from scipy import io as sio

import _identify_plants as P
from frdsynth.cli import main
from frdsynth.identify import IdentifySettings, identify, read_records
from frdsynth.identify.excitation import prbs
from frdsynth.io.frd_files import read_frd
from frdsynth.report import identify as R


@pytest.fixture(scope="module")
def records_dir(tmp_path_factory):
    """Two units measured with a PRBS of 127 samples x 5, as MATLAB users save them."""
    d = tmp_path_factory.mktemp("records")
    rng = np.random.default_rng(5)
    for name, gain in (("unit1", 1.0), ("unit2", 1.2)):
        u = np.tile(prbs(127), 5)
        y = P.simulate(P.plant(gain=gain), u) + 0.01 * rng.standard_normal(u.size)
        sio.savemat(d / f"{name}.mat", {"u": u[:, None], "y": y[:, None], "Ts": P.TS})
    return d


def _run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_identify_writes_an_frd_that_read_frd_reads_with_its_std(records_dir, tmp_path):
    out = tmp_path / "g.npz"
    res = _run(["identify", records_dir / "unit1.mat", records_dir / "unit2.mat", "--channel", "motor", "--out", out,
                "--report", tmp_path / "rep"])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    assert lines[0].startswith("unit1, channel motor (input u): periodic, period 127 samples (1.27 s, found), 4 "
                               "periods averaged after dropping 1 per record; 63 excited bins 0.7874-49.61 Hz")
    assert lines[2] == (f"wrote {out} (2 plant(s) x 1 channel(s) x 63 frequencies 0.7874-49.61 Hz; std and periods)")
    assert re.fullmatch(rf"wrote {re.escape(str(tmp_path / 'rep' / 'identify.html'))} \(\d+\.\d s\)", lines[3])
    arrays = np.load(out)
    assert sorted(arrays.files) == ["Ts", "channel_names", "freq_hz", "periods", "plant_names", "response", "std"]
    frd = read_frd(out)
    assert frd.plant_names == ("unit1", "unit2") and frd.channel_names == ("motor",) and frd.Ts == P.TS
    np.testing.assert_array_equal(frd.std, arrays["std"])
    np.testing.assert_array_equal(arrays["periods"], [[4], [4]])
    for i, gain in enumerate((1.0, 1.2)):
        z = np.abs(frd.response[i, 0] - P.response(P.plant(gain=gain), frd.freq_hz)) / frd.std[i, 0]
        assert np.mean(z <= P.WITHIN) >= P.SHARE


@pytest.mark.parametrize("args, message", [
    (["--period", "127", "--no-period"], "--period and --no-period contradict each other: give one"),
    (["--out", "{tmp}/g.csv"], "an identified FRD is written as .npz"),
    (["--input", "u", "--channel", "a", "--channel", "b"], "2 --channel name(s) for 1 --input(s): give one per input"),
    (["--period", "1"], "--period must be an integer >= 2 (got 1)"),
    (["--reference", "r"], "unit1.mat: no reference 'r' (the file holds u, y)"),
    (["--ts", "0.02"], "unit1.mat: variable 'Ts' is 0.01 s but --ts 0.02 was given"),
    (["--segment", "8"], "--segment must be an integer >= 16 (got 8)"),
])
def test_bad_options_are_one_line_and_exit_2(records_dir, tmp_path, args, message):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "g.npz")]
    res = _run(["identify", records_dir / "unit1.mat", *args])
    assert res.exit_code == 2, res.output
    (line,) = res.output.strip().splitlines()
    assert line.startswith("frdsynth: error: ") and message in line, line
    assert not (tmp_path / "g.npz").exists()


def test_the_report_is_self_contained(records_dir, tmp_path):
    _run(["identify", records_dir / "unit1.mat", "--no-period", "--out", tmp_path / "g.npz", "--report", tmp_path])
    page = (tmp_path / "identify.html").read_text()
    assert page.count("<img ") == 4  # Bode, coherence (Welch), excitation, records
    assert not re.search(r'(src|href)="(?!data:|#)', page)
    assert "Welch: 18 segments of 64 samples, 50 % overlap, n_d = 16.2" in page


def test_figure_text_is_at_least_9_pt(records_dir):
    records = read_records([records_dir / "unit1.mat", records_dir / "unit2.mat"])
    res = identify(records, IdentifySettings(periodic=False))
    frd = res.frd
    figures = [R.fig_bode_bands(frd.freq_hz, frd.response[:, 0], frd.std[:, 0], frd.plant_names, title="t"),
               R.fig_coherence(frd.freq_hz, res.coherence[:, 0], frd.plant_names, title="t"),
               R.fig_excitation(res.estimates, title="t"), R.fig_records(records, title="t")]
    for fig in figures:
        fig.canvas.draw()
        sizes = [t.get_fontsize() for t in fig.findobj(Text) if t.get_visible() and t.get_text()]
        assert sizes and min(sizes) >= 9.0


def test_the_phase_is_unwrapped_only_across_well_known_points():
    """Noise points (unknown phase) take the branch nearest the last known point: a wrapped sequence
    with noise between known points keeps its level instead of drifting by 360 deg steps."""
    phase = np.deg2rad(np.array([-10.0, -100.0, -190.0, 170.0, -175.0, 150.0]))
    known = np.array([True, True, True, False, False, True])
    np.testing.assert_allclose(R.banded_phase_deg(np.exp(1j * phase), known), [-10, -100, -190, -190, -175, -210])


def test_the_records_layer_needs_no_matplotlib():
    code = "import sys, frdsynth.identify, frdsynth.cli.identify_commands; print('matplotlib' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "False"
