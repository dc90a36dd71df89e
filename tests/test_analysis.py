import json
import math

import numpy as np
import pytest

from frdsynth.analysis import closed_loop, h2_norm_sq, loop_margins, margins
from frdsynth.controller import Controller
from frdsynth.frd import FRD

TS = 1e-3


def _frd(omega):
    z = np.exp(1j * omega * TS)
    G1 = 0.1 / (z - 0.9)  # first order
    G2 = 0.05 / z
    return FRD(omega, np.stack([G1, G2])[None], TS, ("p",), ("a", "b"))


def test_closed_loop_identities():
    omega = np.linspace(1, np.pi / TS, 2000)
    frd = _frd(omega)
    K = Controller.from_polynomials([1.0, -0.5], [[2.0, 0.0], [1.0, 0.3]], TS, ("a", "b"))
    cl = closed_loop(frd, K)
    Kf = K.freq_response(omega)
    L = (frd.response[0] * Kf).sum(axis=0)
    assert np.allclose(cl.L[0], L)
    assert np.allclose(cl.S + cl.T, 1)
    assert np.allclose(cl.U[0], Kf * cl.S[0])
    assert np.allclose(cl.Y[0].sum(axis=0), cl.T[0])
    only_a = closed_loop(frd, K, channels=["a"])
    assert np.allclose(only_a.L[0], frd.response[0, 0] * Kf[0])


def test_h2_norm_first_order():
    a = 0.8
    omega = np.linspace(1e-6, np.pi / TS, 200001)
    H = 1.0 / (1 - a * np.exp(-1j * omega * TS))
    assert h2_norm_sq(H, omega, TS) == pytest.approx(1 / (1 - a * a), rel=1e-4)


def test_margins_against_python_control():
    control = pytest.importorskip("control")
    omega = np.geomspace(0.1, np.pi / TS, 20000)
    z = np.exp(1j * omega * TS)
    L = 0.5 * 0.1 / ((z - 1) * (z - 0.8)) * 2
    gm, pm, _, wpc, wgc, _ = control.stability_margins(
        control.tf([0.1], np.polymul([1, -1], [1, -0.8]), TS))
    m = loop_margins(L, omega)
    assert m.crossover_hz == pytest.approx(wgc / (2 * np.pi), rel=1e-3)
    assert m.phase_margin_deg == pytest.approx(pm, abs=0.05)
    assert m.phase_margin_hz == m.crossover_hz
    assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=0.05)
    assert m.gain_margin_hz == pytest.approx(wpc / (2 * np.pi), rel=1e-3)
    S = 1 / (1 + L)
    assert m.peak_sensitivity_db == pytest.approx(20 * np.log10(np.max(np.abs(S))))


def test_margins_list():
    omega = np.linspace(1, np.pi / TS, 500)
    frd = _frd(omega)
    K = Controller.from_polynomials([1.0], [[1.0], [0.0]], TS, ("a", "b"))
    assert len(margins(closed_loop(frd, K))) == 1


# Loops with several crossings, discretised (ZOH) at TS_LOOPS and evaluated on OMEGA_LOOPS: 20000
# log-spaced points, a step h = ln(f_max / f_min) / 19999 = 5.2e-4 in ln f. Linear interpolation inside
# a step errs by about h^2/8 |y''| (y: dB or phase against ln f): 3e-8 of the local curvature, at most
# 1e-5 relative in frequency and 1e-3 dB or deg near the zeta = 0.01 resonance (measured: 2e-7 and 5e-5).
# The reference is python-control's exact polynomial method.
TS_LOOPS = 1e-4
OMEGA_LOOPS = np.geomspace(1.0, np.pi / TS_LOOPS, 20000)
REL_HZ, ABS_MARGIN = 1e-5, 1e-3


def _loop(name):
    control = pytest.importorskip("control")
    s = control.tf("s")
    if name == "conditional, GM above crossover":
        # double integrator, lag (pole 100, zero 300 rad/s), lead (zero 1e3, poles 2e4): the phase rises
        # through -180 deg at 73 Hz (|L| = +30 dB) and falls through it again at 1618 Hz
        Lc, wc = 1 / s**2 * (s / 300 + 1) / (s / 100 + 1) * (s / 1000 + 1) / (s / 20000 + 1) ** 2, 5000
    elif name == "conditional, GM below crossover":
        # the lag close to the crossover: the phase crossing at 399 Hz (|L| = +7.2 dB) is closer to
        # 0 dB than the one at 1596 Hz (-11.9 dB), so the gain margin is -7.2 dB, below the crossover
        Lc = 1 / s**2 * (s / 3000 + 1) / (s / 1000 + 1) * (s / 2500 + 1) / (s / 60000 + 1) / (s / 20000 + 1)
        wc = 4000
    else:
        # a zeta = 0.01 resonance at 2.4 kHz lifts |L| above 1 again: gain crossings at 476, 2233 and
        # 2506 Hz; the smallest |PM| (-7.9 deg, a phase-stabilised but stable loop) is at 2233 Hz
        Lc, wc = 1 / s**2 * (s / 1500 + 1) / (s / 15000 + 1) * 15000**2 / (s**2 + 300 * s + 15000**2), 3000
    Ld = control.c2d(Lc / abs(Lc(1j * wc)), TS_LOOPS, "zoh")
    assert np.all(np.abs(control.feedback(Ld, 1).poles()) < 1)
    return Ld, Ld(np.exp(1j * OMEGA_LOOPS * TS_LOOPS))


LOOPS = ["conditional, GM above crossover", "conditional, GM below crossover", "resonance"]


def _assert_crossings(ours, freq_rad, margin, grid, *, rel_hz, abs_hz, abs_margin):
    """``ours`` (Crossing tuple) equals the reference crossings that lie inside the grid."""
    inside = (freq_rad > grid[0]) & (freq_rad < grid[-1])
    assert [c.freq_hz for c in ours] == pytest.approx(freq_rad[inside] / (2 * np.pi), rel=rel_hz, abs=abs_hz)
    assert [c.margin for c in ours] == pytest.approx(margin[inside], abs=abs_margin)


def _assert_like_python_control(m, ref, *, rel_hz, abs_hz, abs_margin):
    gm, pm, sm, wpc, wgc, _ = ref
    assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=abs_margin)
    assert m.gain_margin_hz == pytest.approx(wpc / (2 * np.pi), rel=rel_hz, abs=abs_hz)
    assert m.phase_margin_deg == pytest.approx(pm, abs=abs_margin)
    assert m.phase_margin_hz == pytest.approx(wgc / (2 * np.pi), rel=rel_hz, abs=abs_hz)
    assert m.modulus_margin == pytest.approx(sm, rel=1e-4)


@pytest.mark.parametrize("name", LOOPS)
def test_all_crossings_and_minimum_margins_as_python_control(name):
    control = pytest.importorskip("control")
    Ld, L = _loop(name)
    m = loop_margins(L, OMEGA_LOOPS)
    GM, PM, _, W180, WC, _ = control.stability_margins(Ld, returnall=True)
    tol = dict(rel_hz=REL_HZ, abs_hz=0.0, abs_margin=ABS_MARGIN)
    _assert_crossings(m.phase_crossings, W180, 20 * np.log10(GM), OMEGA_LOOPS, **tol)
    _assert_crossings(m.gain_crossings, WC, PM, OMEGA_LOOPS, **tol)
    _assert_like_python_control(m, control.stability_margins(Ld), **tol)
    assert m.crossover_hz == m.gain_crossings[0].freq_hz  # in these loops |L| falls there


def test_named_crossings_of_the_test_loops():
    """What the loops are built to show (python-control agrees, see above)."""
    m = loop_margins(_loop("conditional, GM above crossover")[1], OMEGA_LOOPS)
    assert [round(c.freq_hz) for c in m.phase_crossings] == [73, 1618]
    assert (round(m.gain_margin_db, 2), round(m.gain_margin_hz)) == (8.20, 1618)
    m = loop_margins(_loop("conditional, GM below crossover")[1], OMEGA_LOOPS)
    assert (round(m.gain_margin_db, 2), round(m.gain_margin_hz)) == (-7.24, 399)
    assert m.gain_margin_hz < m.crossover_hz
    m = loop_margins(_loop("resonance")[1], OMEGA_LOOPS)
    assert [round(c.freq_hz) for c in m.gain_crossings] == [476, 2233, 2506]
    assert round(m.crossover_hz) == 476
    assert (round(m.phase_margin_deg, 2), round(m.phase_margin_hz)) == (-7.90, 2233)


@pytest.mark.parametrize("name", LOOPS)
def test_disk_margin_as_python_control(name):
    control = pytest.importorskip("control")
    Ld, L = _loop(name)
    m = loop_margins(L, OMEGA_LOOPS)
    alpha, dgm, dpm = control.disk_margins(Ld, OMEGA_LOOPS, skew=0.0)
    assert (m.disk_margin, m.disk_gain_margin_db, m.disk_phase_margin_deg) == pytest.approx(
        (alpha, dgm, dpm), rel=1e-12)
    S = 1 / (1 + L)
    assert m.disk_margin == pytest.approx(1 / np.max(np.abs(S - 0.5)))
    assert m.disk_margin_hz == OMEGA_LOOPS[np.argmax(np.abs(S - 0.5))] / (2 * np.pi)


def test_disk_margin_closed_form():
    # L = k/(z - 1): |S - 1/2| = |z - 1 - k| / (2 |z - 1 + k|) grows with frequency to (2 + k)/(2 (2 - k))
    # at z = -1, so alpha = 2 (2 - k)/(2 + k) = 1.2 for k = 0.5, a gain variation (2 + alpha)/(2 - alpha)
    # = 4 (12.04 dB, here equal to the classical GM: L(-1) = -1/4) and 2 atan(alpha/2) = 61.93 deg
    omega = np.linspace(1.0, np.pi / TS, 5000)
    m = loop_margins(0.5 / (np.exp(1j * omega * TS) - 1), omega)
    assert m.disk_margin == pytest.approx(1.2, rel=1e-12)
    assert m.disk_margin_hz == pytest.approx(0.5 / TS)
    assert m.disk_gain_margin_db == pytest.approx(20 * np.log10(4.0), rel=1e-12)
    assert m.disk_phase_margin_deg == pytest.approx(61.9275, abs=1e-4)
    # the integrator 1/(j w): |S - 1/2| = 1/2 everywhere, alpha = 2 (any gain up to rounding), +-90 deg
    m = loop_margins(1 / (1j * omega), omega)
    assert m.disk_margin == pytest.approx(2.0, rel=1e-12)
    assert m.disk_phase_margin_deg == pytest.approx(90.0)
    # L = 1/2: alpha = 1 / |2/3 - 1/2| = 6 > 2, any gain, +-2 atan(3) = 143.13 deg
    m = loop_margins(np.full(omega.size, 0.5 + 0j), omega)
    assert m.disk_margin == pytest.approx(6.0)
    assert m.disk_gain_margin_db == math.inf
    assert m.disk_phase_margin_deg == pytest.approx(143.1301, abs=1e-4)


# python-control's margins take 3.3 s a call at 20000 points: case 1 in the default run, case 9 with the slow
@pytest.mark.parametrize("case", [1, pytest.param(9, marks=pytest.mark.slow)])
def test_example_controller_on_benchmark_cases_as_python_control(case):
    """The benchmark's example controllers on cases 1 and 9 against python-control's FRD method
    (splines through the same samples and root finding): two interpolants of one function inside a
    step of the 1.26 Hz linear design grid differ by O(step^2 |y''|), measured at most 9e-4 Hz and
    2e-4 dB or deg; we allow 0.01 Hz (under 1 % of a step) and 1e-3 dB or deg."""
    control = pytest.importorskip("control")
    from frdsynth.hdd import benchmark_frd, design_grid, example_controller

    omega = design_grid(20000)
    L = closed_loop(benchmark_frd(omega, [case]), example_controller()).L[0]
    tol = dict(rel_hz=0.0, abs_hz=0.01, abs_margin=1e-3)
    m = loop_margins(L, omega)
    sys = control.frd(L, omega)
    GM, PM, _, W180, WC, _ = control.stability_margins(sys, returnall=True)
    _assert_crossings(m.phase_crossings, W180, 20 * np.log10(GM), omega, **tol)
    _assert_crossings(m.gain_crossings, WC, PM, omega, **tol)
    _assert_like_python_control(m, control.stability_margins(sys), **tol)
    if case == 1:
        # the phase crossing at 12.8 kHz (7.09 dB) is closer to 0 dB than the first one above the crossover
        # (4.9 kHz, 13.87 dB, the gain margin reported before the control convention)
        assert (round(m.gain_margin_db, 2), round(m.gain_margin_hz)) == (7.09, 12848)
        assert [round(c.margin, 2) for c in m.phase_crossings][:2] == [-32.34, 13.87]
        assert round(m.phase_margin_deg, 1) == 57.0
    else:
        assert (round(m.gain_margin_db, 2), round(m.gain_margin_hz)) == (7.93, 4290)
        assert round(m.phase_margin_deg, 1) == 48.7


def test_no_crossing_and_json():
    omega = np.linspace(1, np.pi / TS, 500)
    m = loop_margins(np.full(500, 0.5 + 0j), omega)
    assert m.phase_crossings == () and m.gain_crossings == ()
    assert m.gain_margin_db == math.inf and math.isnan(m.gain_margin_hz)
    assert m.phase_margin_deg == math.inf and math.isnan(m.phase_margin_hz)
    assert math.isnan(m.crossover_hz)
    d = m.as_dict()
    assert d["gain_margin_db"] is None and d["phase_margin_hz"] is None and d["phase_crossings"] == []
    assert d["disk_gain_margin_db"] is None and d["disk_margin"] == pytest.approx(6.0)
    json.dumps(d, allow_nan=False)
    m = loop_margins(_loop("resonance")[1], OMEGA_LOOPS)
    d = m.as_dict()
    assert list(d) == ["crossover_hz", "gain_margin_db", "gain_margin_hz", "phase_margin_deg",
                       "phase_margin_hz", "phase_crossings", "gain_crossings", "disk_margin",
                       "disk_margin_hz", "disk_gain_margin_db", "disk_phase_margin_deg",
                       "peak_sensitivity_db", "peak_sensitivity_hz", "modulus_margin"]
    assert d["gain_crossings"][1] == {"freq_hz": m.phase_margin_hz, "margin": m.phase_margin_deg}
    assert json.loads(json.dumps(d, allow_nan=False)) == d


def test_loop_margins_validates_its_input():
    from frdsynth.errors import ValidationError

    omega = np.linspace(1, np.pi / TS, 4)
    with pytest.raises(ValidationError, match="nonzero"):
        loop_margins(np.array([1.0, 0.5, 0.0, 0.1], dtype=complex), omega)
    with pytest.raises(ValidationError, match="shape"):
        loop_margins(np.ones(3, dtype=complex), omega)
