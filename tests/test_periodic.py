"""The periodic-disturbance learning law (exact, known answers) and its per-harmonic gain design."""

import numpy as np
import pytest

from frdsynth.errors import ValidationError
from frdsynth.periodic.gains import design_gains, least_gain, rho_min
from frdsynth.periodic.law import LearningLaw, LiftedLoop, learning_matrix, run_reference, run_table

N = 24  # a short period keeps the step-by-step references fast


def _project(x, harmonics):
    """The part of one period of x at the given harmonics (and their mirrors)."""
    X = np.fft.fft(x)
    keep = np.zeros(x.size, dtype=bool)
    keep[harmonics] = True
    keep[x.size - np.asarray(harmonics)] = True
    return np.fft.ifft(np.where(keep, X, 0)).real


def _random_loop(seed, n=5, radius=0.8):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = Q @ np.diag(radius * rng.uniform(-1, 1, n)) @ Q.T
    return A, rng.standard_normal(n) * 0.3, rng.standard_normal(n) * 0.3, 0.2


def test_ideal_loop_table_converges_to_the_disturbance_geometrically():
    # e' = r - c exactly (S = 1): per harmonic c_h after j periods = (1 - (1 - g)^j) d_h, nothing else learned
    rng = np.random.default_rng(0)
    d = rng.standard_normal(N) + 0.7  # with a DC part and a Nyquist part, never learned
    h = np.arange(1, N // 2)
    g = 0.4 - 0.1j
    law = LearningLaw(N, h, np.full(h.size, g))
    revs = 9
    table = run_table(LiftedLoop.build(np.zeros((1, 1)), [0.0], [0.0], 0.0, N), law, np.tile(d, revs))
    target = _project(d, h)
    for j in range(revs):
        want = np.fft.ifft(np.fft.fft(target) * np.where(np.isin(np.arange(N), np.r_[h, N - h]),
                                                         1 - (1 - np.where(np.arange(N) < N // 2, g, np.conj(g))) ** j, 0)).real
        np.testing.assert_allclose(table[j * N:(j + 1) * N], want, atol=1e-12)
    # gain 1: one period learns the learned harmonics exactly
    law1 = LearningLaw(N, h, np.ones(h.size))
    t1 = run_table(LiftedLoop.build(np.zeros((1, 1)), [0.0], [0.0], 0.0, N), law1, np.tile(d, 3))
    np.testing.assert_allclose(t1[N:2 * N], target, atol=1e-12)
    assert abs(t1[N:].reshape(2, N).mean(axis=1)).max() < 1e-12  # DC never learned


def test_lifted_run_is_the_step_by_step_law():
    A, B, C, D = _random_loop(1)
    rng = np.random.default_rng(2)
    law = LearningLaw(N, np.array([1, 2, 5, 11]), rng.standard_normal(4) * 0.3 + 1j * rng.standard_normal(4) * 0.2)
    r = np.tile(rng.standard_normal(N), 7)[: 7 * N - 5] + 0.1 * rng.standard_normal(7 * N - 5)
    used, _ = run_reference(A, B, C, D, law, r)
    np.testing.assert_allclose(run_table(LiftedLoop.build(A, B, C, D, N), law, r), used, atol=1e-12, rtol=0)


def test_learning_matrix_is_the_update():
    rng = np.random.default_rng(3)
    law = LearningLaw(N, np.array([3, 4]), np.array([0.5 + 0.2j, -0.1j]))
    e = rng.standard_normal(N)
    np.testing.assert_allclose(learning_matrix(law) @ e, law.update(np.zeros(N), e), atol=1e-13)


@pytest.mark.parametrize("gain, converges", [(0.5, True), (-0.5, False)])
def test_convergence_radius_predicts_the_simulation(gain, converges):
    A, B, C, D = _random_loop(4, radius=0.3)
    lifted = LiftedLoop.build(A, B, C, D, N)
    law = LearningLaw(N, np.array([2, 3]), np.full(2, gain + 0j))
    radius = lifted.convergence_radius(law)
    assert (radius < 1) == converges
    rng = np.random.default_rng(5)
    d = rng.standard_normal(N)
    table = run_table(lifted, law, np.tile(d, 60))
    change = np.abs(table[-N:] - table[-2 * N:-N]).max()
    assert (change < 1e-6) == converges


def test_rho_min_and_least_gain_closed_forms():
    phi = 1.2
    S = np.exp(1j * np.array([phi / 2, -phi / 2]))
    g, r = rho_min(S)
    assert r == pytest.approx(np.sin(phi / 2), abs=1e-6)
    assert g == pytest.approx(np.cos(phi / 2), abs=1e-5)
    s = 2.0 * np.exp(0.7j)
    assert least_gain([s], 0.6) == pytest.approx(0.4 / s, abs=1e-6)
    assert least_gain(S, 0.5 * np.sin(phi / 2)) is None  # below rho_min: infeasible


def test_design_gains_learns_only_what_pays_and_converges():
    H = np.array([1, 2, 3])
    # harmonic 1: easy; 2: modes in opposition (rho_min = 1, never robust); 3: noise far above the disturbance
    S_conv = np.array([[1.0, 1.0, 1.0], [0.9 * np.exp(0.3j), -1.0, 1.1]])
    S_perf = S_conv[:1]
    W2 = np.ones((1, 3))
    sigma2 = np.array([[1e-4, 1e-4, 100.0]])
    law, report = design_gains(H, S_conv, S_perf, W2, sigma2, np.ones(3), period=N, window=(2, 50), rho_max=0.95)
    assert list(law.harmonics) == [1]
    assert np.all(np.abs(1 - law.gain[0] * S_conv[:, 0]) <= 0.95 + 1e-6)
    assert [c.learned for c in report] == [True, False, False]
    assert report[0].power_with < report[0].power_without


def test_law_json_round_trip_and_errors():
    law = LearningLaw(420, np.array([1, 5, 209]), np.array([0.1 + 0.2j, 0.3, -0.4j]))
    back = LearningLaw.from_dict(law.to_dict())
    assert list(back.harmonics) == [1, 5, 209]
    np.testing.assert_array_equal(back.gain, law.gain)
    bad = [
        ({"period": 420, "harmonics": [1], "gain_re": [0.1]}, "gain_im"),
        ({"period": 420, "harmonics": [210], "gain_re": [0.1], "gain_im": [0]}, "1..209"),
        ({"period": 420, "harmonics": [3, 2], "gain_re": [0.1, 0], "gain_im": [0, 0]}, "increasing"),
        ({"period": 420, "harmonics": [1, 2], "gain_re": [0.1], "gain_im": [0]}, "gains"),
        ({"period": 2.5, "harmonics": [1], "gain_re": [0.1], "gain_im": [0]}, "period"),
        ({"period": 420, "harmonics": ["a"], "gain_re": [0.1], "gain_im": [0]}, "integers"),
        ({"period": 10**6, "harmonics": [1], "gain_re": [0.1], "gain_im": [0]}, "3..65536"),
        ({"period": 420, "harmonics": [1], "gain_re": ["0.1"], "gain_im": [0]}, "list of numbers"),
        ({"period": 420, "harmonics": [1], "gain_re": [0.1], "gain_im": [True]}, "list of numbers"),
    ]
    for d, words in bad:
        with pytest.raises(ValidationError, match=words):
            LearningLaw.from_dict(d, src="c.json")
