"""Generate the "measured" frequency responses of the flexible positioning stage (``unit1.csv`` ...).

The system
----------
A linear-motor positioning stage: a 5 kg carriage driven by a motor with force constant 20 N/A,
position measured by an encoder in micrometres, current command in A. The rigid body is a double
integrator; two flexible modes sit above the intended crossover (about 150 Hz):

* a collocated mode near 700 Hz (carriage against the motor coil mount: an anti-resonance below
  the resonance, phase goes up), damping about 2 %;
* a non-collocated mode near 2.3 kHz (encoder head bracket: a resonance with 180 degrees of phase
  loss), damping about 1 %.

The four units differ in mode frequencies (up to about +-8 %), damping (+-30 %) and motor constant
(+-5 %). Continuous model per unit, in micrometres per ampere::

    G(s) = g * (1/s^2 + r1/(s^2 + 2 z1 w1 s + w1^2) + r2/(s^2 + 2 z2 w2 s + w2^2))

with g = 1e6 * kf / m. It is discretised with a zero-order hold at Ts = 100 us (10 kHz) and one
sample of computation delay is added (the current is applied one sample after the encoder is read),
so the discrete plant has a double pole at z = 1 (``poles_at_one = 2`` in the spec).

The measurement grid is linear, as from an FFT-based measurement: 5000 frequencies at 1 Hz spacing,
from 1 Hz to the Nyquist frequency, 5 kHz. Each point carries 0.3 % complex multiplicative noise plus a small additive noise floor
(seeded, so the files are reproducible).

Run ``python examples/flexible_stage/make_data.py`` to rewrite the CSV files next to this script.
The functions here are also used by ``tests/test_example_measured.py`` to rebuild the models.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal

TS = 1e-4  # s
N_FREQ = 5000  # 1 Hz resolution up to Nyquist
DELAY_SAMPLES = 1
SEED = 20240611
HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Unit:
    """Physical parameters of one stage unit."""

    name: str
    kf: float  # N/A, motor force constant
    f1_hz: float  # collocated mode
    z1: float
    f2_hz: float  # non-collocated mode
    z2: float
    mass_kg: float = 5.0
    r1: float = 0.35  # modal residues relative to the rigid body
    r2: float = -0.25


UNITS = (
    Unit("unit1", kf=20.0, f1_hz=700.0, z1=0.020, f2_hz=2300.0, z2=0.010),
    Unit("unit2", kf=21.0, f1_hz=650.0, z1=0.015, f2_hz=2150.0, z2=0.008),
    Unit("unit3", kf=19.0, f1_hz=755.0, z1=0.026, f2_hz=2480.0, z2=0.013),
    Unit("unit4", kf=20.5, f1_hz=680.0, z1=0.018, f2_hz=2400.0, z2=0.007),
)


def continuous_ss(u: Unit) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Modal state-space model (A, B, C, D) of ``u``: current (A) -> position (um)."""
    g = 1e6 * u.kf / u.mass_kg
    blocks = [(np.array([[0.0, 1.0], [0.0, 0.0]]), 1.0)]
    for f, z, r in ((u.f1_hz, u.z1, u.r1), (u.f2_hz, u.z2, u.r2)):
        w = 2 * np.pi * f
        blocks.append((np.array([[0.0, 1.0], [-w * w, -2 * z * w]]), r))
    A = np.zeros((6, 6))
    B = np.zeros((6, 1))
    C = np.zeros((1, 6))
    for i, (Ai, r) in enumerate(blocks):
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = Ai
        B[2 * i + 1, 0] = 1.0
        C[0, 2 * i] = g * r
    return A, B, C, np.zeros((1, 1))


def discrete_ss(u: Unit, Ts: float = TS) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ZOH discretisation of :func:`continuous_ss` followed by ``DELAY_SAMPLES`` samples of delay."""
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete(continuous_ss(u), Ts, method="zoh")
    n = Ad.shape[0]
    for _ in range(DELAY_SAMPLES):
        # the delayed input becomes a state: x+ = A x + B d, d+ = u
        Ad = np.block([[Ad, Bd], [np.zeros((1, n)), np.zeros((1, 1))]])
        Bd = np.vstack([np.zeros((n, 1)), np.ones((1, 1))])
        Cd = np.hstack([Cd, Dd])
        Dd = np.zeros((1, 1))
        n += 1
    return Ad, Bd, Cd, Dd


def frequency_response(u: Unit, freq_hz: np.ndarray, Ts: float = TS) -> np.ndarray:
    """Discrete plant response at ``freq_hz`` (Hz), shape (N,), in um/A."""
    A, B, C, D = discrete_ss(u, Ts)
    z = np.exp(2j * np.pi * np.asarray(freq_hz, dtype=float).ravel() * Ts)
    eye = np.eye(A.shape[0])
    out = np.empty(z.size, dtype=complex)
    for k in range(0, z.size, 50_000):  # one batched solve per block: the same LAPACK solve of each point
        zk = z[k:k + 50_000]
        X = np.linalg.solve(zk[:, None, None] * eye - A, np.broadcast_to(B, (zk.size, *B.shape)))
        out[k:k + zk.size] = (C @ X)[:, 0, 0] + D[0, 0]
    return out


def measurement_grid(Ts: float = TS) -> np.ndarray:
    """The measured frequencies in Hz: equally spaced, the last one exactly at Nyquist."""
    return 0.5 / Ts * np.arange(1, N_FREQ + 1) / N_FREQ


def measure(u: Unit, rng: np.random.Generator, Ts: float = TS) -> tuple[np.ndarray, np.ndarray]:
    """(freq_hz, noisy response) of one unit."""
    f = measurement_grid(Ts)
    G = frequency_response(u, f, Ts)
    mult = 1 + 0.003 * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    floor = 1e-4 * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    return f, G * mult + floor


def main() -> None:
    rng = np.random.default_rng(SEED)
    for u in UNITS:
        f, G = measure(u, rng)
        lines = [
            f"# flexible positioning stage {u.name}: current (A) -> position (um), Ts = {TS} s",
            f"# kf = {u.kf} N/A, modes {u.f1_hz} Hz (zeta {u.z1}), {u.f2_hz} Hz (zeta {u.z2}); "
            f"generated by make_data.py (seed {SEED})",
            "freq_hz,motor_re,motor_im",
        ]
        lines += [f"{fk:.10g},{g.real:.7e},{g.imag:.7e}" for fk, g in zip(f, G)]
        (HERE / f"{u.name}.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
        print(f"wrote {HERE / (u.name + '.csv')} ({f.size} frequencies)")


if __name__ == "__main__":
    main()
