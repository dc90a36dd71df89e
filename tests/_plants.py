"""Generated "measured" plants with known truth, for the verification tests.

A motor-driven stage, position (um) per current (A): a low-frequency part with 0, 1 or 2 poles at s = 0,
and one non-collocated flexible mode near 2.3 kHz (1 % damping), ZOH-discretised at TS with one sample of
computation delay. ``kind`` 2: a rigid body (double integrator); 1: an integrator with a pole at 300 Hz
(a velocity-damped stage); 0: a stiff stage, a well-damped suspension mode at 200 Hz (no pole at z = 1).
Two units differ in gain and mode frequency. :func:`closed_loop_radius` is the truth a design is judged by:
the largest closed-loop eigenvalue radius with the discrete model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import signal

TS = 1e-4
NYQUIST_HZ = 0.5 / TS
UNITS = ((4.0e6, 2300.0), (4.2e6, 2150.0))  # (gain, flexible mode Hz)


def continuous_ss(kind: int, unit: int):
    g, f_mode = UNITS[unit]
    if kind == 2:
        A0 = np.array([[0.0, 1.0], [0.0, 0.0]])
    elif kind == 1:
        A0 = np.array([[0.0, 1.0], [0.0, -2 * np.pi * 300.0]])
    elif kind == 0:
        w0 = 2 * np.pi * 200.0
        A0 = np.array([[0.0, 1.0], [-w0 * w0, -2 * 0.5 * w0]])
    else:
        raise ValueError(kind)
    w = 2 * np.pi * f_mode
    A = np.zeros((4, 4))
    A[:2, :2] = A0
    A[2:, 2:] = [[0.0, 1.0], [-w * w, -2 * 0.01 * w]]
    B = np.array([[0.0], [1.0], [0.0], [-0.25]]) * g
    C = np.array([[1.0, 0.0, 1.0, 0.0]])
    return A, B, C, np.zeros((1, 1))


def discrete_ss(kind: int, unit: int):
    """ZOH at TS followed by one sample of delay (the input applied one sample late)."""
    Ad, Bd, Cd, _, _ = signal.cont2discrete(continuous_ss(kind, unit), TS, method="zoh")
    n = Ad.shape[0]
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = Ad
    A[:n, n:] = Bd
    B = np.zeros((n + 1, 1))
    B[n] = 1.0
    return A, B, np.hstack([Cd, np.zeros((1, 1))]), np.zeros((1, 1))


def response(kind: int, unit: int, freq_hz: np.ndarray) -> np.ndarray:
    A, B, C, _ = discrete_ss(kind, unit)
    z = np.exp(2j * np.pi * np.asarray(freq_hz) * TS)
    # a solve per point: the double integrator's A is a Jordan block, no eigenvector basis
    M = z[:, None, None] * np.eye(A.shape[0])[None] - A[None]
    return (C @ np.linalg.solve(M, np.broadcast_to(B, (z.size,) + B.shape)))[:, 0, 0]


def grid(kind_of_grid: str, n: int, f_low: float = 5.0) -> np.ndarray:
    if kind_of_grid == "log":
        return np.geomspace(f_low, NYQUIST_HZ, n)
    return np.linspace(NYQUIST_HZ / n, NYQUIST_HZ, n)


def write_units(directory: Path, kind: int, freq_hz: np.ndarray, *, noise: float = 0.003, seed: int = 1):
    """One CSV per unit (``u1.csv``, ``u2.csv``, channel ``motor``) with complex multiplicative noise."""
    rng = np.random.default_rng(seed)
    directory.mkdir(parents=True, exist_ok=True)
    files = []
    for u in range(len(UNITS)):
        G = response(kind, u, freq_hz)
        G = G * (1 + noise * (rng.standard_normal(G.size) + 1j * rng.standard_normal(G.size)))
        p = directory / f"u{u + 1}.csv"
        rows = "\n".join(f"{float(f)!r},{float(g.real)!r},{float(g.imag)!r}" for f, g in zip(freq_hz, G))
        p.write_text("freq_hz,motor_re,motor_im\n" + rows + "\n")
        files.append(p)
    return files


def closed_loop_radius(kind: int, controller) -> float:
    """Largest closed-loop eigenvalue radius over the units, u = K e, e = -y."""
    Ak, Bk, Ck, Dk = controller.ss()
    out = 0.0
    for u in range(len(UNITS)):
        Ag, Bg, Cg, _ = discrete_ss(kind, u)
        A = np.block([[Ag - Bg @ Dk @ Cg, Bg @ Ck], [-Bk @ Cg, Ak]])
        out = max(out, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return out


def true_peak_db(kind: int, controller, n: int = 40000) -> float:
    """max |S| in dB over the units on a dense grid of the model."""
    f = np.linspace(1.0, NYQUIST_HZ, n)
    K = controller.freq_response(2 * np.pi * f)[0]
    return max(float(np.max(20 * np.log10(np.abs(1 / (1 + response(kind, u, f) * K))))) for u in range(len(UNITS)))


# a small design of these stages, |S| <= 6 dB and S d in the objective (:func:`stage_spec`); margin 1 %: the
# design stays 1 % inside the bound, which the verification can confirm where the data's phase steps are
# below 2 acos(0.99) = 16 deg (:mod:`frdsynth.verify.bounds`)
STAGE_SPEC = """
[design]
order = {order}
iterations = {iterations}
poles_at_one = {poles}
margin = {margin}

[[hinf]]
name = "|S| <= 6 dB"
map = "S"
bound_db = 6

[spectra.d]
tf = {{ num = [1.0], den = [0.005, 1.0] }}

[[objective]]
map = "S"
spectrum = "d"
"""


def stage_spec(poles: int, *, order: int = 6, iterations: int = 1, margin: float = 0.01) -> str:
    """The TOML of :data:`STAGE_SPEC` declaring ``poles`` poles at z = 1."""
    return STAGE_SPEC.format(poles=poles, order=order, iterations=iterations, margin=margin)
