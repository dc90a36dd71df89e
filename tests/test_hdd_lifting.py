import numpy as np
import pytest

from frdsynth.hdd import CASES, TS, benchmark_frd, continuous_vcm_response, design_grid, fm_vcm
from frdsynth.hdd.lifting import lifted_paths
from frdsynth.hdd.plants import pzt_plant, vcm_plant


def _direct(path, omega):
    z = np.exp(1j * omega * TS)
    n = path.n_states
    return np.array([(path.Cs @ np.linalg.solve(zk * np.eye(n) - path.As, path.Bs))[0, 0] for zk in z])


def test_frd_shape_names_and_speed_path():
    frd = benchmark_frd(design_grid(10000))
    assert frd.response.shape == (9, 2, 10000)
    assert frd.channel_names == ("vcm", "pzt")
    assert frd.plant_names[0] == "case1" and frd.plant_names[-1] == "case9"
    assert frd.Ts == TS
    # |P_cv| about 0 dB at 1 kHz (SPEC section 2)
    assert abs(20 * np.log10(abs(continuous_vcm_response(2 * np.pi * 1000, CASES[1])))) < 1.0


@pytest.mark.parametrize("case", [CASES[0], CASES[4], CASES[8]])
def test_structured_response_equals_direct_solve(case):
    omega = np.geomspace(2 * np.pi * 5, np.pi / TS, 40)
    frd = benchmark_frd(omega, [case])
    for j, path in enumerate(lifted_paths(case)):
        ref = _direct(path, omega)
        assert np.max(np.abs(frd.response[0, j] - ref) / np.abs(ref)) < 1e-8


def test_against_python_control_lifting():
    """d2d(c2d(P_c, Ts/2, zoh) * F_m, Ts) built independently with python-control."""
    control = pytest.importorskip("control")
    case = CASES[2]
    omega = np.array([2 * np.pi * f for f in (50.0, 700.0, 3000.0, 11000.0, 24000.0)])
    fm = fm_vcm()
    for plant, ch, fmss in ((vcm_plant(case), 0, fm), (pzt_plant(case), 1, None)):
        from frdsynth.hdd.filters import fm_pzt

        fmss = fmss or fm_pzt()
        A, B, C = plant.ss()
        Pc = control.ss(A, B, C, 0)
        Pd = control.sample_system(Pc, TS / 2, method="zoh")
        F = control.ss(fmss.A, fmss.B, fmss.C, fmss.D, TS / 2)
        G = control.series(F, Pd)
        As = G.A @ G.A
        Bs = G.B + G.A @ G.B
        z = np.exp(1j * omega * TS)
        ref = np.array([(G.C @ np.linalg.solve(zk * np.eye(As.shape[0]) - As, Bs))[0, 0] for zk in z])
        got = benchmark_frd(omega, [case]).response[0, ch]
        assert np.max(np.abs(got - ref) / np.abs(ref)) < 1e-6


def test_aliasing_formula():
    """Independent check: P_d(z) = 1/2 sum_m G_f(w_m) (1 + w_m^-1), w_m = +-exp(j omega Ts/2)."""
    from scipy.signal import cont2discrete

    case = CASES[1]
    plant = pzt_plant(case)
    A, B, C = plant.ss()
    Ad, Bd, Cd, _, _ = cont2discrete((A, B, C, np.zeros((1, 1))), TS / 2, method="zoh")
    from frdsynth.hdd.filters import fm_pzt

    fm = fm_pzt()
    omega = np.linspace(2 * np.pi * 100, np.pi / TS * 0.99, 25)
    w0 = np.exp(1j * omega * TS / 2)
    total = 0
    for w in (w0, -w0):
        Pz = np.array([(Cd @ np.linalg.solve(wk * np.eye(A.shape[0]) - Ad, Bd))[0, 0] for wk in w])
        Fz = np.array([(fm.C @ np.linalg.solve(wk * np.eye(fm.A.shape[0]) - fm.A, fm.B))[0, 0] + fm.D[0, 0] for wk in w])
        total = total + 0.5 * Pz * Fz * (1 + 1 / w)
    got = benchmark_frd(omega, [case]).response[0, 1]
    assert np.max(np.abs(got - total) / np.abs(total)) < 1e-8


def test_the_frd_on_two_threads_is_the_frd_on_one(monkeypatch):
    """benchmark_frd splits large grids over two threads: the same responses (BLAS rounding aside)."""
    from frdsynth.hdd import lifting

    omega = np.linspace(10.0, np.pi / lifting.P.TS, 2000)
    monkeypatch.setattr(lifting, "PARALLEL_ABOVE", 10**12)
    one = lifting.benchmark_frd(omega).response
    monkeypatch.setattr(lifting, "PARALLEL_ABOVE", 0)
    two = lifting.benchmark_frd(omega).response
    np.testing.assert_allclose(two, one, rtol=1e-13, atol=0)
