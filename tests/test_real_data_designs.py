"""Designs on real-data look-alikes that must succeed (issue 16 sections 4 and 5), judged by the generating
models, never by the package's own checks.

* A stable low-pass family like the lab case (three operating points of a plant with a lightly damped
  mode near 2 Hz that moves, Ts = 20 ms): with |W1 S| < 1, W1 = 0.5 (s + w_b)/(s + 1e-5), |U| <= 5 and
  the objective ||S/s||_2 at order 4 with an integrator, a controller of exactly that structure is known
  to meet the bounds (``KNOWN``, its levels re-measured here on the models); the design must then succeed,
  from its own start and from the textbook integrator 0.05/(z - 1), whose levels (2.4 on W1 S) break the
  bound: phase 1 takes it there.
* The two-unit flexible stage (``examples/flexible_stage``'s first two units and spec, measured at 1000
  points with the example's noise): the design ends verified, and the models confirm it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy import signal

from _examples import EXAMPLES, load_example
from frdsynth.cli import main
from frdsynth.controller import Controller
from frdsynth.frd import FRD
from frdsynth.io.controller_json import load_controller
from frdsynth.io.frd_files import write_npz

# ------------------------------------------------------------------ the low-pass family
TS = 0.02
# (gain, time constant s, mode Hz, damping): the mode moves 1.6 -> 2.1 Hz with the operating point
OPERATING_POINTS = ((0.95, 1.2, 1.6, 0.05), (1.00, 1.0, 1.8, 0.04), (1.06, 0.9, 2.1, 0.06))
MODE_SHARE, ACTUATOR_HZ = 0.08, 15.0
W_B = 3.8  # rad/s: order 4 reaches about 1.0 at w_b = 4 (an H-infinity objective design), 0.96 here
U_MAX = 5.0
# an order-4 controller with an integrator, from an H-infinity objective design at w_b = 3 on these data
KNOWN = Controller.from_polynomials(
    [1.0, 0.15871682333136028, -1.5269875503116848, -0.2441743812388925, 0.6124451082192169],
    [[4.3131227317617356, -0.05623242792597405, -7.16606366408576, -0.3029308408591534, 3.3059353832227285]],
    TS, ("u",))
TEXTBOOK = Controller.from_polynomials([1.0, -1.0], [[0.0, 0.05]], TS, ("u",))  # 0.05 / (z - 1)

SPEC = f"""
[design]
order = 4
integrator = true
iterations = 3
margin = 0.01

[[hinf]]
name = "W1 S"
map = "S"
weight_tf = {{ num = [0.5, {0.5 * W_B}], den = [1, 1e-5] }}

[[hinf]]
name = "|U| <= 5"
map = "U"
channel = "u"
bound_db = {20 * np.log10(U_MAX)}

[spectra.int]
tf = {{ num = [1.0], den = [1.0, 1e-5] }}

[[objective]]
map = "S"
spectrum = "int"
"""


def _plant(op) -> tuple[np.ndarray, np.ndarray]:
    """G(z), ZOH at TS: (b, a) in descending powers of z."""
    g, tau, f, zeta = op
    wn, wa, c = 2 * np.pi * f, 2 * np.pi * ACTUATOR_HZ, MODE_SHARE
    mode = [1.0, 2 * zeta * wn, wn**2]
    num = np.polyadd(np.polymul([1 - c], mode), np.polymul([c * wn**2], [tau, 1.0]))
    den = np.polymul(np.polymul([tau, 1.0], mode), [1 / wa, 1.0])
    b, a, _ = signal.cont2discrete((g * num, den), TS, method="zoh")
    return np.ravel(b), np.ravel(a)


def _response(op, freq_hz):
    b, a = _plant(op)
    z = np.exp(2j * np.pi * np.asarray(freq_hz) * TS)
    return np.polyval(b, z) / np.polyval(a, z)


def _true_levels(K: Controller) -> tuple[float, float]:
    """max |W1 S| and max |U| / U_MAX over the operating points on 20000 log points."""
    f = np.geomspace(1e-3, 0.5 / TS, 20000)
    w = 2 * np.pi * f
    Kf = K.freq_response(w)[0]
    W1 = 0.5 * (1j * w + W_B) / (1j * w + 1e-5)
    s_level = u_level = 0.0
    for op in OPERATING_POINTS:
        S = 1 / (1 + _response(op, f) * Kf)
        s_level = max(s_level, np.max(np.abs(W1 * S)))
        u_level = max(u_level, np.max(np.abs(Kf * S)) / U_MAX)
    return s_level, u_level


def _closed_loop_radius(K: Controller, op) -> float:
    """Largest root of a_G d_K + b_G n_K (descending powers of z; K's coefficients are in z^-1)."""
    b, a = _plant(op)
    n, d = np.asarray(K.num[0], float), np.asarray(K.den, float)
    m = max(n.size, d.size)
    n, d = np.pad(n, (0, m - n.size)), np.pad(d, (0, m - d.size))
    return float(np.max(np.abs(np.roots(np.polyadd(np.polymul(a, d), np.polymul(b, n))))))


@pytest.fixture(scope="module")
def family(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("low_pass_family")
    f = np.geomspace(0.05, 24.9, 300)
    G = np.array([_response(op, f) for op in OPERATING_POINTS])[:, None]
    write_npz(FRD(2 * np.pi * f, G, TS, ("op1", "op2", "op3"), ("u",)), tmp / "family.npz")
    (tmp / "spec.toml").write_text(SPEC)
    (tmp / "textbook.json").write_text(json.dumps(
        {"format": "frdsynth.controller/1", "Ts": TS, "channels": ["u"], "num": [[0.0, 0.05]], "den": [1.0, -1.0]}))
    return tmp


def test_the_known_controller_is_feasible_and_the_textbook_start_is_not():
    s_level, u_level = _true_levels(KNOWN)
    assert s_level < 0.97 and u_level < 0.99
    assert all(_closed_loop_radius(KNOWN, op) < 1 for op in OPERATING_POINTS)
    # 0.05/(z - 1) stabilises every operating point but breaks the W1 S bound
    assert all(_closed_loop_radius(TEXTBOOK, op) < 1 for op in OPERATING_POINTS)
    assert _true_levels(TEXTBOOK)[0] > 2


@pytest.mark.parametrize("start", ["own", "textbook"])
def test_a_known_feasible_spec_designs(family, start):
    out = family / f"out_{start}"
    args = ["design", "--frd", str(family / "family.npz"), "--spec", str(family / "spec.toml"), "--out", str(out),
            "--no-report"]
    if start == "textbook":
        args += ["--initial", str(family / "textbook.json")]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    if start == "textbook":
        assert "start: the given initial controller" in res.output and "phase 1 round" in res.output
    K = load_controller(out / "controller.json")
    assert K.order == 4 and np.polyval(K.den, 1.0) == pytest.approx(0.0, abs=1e-12)  # the integrator
    s_level, u_level = _true_levels(K)
    assert s_level <= 1.0 and u_level <= 1.0
    assert all(_closed_loop_radius(K, op) < 1 for op in OPERATING_POINTS)


# ------------------------------------------------------------------ the two-unit stage, 1000 points
@pytest.mark.parametrize("grid", ["lin", "log"])
def test_two_unit_stage_at_1000_points_ends_verified(tmp_path, grid):
    md = load_example("flexible_stage", "make_data.py")
    units = md.UNITS[:2]
    n = 1000
    f = np.linspace(0.5 / md.TS / n, 0.5 / md.TS, n) if grid == "lin" else np.geomspace(1.0, 0.5 / md.TS, n)
    rng = np.random.default_rng(7)
    files = []
    for u in units:  # the example's noise: 0.3 % multiplicative plus a 1e-4 um/A floor
        G = md.frequency_response(u, f)
        G = (G * (1 + 0.003 * (rng.standard_normal(n) + 1j * rng.standard_normal(n)))
             + 1e-4 * (rng.standard_normal(n) + 1j * rng.standard_normal(n)))
        p = tmp_path / f"{u.name}.csv"
        np.savetxt(p, np.column_stack([f, G.real, G.imag]), delimiter=",", header="freq_hz,motor_re,motor_im",
                   comments="")
        files.append(p)
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["design", *[a for p in files for a in ("--frd", str(p))], "--spec",
                                    str(EXAMPLES / "flexible_stage" / "spec.toml"), "--ts", str(md.TS), "--out",
                                    str(out), "--no-report"])
    assert res.exit_code == 0, res.output
    assert "UNVERIFIED" not in res.output and "FAIL" not in res.output
    K = load_controller(out / "controller.json")
    # the truth: the noise-free models on 200000 points; the checks took the noisy data as exact, so the
    # model may exceed a bound by the data's 3-sigma noise, 20 log10(1 + 3 sqrt(2) 0.003) = 0.11 dB
    noise = 1 + 3 * np.sqrt(2) * 0.003
    fd = np.linspace(0.5, 0.5 / md.TS, 200_000)
    Kf = K.freq_response(2 * np.pi * fd)[0]
    high = fd >= 500
    u_bound_db = np.interp(np.log10(fd[high]), np.log10([500.0, 1500.0]), [30.0, 12.0])
    Ak, Bk, Ck, Dk = K.ss()
    for u in units:
        S = 1 / (1 + md.frequency_response(u, fd) * Kf)
        assert np.max(np.abs(S)) <= 2.0 * noise, u.name  # |S| <= 6 dB
        assert np.max(np.abs(Kf * S)[high] / 10 ** (u_bound_db / 20)) <= noise, u.name  # |U| roll-off
        Ag, Bg, Cg, _ = md.discrete_ss(u)
        A = np.block([[Ag - Bg @ Dk @ Cg, Bg @ Ck], [-Bk @ Cg, Ak]])
        assert np.max(np.abs(np.linalg.eigvals(A))) < 1, u.name
