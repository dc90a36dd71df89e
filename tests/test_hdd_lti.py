import numpy as np

from frdsynth.hdd.lti import simulate_blocked, simulate_reference


def test_blocked_equals_recursion():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((6, 6))
    A /= 1.05 * np.max(np.abs(np.linalg.eigvals(A)))
    B, C, D = rng.standard_normal((6, 2)), rng.standard_normal((3, 6)), rng.standard_normal((3, 2))
    u = rng.standard_normal((1001, 2))
    x0 = rng.standard_normal(6)
    ref = simulate_reference(A, B, C, D, u, x0=x0)
    for block in (1, 7, 64, 2000):
        assert np.allclose(simulate_blocked(A, B, C, D, u, block=block, x0=x0), ref, atol=1e-12, rtol=1e-12)


def test_blocked_double_integrator():
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    B = np.array([[0.5], [1.0]])
    C = np.array([[1.0, 0.0]])
    u = np.ones((500, 1))
    y = simulate_blocked(A, B, C, np.zeros((1, 1)), u, block=32)[:, 0]
    assert np.allclose(y, 0.5 * np.arange(500) ** 2)
