"""The worked example ``examples/lab_plant`` end to end, as its README runs it: the committed records ->
``frdsynth identify`` -> ``frdsynth design --spec spec_bandwidth.toml`` (|W1 S| < 1 with w_b = 5 rad/s,
|U| <= 5, min ||S/s||_2, order 4 with an integrator) -> verified; then checked on the generating models
of ``make_records.py``, independently of the package's verification:

* closed-loop eigenvalues of each operating point's discrete model with the controller inside the unit
  circle;
* |W1 S| < 1 and |U| < 5 on 20 000 log-spaced frequencies of the models over the measured band
  (0.098-24.95 Hz) and below it down to 1e-4 Hz (the design constrains the extrapolated plant there);
* the report's step response estimated from the FRD: where the loop has not settled within the period,
  the estimate says so (its change over the last quarter of the period); where it has (today's design,
  with a real integrator), it is the models'.

``spec_min_u.toml`` (min ||U||_inf s.t. |W1 S| < 1, its bound bending at 0.1 Hz between the first two bins,
an octave apart): verified, and the models keep |W1 S| < 1 between those bins too (the between-points
estimate counts the weight's rise there: verify/bounds.weight_rise).

The last test (13 s) repeats the README's experiment with a PRBS of period 2047 (bins from 0.024 Hz): w_b = 4
verifies, holds on the models down to 1e-4 Hz, and the estimated step response is the models'.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from _examples import EXAMPLES, bound, load_example, loop_radius, reference_step, run_cli, spec_entries
from frdsynth.io.controller_json import load_controller
from frdsynth.io.frd_files import read_frd
from frdsynth.report.data import integrator_in_loop
from frdsynth.report.step import UNSETTLED
from frdsynth.step_response import step_response

LAB = EXAMPLES / "lab_plant"
SPEC = LAB / "spec_bandwidth.toml"
DENSE = 20_000


def _gen():
    return load_example("lab_plant", "make_records.py")


def _identify_and_design(directory, records, spec) -> tuple:
    run_cli(["identify", *records, "--out", directory / "frd.npz"])
    output = run_cli(["design", "--frd", directory / "frd.npz", "--spec", spec, "--out", directory / "design",
                      "--no-report"])
    return read_frd(directory / "frd.npz"), directory / "design", output


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    return _identify_and_design(tmp_path_factory.mktemp("lab"), sorted(LAB.glob("op*.mat")), SPEC)


def _check_verified(design, output) -> dict:
    assert (design / "controller.json").exists() and not (design / "controller.unverified.json").exists()
    record = json.loads((design / "metrics.json").read_text())
    checks = record["verification"]["checks"]
    assert record["status"] == "verified" and [c["status"] for c in checks] == ["passed"] * len(checks)
    assert output.count("check: pass") == len(checks)
    for c in checks:  # every check holds for every response within 2 std of the identified FRD
        assert c["evidence"]["uncertainty_sigma"] == 2.0
        if "independent_points" in c["evidence"]:
            assert c["evidence"]["independent_points"] >= 2 * c["evidence"]["design_points"]
    return record


def _model_levels(design, freq_hz, wb_spec) -> tuple[np.ndarray, np.ndarray]:
    """max over frequency of |W1 S| and of |U|/5 per operating point on the models."""
    gen, K = _gen(), load_controller(design / "controller.json")
    bounds = spec_entries(wb_spec)
    Kf = K.freq_response(2 * np.pi * freq_hz)[0]
    w1, u = [], []
    for op in gen.POINTS:
        S = 1 / (1 + gen.frequency_response(op, freq_hz) * Kf)
        w1.append(np.max(np.abs(S) / bound(bounds["W1 S"], freq_hz)))
        u.append(np.max(np.abs(Kf * S) / bound(bounds["|U| <= 5"], freq_hz)))
    return np.array(w1), np.array(u)


def test_design_verified(lab):
    frd, design, output = lab
    assert frd.plant_names == ("op1", "op2", "op3") and frd.omega.size == 255 and frd.has_std
    record = _check_verified(design, output)
    assert record["settings"]["fixed_integrator"] and record["settings"]["order"] == 4
    # the design adds the loop-gain bounds where the data cannot resolve the 2 Hz mode's phase
    assert any(c["name"].startswith("loop gain |G K|") for c in record["spec"]["hinf"])


def test_loop_on_the_models(lab):
    frd, design, _ = lab
    gen, K = _gen(), load_controller(design / "controller.json")
    for op in gen.POINTS:
        assert loop_radius(*gen.discrete(op), K) < 1, op.name
    w1, u = _model_levels(design, np.geomspace(1e-4, frd.freq_hz[-1], DENSE), SPEC)
    assert np.all(w1 < 1) and np.all(u < 1), (w1, u)


def test_min_u_design_holds_between_the_bins_where_its_bound_bends(tmp_path):
    frd, design, output = _identify_and_design(tmp_path, sorted(LAB.glob("op*.mat")), LAB / "spec_min_u.toml")
    _check_verified(design, output)
    gen, K = _gen(), load_controller(design / "controller.json")
    for op in gen.POINTS:
        assert loop_radius(*gen.discrete(op), K) < 1, op.name
    f = np.geomspace(1e-4, frd.freq_hz[-1], DENSE)
    Kf = K.freq_response(2 * np.pi * f)[0]
    w1 = spec_entries(LAB / "spec_min_u.toml")["W1 S"]
    level = [np.max(np.abs(1 / (1 + gen.frequency_response(op, f) * Kf)) / bound(w1, f)) for op in gen.POINTS]
    assert max(level) < 1, level


def test_step_estimate_says_whether_the_loop_has_settled(lab):
    """Where the models' step response after one period (10.22 s) is more than 2 % away from 1, the estimate,
    which ends at T(DC) = 1 by construction, must flag it (more than 1 % of change over the last quarter);
    elsewhere it must be the models' step response (within 0.01). Today's design is the second case on every
    operating point (README.md)."""
    frd, design, _ = lab
    gen, K = _gen(), load_controller(design / "controller.json")
    record = json.loads((design / "metrics.json").read_text())
    assert integrator_in_loop(record, K)
    est = step_response(frd.omega, frd.response, K.freq_response(frd.omega), frd.Ts, integrator=True, std=frd.std)
    truth = np.stack([reference_step(*gen.discrete(op), K, est.period) for op in gen.POINTS])
    unsettled = np.abs(truth[:, -1] - 1) > 0.02
    assert np.all(est.tail_change[unsettled] > UNSETTLED)
    assert np.all(np.max(np.abs(est.step - truth), axis=1)[~unsettled] < 0.01)


@pytest.mark.slow  # 20 s; the default run keeps the committed records' design on the models down to 1e-4 Hz
def test_a_longer_period_reaches_below_the_corner(tmp_path):
    """PRBS period 2047 (make_records.py --period 2047): bins from 0.0244 Hz, below the plants' corner. The
    spec with w_b = 4 verifies, |W1 S| < 1 and |U| < 5 hold on the models from 1e-4 Hz (the integral action
    is real), and the estimated step response is the models' within 0.005 (measured 0.001: the band's
    width is 0.003), with no warning."""
    subprocess.run([sys.executable, "-B", str(LAB / "make_records.py"), "--period", "2047", "--out", str(tmp_path)],
                   check=True, capture_output=True)
    spec = tmp_path / "spec_wb4.toml"
    spec.write_text(SPEC.read_text().replace("num = [0.5, 2.5]", "num = [0.5, 2.0]"))
    frd, design, output = _identify_and_design(tmp_path, sorted(tmp_path.glob("op*.mat")), spec)
    assert frd.omega.size == 1023
    _check_verified(design, output)
    w1, u = _model_levels(design, np.geomspace(1e-4, frd.freq_hz[-1], DENSE), spec)
    assert np.all(w1 < 1) and np.all(u < 1), (w1, u)
    gen, K = _gen(), load_controller(design / "controller.json")
    est = step_response(frd.omega, frd.response, K.freq_response(frd.omega), frd.Ts, integrator=True, std=frd.std)
    truth = np.stack([reference_step(*gen.discrete(op), K, est.period) for op in gen.POINTS])
    assert np.max(np.abs(est.step - truth)) < 0.005
    assert np.all(np.abs(est.tail_change) < UNSETTLED)
