"""The HTML design report and ``frdsynth report DIR``, on a design directory holding the benchmark's
example controllers and a metrics.json of the shape ``frdsynth hdd design`` writes."""

from __future__ import annotations

import functools
import json
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from frdsynth.cli import main
from frdsynth.hdd import analyze, example_controller, result_to_json, simulate
from frdsynth.io.controller_json import save_controller
from frdsynth.report.html import render_report

CHROMIUM = Path("/usr/bin/chromium")


def _bound(name, map_name, actuators, freq_hz, bound_db, channel=None):
    return {"name": name, "map": map_name, "channel": channel, "actuators": actuators,
            "freq_hz": list(map(float, freq_hz)), "bound_db": list(map(float, bound_db))}


def write_design_dir(d: Path, *, verification_passed: bool = True) -> Path:
    """A design directory: controller.json (example controllers) and a realistic metrics.json; after a
    failed verification the controller is controller.unverified.json, as ``hdd design`` writes it."""
    name = "controller.json" if verification_passed else "controller.unverified.json"
    save_controller(example_controller(), d / name)
    (d / "metrics.json").write_text(_metrics_json(verification_passed))
    return d


@functools.lru_cache(maxsize=2)
def _metrics_json(verification_passed: bool) -> str:
    K = example_controller()
    sim = result_to_json(simulate(K))
    f = np.logspace(1, np.log10(25200), 200)
    s = 1j * f / 1500.0
    s_bound = 20 * np.log10(np.abs(2.0 * s / (1 + s)))  # 6 dB peak bound, +20 dB/dec below 1.5 kHz
    u_bound = 20 * np.log10(np.abs(30.0 * (1 + 1j * f / 3000.0) / (1 + 1j * f / 8000.0)))
    example = result_to_json(simulate(K, cases=[1, 9]))
    metrics = {
        **sim,
        "stable_dsa": [True] * 9,
        "stable_vcm_only": [False] * 9,
        "objective_history": [3.1e-2, 1.2e-2, 1.15e-2],
        "timing_s": {"total": 41.3, "solve": 35.2, "assemble": 4.1, "simulate": 1.4},
        "settings": {"preset": "best", "order": 14, "points": 300, "iterations": 2, "solver": "clarabel",
                     "fixed_integrator": False},
        "iterations": [
            {"index": i, "kind": "initial" if i == 0 else "h2", "objective": obj, "bound": obj * 0.98,
             "ipm_iterations": 22 + i, "solve_time_s": 11.0 + i, "cones": 5400,
             "groups": [{"name": "Hinf S", "worst": 0.97, "limit": 1.0}]}
            for i, obj in enumerate([3.1e-2, 1.2e-2, 1.15e-2])
        ],
        "hinf_bounds": [
            _bound("Hinf S VCM only", "S", ["vcm"], f, s_bound + 2.0),
            _bound("Hinf S", "S", None, f, s_bound),
            _bound("Hinf U_vcm", "U", None, f, u_bound, channel="vcm"),
        ],
        "analysis": [a.as_dict() for a in analyze(K, n_points=2000)],
        "verification": {"passed": verification_passed, "checks": [
            {"name": "stability DSA (9 cases)", "passed": True, "detail": "max pole radius 0.9991"},
            {"name": "Hinf S on 20000 points", "passed": verification_passed,
             "detail": "worst |S W| 0.998" if verification_passed else "worst |S W| 1.07 at 11.9 kHz"},
        ]},
        "example": {"cases": example["cases"], "worst": example["worst"]},
    }
    return json.dumps(metrics, indent=1)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    d = write_design_dir(tmp_path_factory.mktemp("design"))
    path = render_report(d)
    return d, path, path.read_text(encoding="utf-8")


def test_report_written_atomically(rendered):
    d, path, _ = rendered
    assert path == d / "report.html"
    assert sorted(p.name for p in d.iterdir()) == ["controller.json", "metrics.json", "report.html"]


def test_report_sections_and_figures(rendered):
    _, _, html = rendered
    for heading in ("Summary", "Verification", "Per-case results", "Scores against the references",
                    "Closed-loop sensitivity S", "Disturbance to VCM input U_vcm", "Open loop L = G K",
                    "Time traces", "Amplitude spectrum of y_c", "Design settings and iterations"):
        assert f"<h2>{heading}</h2>" in html
    assert html.count("<img") == 8
    assert html.count('src="data:image/png;base64,') == 8
    assert "frdsynth 0." in html and "IEEJ dual-stage HDD" in html
    case_table = html.split('id="cases"')[1].split("</table>")[0]
    assert case_table.count("<tr") == 1 + 9 + 1  # header, 9 cases, worst
    assert 'class=worst' in case_table
    assert "Verification passed" in html
    assert "FAILED" not in html.split('id="verification"')[1].split("</section>")[0]
    assert "reproduces metrics.json" in html


def test_report_is_self_contained(rendered):
    _, _, html = rendered
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", html, re.I)
    assert "https://" not in html and "http://" not in html
    assert "<script" not in html and "<link" not in html


def test_minimal_metrics_and_an_unstable_case(tmp_path):
    # doubling the PZT gain of the example controllers destabilises case 4 (only)
    from frdsynth.controller import Controller
    from frdsynth.hdd import params as P

    K = Controller.from_zpk([(P.CDV_ZEROS, P.CDV_POLES, P.CDV_GAIN),
                             (P.CDP_ZEROS, P.CDP_POLES, 2.2 * P.CDP_GAIN)], P.TS, ("vcm", "pzt"))
    save_controller(K, tmp_path / "controller.json")
    (tmp_path / "metrics.json").write_text("{}")
    html = render_report(tmp_path, n_freq=300).read_text(encoding="utf-8")
    assert "UNSTABLE dual-stage loop in case(s) 4" in html
    assert "holds no verification" in html and "holds no design settings" in html
    row4 = html.split('id="cases"')[1].split("<tr>")[5]
    assert row4.startswith("<td class=l>4</td>") and "—" in row4 and "UNSTABLE" in row4
    assert "example controllers (SPEC §9)" in html
    assert html.count("<img") == 7  # no objective history


def test_malformed_metrics(tmp_path):
    from frdsynth.errors import ValidationError

    save_controller(example_controller(), tmp_path / "controller.json")
    (tmp_path / "metrics.json").write_text("[1, 2]")
    with pytest.raises(ValidationError, match="metrics.json: expected a JSON object"):
        render_report(tmp_path)
    (tmp_path / "metrics.json").write_text("{")
    with pytest.raises(ValidationError, match="metrics.json: not valid JSON"):
        render_report(tmp_path)


@pytest.mark.skipif(not CHROMIUM.exists(),
                    reason="headless screenshot needs /usr/bin/chromium (apt-get install -y chromium)")
def test_report_screenshot_is_not_blank(rendered, tmp_path):
    import matplotlib.image as mpimg

    _, path, _ = rendered
    png = tmp_path / "report.png"
    profile = tempfile.mkdtemp(dir=tmp_path)
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", f"--screenshot={png}", "--window-size=1400,5000",
           f"file://{path}"]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    assert png.stat().st_size > 100_000
    img = mpimg.imread(png)
    assert img.shape[0] == 5000 and img.shape[1] == 1400
    gray = img[..., :3].mean(axis=2)
    assert gray.std() > 0.05
    # figures fill the page: most 100-pixel bands below the title are not blank
    bands = [gray[y:y + 100].std() > 0.02 for y in range(0, 5000, 100)]
    assert sum(bands) > 35


def test_cli_report_shows_a_failed_check(tmp_path):
    d = write_design_dir(tmp_path, verification_passed=False)
    res = CliRunner().invoke(main, ["report", str(d), "--points", "300"])
    assert res.exit_code == 0, res.output
    assert res.output.strip() == str(d / "report.html")
    html = (d / "report.html").read_text(encoding="utf-8")
    assert "Verification FAILED" in html
    ver = html.split('id="verification"')[1].split("</section>")[0]
    assert '<span class="fail">FAILED</span>' in ver
    assert "UNVERIFIED controller: this report shows controller.unverified.json" in html


def test_cli_report_without_metrics(tmp_path):
    save_controller(example_controller(), tmp_path / "controller.json")
    res = CliRunner().invoke(main, ["report", str(tmp_path)])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "metrics.json" in lines[0] and lines[0].startswith("frdsynth: error:")
    assert not (tmp_path / "report.html").exists()
