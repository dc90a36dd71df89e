"""The HTML design report and ``frdsynth report DIR`` on design directories made by the real commands: the
paper preset of the benchmark (60 points, 1 H2 step) and a measured-data design of examples/flexible_stage
(120 design points, 1 H2 step)."""

from __future__ import annotations

import html as htmllib
import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.text import Text
from test_report_figures import layout_faults

from frdsynth.analysis import amplitude_spectral_density
from frdsynth.cli import main
from frdsynth.errors import ValidationError
from frdsynth.io.frd_files import read_npz, write_npz
from frdsynth.report import figures as F
from frdsynth.report import hdd_figures as H
from frdsynth.report import hdd_sections
from frdsynth.report import html as report_html
from frdsynth.report import layout as L
from frdsynth.report import markup as M
from frdsynth.report.extensions import REGISTRY, extensions_of
from frdsynth.report import step as report_step
from frdsynth.report.hdd_data import welch_asd
from frdsynth.report.html import render_report

CHROMIUM = Path("/usr/bin/chromium")
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "flexible_stage"
GENERIC = ("summary", "verification", "margins", "plants", "open-loop", "nyquist", "closed-loop", "step",
           "controller", "design")
BENCHMARK = ("benchmark-summary", "cases", "scores", "time", "spectrum", "population")


def _run(args) -> None:
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper")
    _run(["hdd", "design", "--preset", "paper", "--points", "60", "--iterations", "1", "--population", "5",
          "--no-report", "--out", str(d)])
    path = render_report(d)
    return d, path.read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    d = tmp_path_factory.mktemp("measured")
    _run(["design", "--frd", *map(str, sorted(EXAMPLE.glob("unit*.csv"))), "--spec", str(EXAMPLE / "spec.toml"),
          "--ts", "1e-4", "--design-points", "120", "--iterations", "1", "--no-report", "--out", str(d)])
    path = render_report(d)
    return d, path.read_text(encoding="utf-8")


def _record(d: Path) -> dict:
    return json.loads((d / "metrics.json").read_text(encoding="utf-8"))


def _section(page: str, sid: str) -> str:
    return page.split(f'<section id="{sid}">', 1)[1].split("</section>", 1)[0]


def _text(cell: str) -> str:
    return " ".join(htmllib.unescape(re.sub(r"<[^>]+>", " ", cell)).split())


def _rows(fragment: str) -> list[list[str]]:
    """The body rows of the first table of ``fragment`` as lists of cell texts (tags stripped)."""
    body = fragment.split("<tbody>", 1)[1].split("</tbody>", 1)[0]
    return [[_text(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", row, re.DOTALL)]
            for row in re.findall(r"<tr[^>]*>(.*?)</tr>", body, re.DOTALL)]


def _close(cell: str, value: float | None, decimals: int) -> bool:
    """The number at the start of ``cell`` is ``value`` rounded to ``decimals`` (None: "—" or "∞")."""
    if value is None:
        return cell.startswith(("—", "∞", "none"))
    return abs(float(cell.split()[0]) - value) <= 0.51 * 10 ** -decimals


# ---------------------------------------------------------------- content


def test_benchmark_report_sections(paper):
    d, page = paper
    assert (d / "report.html").is_file()
    for sid in GENERIC + BENCHMARK:
        assert f'<section id="{sid}">' in page, sid
    # G, Bode of L, Nyquist, closed loops of the full loop and VCM only, K, scores, 2 traces, spectrum, the
    # population's scores, history
    assert page.count('src="data:image/png;base64,') == 12
    assert "IEEJ dual-stage HDD benchmark" in page
    assert "<h3>vcm only</h3>" in page and "<h3>all actuators (vcm + pzt)</h3>" in page
    ext = _record(d)["extensions"]["benchmark"]
    rows = _rows(_section(page, "cases"))
    assert len(rows) == 9 + 1 and rows[-1][0] == "worst"
    for row, c in zip(rows, ext["cases"]):
        assert row[0] == str(c["case"])
        assert _close(row[3], c["three_sigma_pct"], 2) and _close(row[4], c["max_abs_ycp_nm"], 2)
    assert "reproduces the record's per-case scores" in page
    assert "No step response: the plants are a model evaluated on a log grid" in _section(page, "step")


def test_measured_report_sections(measured):
    d, page = measured
    for sid in GENERIC:
        assert f'<section id="{sid}">' in page, sid
    for sid in BENCHMARK:
        assert f'<section id="{sid}">' not in page, sid
    # G, Bode of L, Nyquist, closed loop, the step response (the stage is measured on 1 Hz bins up to Nyquist:
    # the bins of a period of 10000 samples), K, history
    assert page.count('src="data:image/png;base64,') == 7
    rec = _record(d)
    assert f"on the {rec['source']['points']} measured points" in page
    assert "frd.npz" in _section(page, "summary")
    # the report's grid is the verification grid: the recomputed margins are the record's
    assert "reproduce the record's margins" in _section(page, "margins")
    assert "|1 + L| = 0.50 of the spec's tightest constant bound |S| ≤ 6.0 dB" in htmllib.unescape(_section(page, "nyquist"))
    step = htmllib.unescape(_section(page, "step"))
    assert "on the 5000 measured bins k/(N Ts) (1 Hz apart)" in step and "The data carry no std: no band." in step
    assert [r[0] for r in _rows(step)] == ["unit1", "unit2", "unit3", "unit4"]


def test_measured_report_without_the_bins_of_a_period_says_why(measured, tmp_path):
    """The same design on its FRD without one point: no step response, and the reason."""
    d, _ = measured
    copy = tmp_path / "gap"
    shutil.copytree(d, copy)
    frd = read_npz(copy / "frd.npz")
    write_npz(frd.at(np.delete(np.arange(frd.omega.size), 40)), copy / "frd.npz")
    step = htmllib.unescape(_section(render_report(copy).read_text(encoding="utf-8"), "step"))
    assert ("<p>No step response: the measured grid is not the bins of one period: the frequencies "
                           "are not the bins k/(N Ts) of a period of N = 10000 samples from k = 1 on: 42 Hz is bin 42, "
                           "not 41") in step


@pytest.mark.parametrize("which", ["paper", "measured"])
def test_verification_table_lists_each_check(which, request):
    d, page = request.getfixturevalue(which)
    rec = _record(d)
    section = _section(page, "verification")
    rows = _rows(section)
    checks = rec["verification"]["checks"]
    assert [r[0] for r in rows] == [c["name"] for c in checks]
    for row, c in zip(rows, checks):
        assert row[1] == {"passed": "passed", "failed": "FAILED", "unverified": "UNVERIFIED"}[c["status"]]
        ev = c["evidence"]
        if "points" in ev:
            assert f"points: {ev['points']}" in row[3]
        if "independent_points" in ev:
            assert f"independent points: {ev['independent_points']}" in row[3]
        if "pole_count_used" in ev:
            assert f"pole count used: {ev['pole_count_used']}" in row[3]
    assert section.count('<span class="passed">passed</span>') == len(checks) + 1  # and the overall status
    assert '<div class="banner ok">VERIFIED' in page


@pytest.mark.parametrize("which", ["paper", "measured"])
def test_margins_table_matches_the_record(which, request):
    d, page = request.getfixturevalue(which)
    rec = _record(d)
    rows = _rows(_section(page, "margins"))
    assert [r[0] for r in rows] == [p["plant"] for p in rec["plants"]] + ["worst"]
    for row, p in zip(rows, rec["plants"]):
        assert _close(row[1], p["crossover_hz"], 0)
        # a loop without a phase (gain) crossover has no gain (phase) margin and no frequency for it
        for cell, key in ((row[2], "gain_margin"), (row[3], "phase_margin")):
            value, at_hz = p[f"{key}_{'db' if key == 'gain_margin' else 'deg'}"], p[f"{key}_hz"]
            assert _close(cell, value, 2 if key == "gain_margin" else 1)
            assert (at_hz is None and "@" not in cell) or cell.endswith(f"@ {at_hz:.0f}")
        assert _close(row[4], p["disk_margin"], 3)
        assert f"±{p['disk_gain_margin_db']:.2f} dB" in row[4] and f"±{p['disk_phase_margin_deg']:.1f}°" in row[4]
        assert _close(row[5], p["peak_sensitivity_db"], 2) and row[5].endswith(f"@ {p['peak_sensitivity_hz']:.0f}")
    worst = rows[-1]
    assert _close(worst[1], min(p["crossover_hz"] for p in rec["plants"]), 0)
    assert _close(worst[4], min(p["disk_margin"] for p in rec["plants"]), 3)
    assert _close(worst[5], max(p["peak_sensitivity_db"] for p in rec["plants"]), 2)
    # every crossing is listed
    details = _section(page, "margins").split("<details>", 1)[1]
    n = sum(len(p["phase_crossings"]) + len(p["gain_crossings"]) for p in rec["plants"])
    assert details.count(" Hz: PM ") + details.count(" Hz: GM ") == n


@pytest.mark.parametrize("which", ["paper", "measured"])
def test_summary_lists_the_worst_level_per_constraint(which, request):
    d, page = request.getfixturevalue(which)
    rec = _record(d)
    rows = _rows(_section(page, "summary"))
    assert [r[0] for r in rows] == [c["name"] for c in rec["spec"]["hinf"]]
    for row, c in zip(rows, rec["spec"]["hinf"]):
        worst = max(rec["plants"], key=lambda p: p["hinf"][c["name"]]["level"])  # the first on a tie
        assert _close(row[4], worst["hinf"][c["name"]]["level"], 4)
        assert row[6] == worst["plant"] and row[8] == "passed"


@pytest.mark.parametrize("which", ["paper", "measured"])
def test_report_is_self_contained(which, request):
    _, page = request.getfixturevalue(which)
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//|file:)""", page, re.IGNORECASE)
    assert "https://" not in page and "http://" not in page
    assert "<script" not in page and "<link" not in page
    assert all(h.startswith("#") for h in re.findall(r'href="([^"]*)"', page))


@pytest.mark.parametrize("which", ["paper", "measured"])
def test_plants_and_process_sensitivity_on_the_report_grid(which, request):
    """The plants G themselves and G_j S of every active channel, on the report's grid (the measured points
    exactly): G_j S is the data's G_j over 1 + sum_k G_k K_k, computed here from the controller file."""
    from frdsynth.report.data import compute, load_inputs

    d, page = request.getfixturevalue(which)
    assert "Magnitude and unwrapped phase of every plant and channel" in _section(page, "plants")
    assert "process sensitivities G_j S" in _section(page, "closed-loop")
    inputs = load_inputs(d)
    data = compute(inputs, extensions=extensions_of(inputs.record))
    K = data.inputs.controller.freq_response(data.frd.omega)
    K = K[[data.inputs.controller.channel_names.index(c) for c in data.frd.channel_names]]
    for loop in data.loops:
        active = [data.frd.channel_index(c) for c in loop.actuators]
        L = sum(data.frd.response[:, j] * K[j] for j in active)
        for ch, j in zip(loop.actuators, active):
            expected = data.frd.response[:, j] / (1 + L)
            assert np.allclose(data.process_sensitivity(loop, ch), expected, rtol=1e-9, atol=0)
    if which == "measured":
        assert np.array_equal(data.frd.omega, np.load(d / "frd.npz")["freq_hz"] * 2 * np.pi)


@pytest.mark.parametrize("which", ["paper", "measured"])
def test_design_section_words(which, request):
    d, page = request.getfixturevalue(which)
    rec = _record(d)
    section = _section(page, "design")
    # a count is printed as a count, not in the table of seconds
    timing = section.split("<h3>Timing</h3>", 1)[1]
    counts = ("solves", "fallbacks")
    assert [r[0] for r in _rows(timing)] == [k for k in rec["timing_s"] if k not in counts]
    assert f"Counts: solves {rec['timing_s']['solves']:.0f}, fallbacks {rec['timing_s']['fallbacks']:.0f}." in timing
    # the spec's name is its file's stem: the heading names the file instead ("Specification spec")
    heading = re.search(r"<h3>Specification[^<]*(<code>[^<]*</code>\))?</h3>", section).group(0)
    spec_file, name = rec["settings"].get("spec_file"), rec["spec"].get("name")
    assert heading == ("<h3>Specification" + (f" (<code>{htmllib.escape(spec_file)}</code>)" if spec_file else
                                              f": {name}" if name else "") + "</h3>")
    # no negative zero anywhere (winding numbers, slopes): a value that rounds to 0 prints as 0
    assert not re.search(r"−?-0(\.0+)?(?![\d.e])", _text(page))


# ---------------------------------------------------------------- designs that are not verified


def _not_verified(src: Path, dst: Path, status: str) -> Path:
    """``src`` as the design command leaves a design whose verification failed (``status`` "failed") or
    could not decide ("unverified"): controller.unverified.json and the record's status and last check."""
    shutil.copytree(src, dst)
    (dst / "controller.json").rename(dst / "controller.unverified.json")
    (dst / "report.html").unlink()
    rec = _record(dst)
    rec["status"] = status
    rec["verification"].update(status="failed" if status == "failed" else "unverified", passed=False)
    rec["verification"]["checks"][-1].update(status=status, passed=False if status == "failed" else None)
    (dst / "metrics.json").write_text(json.dumps(rec), encoding="utf-8")
    return dst


@pytest.mark.parametrize("status,word", [("failed", "FAILED"), ("unverified", "UNVERIFIED")])
def test_a_design_that_is_not_verified_has_a_red_banner(measured, tmp_path, status, word):
    d = _not_verified(measured[0], tmp_path / "d", status)
    res = CliRunner().invoke(main, ["report", str(d)])
    assert res.exit_code == 0, res.output
    assert res.output.strip() == str(d / "report.html")
    page = (d / "report.html").read_text(encoding="utf-8")
    banner = re.search(r'<div class="banner[^>]*>.*?</div>', _section(page, "summary")).group(0)
    n_checks = len(_record(d)["verification"]["checks"])
    assert banner.startswith(f'<div class="banner bad">{word}: 1 of {n_checks} checks')
    assert "controller.unverified.json" in banner
    row = _rows(_section(page, "verification"))[-1]
    assert row[1] == word
    assert f'<span class="{status}">{word}</span>' in _section(page, "verification")


def test_hdd_design_that_is_not_verified_writes_its_report(paper, tmp_path, monkeypatch):
    """``hdd design`` as ``design``: the report of a design that failed verification is written (its banner
    says FAILED), then the command exits 1. The design itself is the paper fixture's, replayed."""
    import importlib
    from types import SimpleNamespace

    from frdsynth.io.controller_json import load_controller
    from frdsynth.verify import Check, CheckStatus, Verification

    hd = importlib.import_module("frdsynth.hdd.design")  # the module: frdsynth.hdd exports its function `design`
    d, _ = paper
    rec = _record(d)
    rec["status"] = "failed"
    rec["verification"].update(status="failed", passed=False)
    rec["verification"]["checks"][0].update(status="failed", passed=False)
    failed = Verification((Check(rec["verification"]["checks"][0]["name"], CheckStatus.FAILED, "made up"),))
    replay = SimpleNamespace(controller=load_controller(d / "controller.json"), verification=failed, sim=None,
                             timing_s=rec["timing_s"])
    monkeypatch.setattr(hd, "design", lambda **kw: replay)
    monkeypatch.setattr(hd, "metrics_dict", lambda res, **kw: rec)
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["hdd", "design", "--preset", "paper", "--out", str(out)])
    assert res.exit_code == 1, res.output
    assert res.stderr.startswith("frdsynth: error: the design failed verification: ")
    assert f"wrote {out / 'report.html'}" in res.stdout and not (out / "controller.json").exists()
    page = (out / "report.html").read_text(encoding="utf-8")
    assert '<div class="banner bad">FAILED: 1 of ' in page and "controller.unverified.json" in page


def test_missing_and_malformed_files_name_the_file(measured, tmp_path):
    d = tmp_path / "d"
    shutil.copytree(measured[0], d)
    (d / "frd.npz").rename(d / "elsewhere.npz")
    with pytest.raises(ValidationError, match=r"frd\.npz") as exc:
        render_report(d)
    assert "\n" not in str(exc.value)
    (d / "elsewhere.npz").write_bytes(b"not a zip")
    (d / "elsewhere.npz").rename(d / "frd.npz")
    with pytest.raises(ValidationError, match=r"frd\.npz: not a NumPy \.npz archive"):
        render_report(d)
    d2 = _not_verified(measured[0], tmp_path / "d2", "failed")
    (d2 / "controller.unverified.json").unlink()
    with pytest.raises(ValidationError, match=r"controller\.unverified\.json"):
        render_report(d2)
    rec = _record(measured[0])
    (d2 / "metrics.json").write_text("{", encoding="utf-8")
    with pytest.raises(ValidationError, match=r"metrics\.json: not valid JSON"):
        render_report(d2)
    (d2 / "metrics.json").write_text(json.dumps({"cases": [], "verification": {"passed": True}}), encoding="utf-8")
    with pytest.raises(ValidationError, match=r"metrics\.json: not a frdsynth design record"):
        render_report(d2)
    del rec["plants"]
    (d2 / "metrics.json").write_text(json.dumps(rec), encoding="utf-8")
    with pytest.raises(ValidationError, match=r"metrics\.json: 'plants' missing"):
        render_report(d2)
    assert not (d2 / "report.html").exists()


def test_extensions_are_found_by_their_key(measured, tmp_path):
    """Each registered part of the report serves the record's block of its key; a record's block that is
    not an object is refused in one line naming it."""
    for key, load in REGISTRY.items():
        assert load().key == key
    assert [e.key for e in extensions_of({"extensions": {"leave_one_out": {}, "benchmark": {}, "x": {}}})] == [
        "benchmark", "leave_one_out"]
    d = tmp_path / "d"
    shutil.copytree(measured[0], d)
    rec = _record(d)
    rec["extensions"]["benchmark"] = [1, 2]
    (d / "metrics.json").write_text(json.dumps(rec), encoding="utf-8")
    with pytest.raises(ValidationError, match=r"metrics\.json: 'extensions\.benchmark' is not a JSON object"):
        render_report(d)


def test_cli_report_without_metrics(tmp_path):
    res = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "metrics.json" in lines[0] and lines[0].startswith("frdsynth: error:")
    assert not (tmp_path / "report.html").exists()


# ---------------------------------------------------------------- what it looks like


@pytest.mark.parametrize("which,n_figures", [pytest.param("paper", 11, marks=pytest.mark.slow), ("measured", 7)])
def test_report_figures_are_laid_out(which, n_figures, request, monkeypatch):
    """Every figure of the page: no text cut off or overlapping another, none below 9 pt, the figure
    legends beside the axes (below, or right of the spectra), hiding no curve (the layout is fixed in
    inches, not computed from the texts); the cheap ticks give the pixels of matplotlib's own."""
    d, _ = request.getfixturevalue(which)
    figs = []
    real = report_html.img

    def capture(fig, alt, caption, *, dpi):
        figs.append((alt, fig))
        return real(fig, alt, caption, dpi=dpi)

    monkeypatch.setattr(report_html, "img", capture)
    monkeypatch.setattr(hdd_sections, "img", capture)
    monkeypatch.setattr(report_step, "img", capture)
    render_report(d)
    assert len(figs) == n_figures
    ours = figs[:]
    if which == "paper":  # (the pixels of every figure builder's cheap ticks, in the default run:
        figs.clear()      # test_report_figures.test_cheap_ticks_draw_what_matplotlib_draws)
        for module in (F, H):  # matplotlib's tick objects draw every tick
            monkeypatch.setattr(module, "finish", lambda fig: fig)
        render_report(d)
        for (alt, fig), (_, native) in zip(ours, figs, strict=True):
            a = np.asarray(M.figure_pixels(fig, dpi=100), dtype=int)
            b = np.asarray(M.figure_pixels(native, dpi=100), dtype=int)
            assert a.shape == b.shape and (np.abs(a - b) > 8).mean() < 1e-4, alt
    for alt, fig in ours:
        assert not layout_faults(fig), (alt, layout_faults(fig))
        small = [t.get_text() for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()
                 and t.get_fontsize() < L.MIN_FONT_PT]
        assert not small, (alt, small)
        for legend in fig.legends:
            box = legend.get_window_extent()
            assert not any(box.overlaps(ax.get_window_extent()) for ax in fig.axes), alt


def test_welch_asd_is_the_analysis_estimate():
    rng = np.random.default_rng(3)
    for n, seg in ((200_000, 2**14), (5000, 512), (5001, 511), (300, 2**16)):
        x = rng.standard_normal(n).cumsum() + 3.0
        f0, a0 = amplitude_spectral_density(x, 1e-6, nperseg=seg)
        f1, a1 = welch_asd(x, 1e-6, nperseg=seg)
        assert np.array_equal(f0, f1)
        assert np.allclose(a1, a0, rtol=1e-9, atol=0)



def _screenshot(path: Path, png: Path, height: int):
    import matplotlib.image as mpimg

    profile = tempfile.mkdtemp(dir=png.parent)
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", f"--screenshot={png}", f"--window-size=1400,{height}", f"file://{path}"]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    img = mpimg.imread(png)
    assert img.shape[0] == height and img.shape[1] == 1400
    return img[..., :3].mean(axis=2)


@pytest.mark.skipif(not CHROMIUM.exists(),
                    reason="headless screenshot needs /usr/bin/chromium (apt-get install -y chromium)")
@pytest.mark.parametrize("which,height", [("paper", 12000), ("measured", 7000)])
def test_report_screenshot_is_not_blank(which, height, request, tmp_path):
    d, _ = request.getfixturevalue(which)
    gray = _screenshot(d / "report.html", tmp_path / "report.png", height)
    assert gray.std() > 0.05
    # tables and figures fill the page: most 100-pixel bands are not blank
    bands = [gray[y:y + 100].std() > 0.02 for y in range(0, height, 100)]
    assert sum(bands) > 0.75 * len(bands)
