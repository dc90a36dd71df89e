"""Plants, loops and records the identification tests generate (python-control models, seeded noise).

Every true response is the discrete model evaluated on the unit circle; every simulation filters the
signals through the model's own polynomials (loops built by python-control's ``feedback``), so the tests
check the estimators against the models, not against a second implementation of their formulas.
"""

from __future__ import annotations

import control
import numpy as np
from scipy import signal

from frdsynth.identify import Record

TS = 0.01  # s
SEEDS = (0, 1, 2, 3, 4)
WITHIN = 3.0  # the estimate lies within 3 std of the true response ...
SHARE = 0.9  # ... on at least 90 % of the points, for every seed


def plant(*, damping: float = 0.3, f0_hz: float = 8.0, gain: float = 1.0, delay: int = 1) -> control.TransferFunction:
    """A second-order low-pass (``f0_hz``, ``damping``) with a zero-order hold at TS and ``delay`` samples."""
    w0 = 2 * np.pi * f0_hz
    G = control.sample_system(control.tf([gain * w0**2], [1.0, 2 * damping * w0, w0**2]), TS, "zoh")
    return G * control.tf([1.0], [1.0] + [0.0] * delay, TS)


def pi_controller(kp: float = 0.4, ki_hz: float = 1.0) -> control.TransferFunction:
    """K(z) = kp (1 + 2 pi ki_hz TS / (1 - z^-1)): an integrator, so |K| is large at low frequencies."""
    return control.tf([kp * (1 + 2 * np.pi * ki_hz * TS), -kp], [1.0, -1.0], TS)


def response(sys: control.TransferFunction, freq_hz) -> np.ndarray:
    """The model's response at ``freq_hz`` (Hz)."""
    return np.asarray(sys(np.exp(2j * np.pi * np.asarray(freq_hz) * TS))).reshape(-1)


def simulate(sys: control.TransferFunction, u: np.ndarray) -> np.ndarray:
    """The response of ``sys`` to ``u`` from rest (its polynomials in z, as powers of z^-1)."""
    num, den = (np.atleast_1d(np.squeeze(p)) for p in control.tfdata(sys))
    return signal.lfilter(np.concatenate([np.zeros(den.size - num.size), num]), den, u)


def open_loop(G, u, noise_rms: float, rng, *, name: str = "p") -> Record:
    """A record of u and y = G u + white noise."""
    y = simulate(G, u) + noise_rms * rng.standard_normal(u.size)
    return Record("sim", name, TS, u[:, None], ("u",), y)


def closed_loop(G, K, r, noise_rms: float, rng, *, reference: bool = True) -> Record:
    """A record of the loop u = r - K y_m, y_m = G u + v (v white, ``noise_rms``): u and the measured
    y_m, and r when ``reference``."""
    v = noise_rms * rng.standard_normal(r.size)
    S = control.feedback(control.tf([1.0], [1.0], TS), G * K)
    u = simulate(S, r) - simulate(K * S, v)
    y = simulate(G * S, r) + simulate(S, v)
    if reference:
        return Record("loop", "p", TS, u[:, None], ("u",), y, r=r, reference_name="r")
    return Record("loop", "p", TS, u[:, None], ("u",), y, unused_reference="r")


def z_scores(frd, G) -> np.ndarray:
    """|estimate - truth| / std at every point of a one-plant, one-channel FRD."""
    return np.abs(frd.response[0, 0] - response(G, frd.freq_hz)) / frd.std[0, 0]
