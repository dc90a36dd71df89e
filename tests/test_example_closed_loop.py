"""The worked example ``examples/closed_loop`` end to end, as its README runs it: the committed record of
the loop -> ``frdsynth identify --reference r`` -> ``frdsynth design --spec spec.toml`` (the rigid body's 2
poles at z = 1 from the data, an integrator, |S| <= 6 dB, a low-frequency |S| shape, a |U| roll-off) ->
verified; then checked on the generating model of ``make_records.py``, independently of the package's
verification:

* closed-loop eigenvalues of the discrete model with the controller inside the unit circle;
* the three bounds on 20 000 log-spaced frequencies of the model from 0.01 Hz (below the first bin,
  0.98 Hz, too: the rigid body and the integrator make |S| fall by 60 dB/decade there) to 499.5 Hz;
* the step response the report estimates from the FRD is the model's within 0.005 (measured 0.0018, where
  the band of the std is 0.003 wide), and says that the loop settles within the period (1.023 s).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from _examples import EXAMPLES, bound, load_example, loop_radius, reference_step, run_cli, spec_entries
from frdsynth.io.controller_json import load_controller
from frdsynth.io.frd_files import read_frd
from frdsynth.report.step import UNSETTLED
from frdsynth.step_response import step_response

EXAMPLE = EXAMPLES / "closed_loop"
SPEC = EXAMPLE / "spec.toml"


@pytest.fixture(scope="module")
def servo(tmp_path_factory):
    d = tmp_path_factory.mktemp("servo")
    run_cli(["identify", EXAMPLE / "servo.mat", "--reference", "r", "--out", d / "frd.npz"])
    output = run_cli(["design", "--frd", d / "frd.npz", "--spec", SPEC, "--out", d / "design", "--no-report"])
    return read_frd(d / "frd.npz"), d / "design", output


def test_design_verified(servo):
    frd, design, output = servo
    assert frd.omega.size == 511 and frd.has_std
    assert "2 pole(s) at z = 1 (data: 2)" in output
    record = json.loads((design / "metrics.json").read_text())
    checks = record["verification"]["checks"]
    assert record["status"] == "verified" and [c["status"] for c in checks] == ["passed"] * len(checks)
    assert (design / "controller.json").exists()
    for c in checks:
        assert c["evidence"]["uncertainty_sigma"] == 2.0
    (stability,) = [c for c in checks if "pole_count_used" in c["evidence"]]
    assert stability["evidence"]["pole_count_used"] == 2


def test_loop_on_the_model(servo):
    _, design, _ = servo
    gen, K = load_example("closed_loop", "make_records.py"), load_controller(design / "controller.json")
    assert loop_radius(*gen.plant(), K) < 1
    f = np.geomspace(0.01, 499.5, 20_000)
    Kf = K.freq_response(2 * np.pi * f)[0]
    S = 1 / (1 + gen.frequency_response(f) * Kf)
    bounds = spec_entries(SPEC)
    for name, M in (("|S| <= 6 dB", S), ("low-frequency |S| shape", S), ("|U| roll-off", Kf * S)):
        assert np.max(np.abs(M) / bound(bounds[name], f)) < 1, name


def test_step_estimate_is_the_models(servo):
    frd, design, _ = servo
    gen, K = load_example("closed_loop", "make_records.py"), load_controller(design / "controller.json")
    est = step_response(frd.omega, frd.response, K.freq_response(frd.omega), frd.Ts, integrator=True, std=frd.std)
    truth = reference_step(*gen.plant(), K, est.period)
    assert np.max(np.abs(est.step[0] - truth)) < 0.005
    assert abs(est.tail_change[0]) < UNSETTLED
