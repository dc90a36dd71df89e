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
    assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=0.05)
    S = 1 / (1 + L)
    assert m.peak_sensitivity_db == pytest.approx(20 * np.log10(np.max(np.abs(S))))


def test_margins_list():
    omega = np.linspace(1, np.pi / TS, 500)
    frd = _frd(omega)
    K = Controller.from_polynomials([1.0], [[1.0], [0.0]], TS, ("a", "b"))
    assert len(margins(closed_loop(frd, K))) == 1
