"""Exporting controllers: SOS JSON, C99 (compiled and run), MATLAB .mat, python-control snippet, JSON."""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from scipy import io as sio
from scipy import signal

from frdsynth.controller import Controller
from frdsynth.errors import ValidationError
from frdsynth.export import c_sources, controller_sos, path_sos, python_snippet, to_control, write_c, write_mat
from frdsynth.io.controller_json import load_controller, save_controller

TS = 1 / 50400.0
N_SAMPLES = 2000


def _zpk_controller() -> Controller:
    """A 9th-order VCM path (integrator at z = 1, complex poles) and a 3rd-order PZT path with a delay."""
    poles_v = [1.0, 0.9 * np.exp(0.2j), 0.9 * np.exp(-0.2j), 0.7 * np.exp(0.9j), 0.7 * np.exp(-0.9j),
               0.5, -0.3, 0.6 * np.exp(2.0j), 0.6 * np.exp(-2.0j)]
    zeros_v = [0.85, 0.8 * np.exp(0.5j), 0.8 * np.exp(-0.5j), -0.5, 0.2, 0.0]
    return Controller.from_zpk(
        [(zeros_v, poles_v, 3.0), ([0.4], [0.6 * np.exp(1j), 0.6 * np.exp(-1j), -0.2], -0.7)], TS, ("vcm", "pzt")
    )


def _common_controller() -> Controller:
    """K = X/Y with a common denominator (an integrator among the poles) and a delayed first path."""
    den = np.real(np.poly([1.0, 0.8 * np.exp(0.4j), 0.8 * np.exp(-0.4j), 0.3]))
    return Controller.from_polynomials(den, [[0.0, 0.5, -0.2, 0.1, 0.05], [1.0, 0.3, 0.0, 0.0, 0.0]], TS, ("vcm", "pzt"))


def _static_controller() -> Controller:
    return Controller.from_polynomials([1.0], [[2.5], [-0.5]], TS, ("vcm", "pzt"))


def _hdd_controller() -> Controller:
    if importlib.util.find_spec("frdsynth.hdd.examples") is None:
        pytest.skip("frdsynth.hdd.examples is not available")
    from frdsynth.hdd.examples import example_controller

    return example_controller()


CONTROLLERS = {"zpk": _zpk_controller, "common": _common_controller, "static": _static_controller, "hdd": _hdd_controller}


@pytest.fixture(params=list(CONTROLLERS))
def ctrl(request) -> Controller:
    return CONTROLLERS[request.param]()


def _inputs() -> dict[str, np.ndarray]:
    impulse = np.zeros(N_SAMPLES)
    impulse[0] = 1.0
    return {"impulse": impulse, "random": np.random.default_rng(3).standard_normal(N_SAMPLES)}


def _reference(ctrl: Controller, x: np.ndarray) -> np.ndarray:
    """The Python model: lfilter on each path's num/den, shape (samples, channels)."""
    return np.column_stack([signal.lfilter(p.num, p.den, x) for p in ctrl.paths])


def _rel_err(y: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(y - ref)) / max(np.max(np.abs(ref)), 1e-300))


@pytest.fixture(scope="module")
def cli_main():
    from frdsynth.cli import main

    return main


def _run(cli_main, *args):
    return CliRunner().invoke(cli_main, [str(a) for a in args])


# ------------------------------------------------------------------------------------------- SOS
def test_sos_matches_transfer_function(ctrl):
    w = np.linspace(1.0, np.pi / TS, 300) * TS
    for name, sos in controller_sos(ctrl).items():
        p = ctrl.paths[ctrl.channel_names.index(name)]
        assert sos.shape[1] == 6 and np.all(sos[:, 3] == 1.0)
        for x in _inputs().values():
            ref = signal.lfilter(p.num, p.den, x)
            assert _rel_err(signal.sosfilt(sos, x), ref) < 1e-9
        K = p.freq_response(np.exp(1j * w))
        assert np.max(np.abs(signal.sosfreqz(sos, worN=w)[1] - K)) < 1e-8 * np.max(np.abs(K))


def test_sos_delay_and_static_gain():
    delayed = Controller.from_polynomials([1.0, -0.5], [[0.0, 0.0, 2.0]], TS).paths[0]  # 2 z^-2 / (1 - 0.5 z^-1)
    x = _inputs()["random"]
    assert _rel_err(signal.sosfilt(path_sos(delayed), x), signal.lfilter(delayed.num, delayed.den, x)) < 1e-14
    np.testing.assert_array_equal(path_sos(_static_controller().paths[0]), [[2.5, 0, 0, 1, 0, 0]])


def test_cli_sos_json(cli_main, tmp_path, ctrl):
    src = tmp_path / "k.json"
    save_controller(ctrl, src)
    printed = _run(cli_main, "export", src, "--to", "sos")
    assert printed.exit_code == 0, printed.output
    doc = json.loads(printed.output)
    assert doc["format"] == "frdsynth.sos/1" and doc["Ts"] == TS and doc["channels"] == list(ctrl.channel_names)
    for name, sos in controller_sos(load_controller(src)).items():
        np.testing.assert_array_equal(np.array(doc["paths"][name]), sos)
        x, original = _inputs()["random"], path_sos(ctrl.paths[ctrl.channel_names.index(name)])
        assert _rel_err(signal.sosfilt(sos, x), signal.sosfilt(original, x)) < 1e-9
    written = _run(cli_main, "export", src, "--to", "sos", "--out", tmp_path / "k.sos.json")
    assert written.exit_code == 0 and json.loads((tmp_path / "k.sos.json").read_text()) == doc


# ------------------------------------------------------------------------------------------- C
DRIVER = r"""
#include <stdio.h>
#include "ctrl.h"

int main(void)
{
    k_state s;
    double e, u[K_N_OUTPUTS];
    int j;
    k_init(&s);
    while (scanf("%lf", &e) == 1) {
        k_step(&s, e, u);
        for (j = 0; j < K_N_OUTPUTS; ++j)
            printf("%.17g%c", u[j], j + 1 < K_N_OUTPUTS ? ' ' : '\n');
    }
    k_reset(&s);
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_c_code_compiles_and_matches_python(tmp_path, ctrl):
    h_path, c_path = write_c(ctrl, tmp_path / "ctrl.c", prefix="k")
    assert (h_path.name, c_path.name) == ("ctrl.h", "ctrl.c")
    (tmp_path / "driver.c").write_text(DRIVER)
    exe = tmp_path / "driver"
    cc = subprocess.run(
        ["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o", str(exe),
         str(tmp_path / "driver.c"), str(c_path)],
        capture_output=True, text=True,
    )
    assert cc.returncode == 0, cc.stderr
    sos = controller_sos(ctrl)
    for x in _inputs().values():
        run = subprocess.run([str(exe)], input="\n".join(repr(float(v)) for v in x), capture_output=True, text=True, check=True)
        y = np.loadtxt(run.stdout.splitlines(), ndmin=2)
        assert y.shape == (N_SAMPLES, ctrl.n_channels)
        assert _rel_err(y, _reference(ctrl, x)) < 1e-9
        same_sections = np.column_stack([signal.sosfilt(s, x) for s in sos.values()])
        assert _rel_err(y, same_sections) < 1e-13


def test_c_prefix_must_be_identifier(cli_main, tmp_path):
    with pytest.raises(ValidationError, match="not a C identifier"):
        c_sources(_zpk_controller(), prefix="9bad-name")
    src = tmp_path / "k.json"
    save_controller(_zpk_controller(), src)
    result = _run(cli_main, "export", src, "--to", "c", "--prefix", "a b")
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert not list(tmp_path.glob("k.[ch]"))


def test_cli_c_default_names(cli_main, tmp_path):
    src = tmp_path / "k.json"
    save_controller(_common_controller(), src)
    result = _run(cli_main, "export", src, "--to", "c")
    assert result.exit_code == 0, result.output
    header = (tmp_path / "k.h").read_text()
    assert "void frdsynth_ctrl_step(frdsynth_ctrl_state *s, double e, double u_out[FRDSYNTH_CTRL_N_OUTPUTS]);" in header
    assert "#define FRDSYNTH_CTRL_OUT_PZT 1" in header
    assert '#include "k.h"' in (tmp_path / "k.c").read_text()


# ------------------------------------------------------------------------------------------- MATLAB
def test_mat_round_trip(cli_main, tmp_path, ctrl):
    src = tmp_path / "k.json"
    save_controller(ctrl, src)
    result = _run(cli_main, "export", src, "--to", "mat", "--out", tmp_path / "ctrl.mat")
    assert result.exit_code == 0, result.output
    ctrl = load_controller(src)  # the exporter's input: per-path realisations stay, num/den are recomputed
    mat = sio.loadmat(tmp_path / "ctrl.mat", squeeze_me=False, struct_as_record=True)
    assert mat["Ts"][0, 0] == TS
    assert [str(c[0]) for c in mat["channels"].ravel()] == list(ctrl.channel_names)
    for name, p in zip(ctrl.channel_names, ctrl.paths):
        s = mat[f"Cd_{name}"][0, 0]
        nx = p.order
        for key in "ABCD":
            got = np.asarray(s[key], dtype=float)
            want = np.asarray(getattr(p, key), dtype=float)
            if nx == 0 and key != "D":
                assert got.size == 0
            else:
                np.testing.assert_array_equal(got.reshape(want.shape), want)
        assert s["Ts"][0, 0] == TS
        np.testing.assert_array_equal(s["num"][0], p.num)
        np.testing.assert_array_equal(s["den"][0], p.den)


def test_mat_rejects_channel_names_matlab_cannot_take(tmp_path):
    ctrl = Controller.from_polynomials([1.0], [[1.0]], TS, ("v-cm",))
    with pytest.raises(ValidationError, match="'v-cm' cannot form a MATLAB variable name"):
        write_mat(ctrl, tmp_path / "x.mat")
    assert not (tmp_path / "x.mat").exists()


# ------------------------------------------------------------------------------------------- python-control
def test_python_control_snippet(cli_main, tmp_path, ctrl):
    src = tmp_path / "k.json"
    save_controller(ctrl, src)
    result = _run(cli_main, "export", src, "--to", "python-control", "--out", tmp_path / "k_control.py")
    assert result.exit_code == 0, result.output
    ctrl = load_controller(src)
    text = (tmp_path / "k_control.py").read_text()
    assert text == python_snippet(ctrl, source="k.json")
    namespace: dict = {}
    exec(compile(text, "k_control.py", "exec"), namespace)
    assert namespace["Ts"] == TS and namespace["channels"] == ctrl.channel_names
    z = np.exp(1j * np.linspace(10.0, 0.999 * np.pi / TS, 200) * TS)
    for name, path in zip(ctrl.channel_names, ctrl.paths):
        snippet, api = namespace["K"][name], to_control(ctrl)[name]
        assert snippet.dt == api.dt == TS
        np.testing.assert_array_equal(snippet.num[0][0], api.num[0][0])
        np.testing.assert_array_equal(snippet.den[0][0], api.den[0][0])
        K = path.freq_response(z)
        # evaluation in z and in z^-1 round differently next to the integrator pole: 1e-9, not 1e-15
        assert np.max(np.abs(np.asarray(snippet(z)).reshape(-1) - K)) <= 1e-9 * np.max(np.abs(K))


# ------------------------------------------------------------------------------------------- JSON, errors
def test_cli_json_normalised(cli_main, tmp_path, ctrl):
    src = tmp_path / "k.json"
    save_controller(ctrl, src)
    src.write_text(json.dumps(json.loads(src.read_text())))  # compact, as another tool might write it
    result = _run(cli_main, "export", src, "--to", "json", "--out", tmp_path / "norm.json")
    assert result.exit_code == 0, result.output
    back, ref = load_controller(tmp_path / "norm.json"), load_controller(src)
    omega = np.geomspace(10.0, np.pi / TS, 50)
    np.testing.assert_array_equal(back.freq_response(omega), ref.freq_response(omega))
    assert (tmp_path / "norm.json").read_text().startswith('{\n  "format": "frdsynth.controller/1"')
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize(
    "text, pattern",
    [
        ("{not json", r"bad\.json: not valid JSON \(line 1"),
        ('{"format": "frdsynth.controller/1", "Ts": -1, "den": [1], "num": [[1]]}', r"bad\.json: field 'Ts'"),
        ('{"format": "frdsynth.controller/1", "Ts": 1e-4, "den": [1, 0.5]}', r"bad\.json: missing field 'num'"),
        (None, r"bad\.json: no such controller file"),
    ],
)
@pytest.mark.parametrize("target", ["json", "c", "mat"])
def test_cli_malformed_controller_is_one_line(cli_main, tmp_path, text, pattern, target):
    src = tmp_path / "bad.json"
    if text is not None:
        src.write_text(text)
    result = _run(cli_main, "export", src, "--to", target)
    assert result.exit_code == 2
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("frdsynth: error: ")
    assert re.search(pattern, lines[0]), lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ([] if text is None else ["bad.json"])


def test_cli_subprocess_exit_status(tmp_path):
    """The installed entry point: a bad file gives status 2 and one line on stderr, no traceback."""
    src = tmp_path / "bad.json"
    src.write_text("[]")
    entry = "from frdsynth.cli import main; main()"
    run = subprocess.run([sys.executable, "-c", entry, "export", str(src), "--to", "sos"],
                         capture_output=True, text=True)
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip() == f"frdsynth: error: {src}: expected a JSON object"
    assert "Traceback" not in run.stderr and run.stdout == ""
