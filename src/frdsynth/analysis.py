"""Closed-loop maps, loop margins and H2 predictions from an FRD and a controller.

Generic (no benchmark knowledge). Sign convention: e = r - y, u_j = K_j e, y = sum_j G_j u_j + d, so
L = sum_j G_j K_j, S = 1/(1 + L) (d -> e), T = L/(1 + L), U_j = K_j S (d -> u_j), Y_j = G_j K_j S
(d -> actuator j's output).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .controller import Controller
from .errors import ValidationError
from .frd import FRD


@dataclass(frozen=True)
class ClosedLoop:
    """Closed-loop frequency responses on ``omega`` (rad/s).

    ``L``, ``S``, ``T``: (plants, N); ``U``, ``Y``: (plants, channels, N) (controller outputs and
    actuator outputs per unit output disturbance, up to sign).
    """

    omega: np.ndarray
    Ts: float
    L: np.ndarray
    S: np.ndarray
    T: np.ndarray
    U: np.ndarray
    Y: np.ndarray
    plant_names: tuple[str, ...]
    channel_names: tuple[str, ...]

    @property
    def freq_hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)


@dataclass(frozen=True)
class Margins:
    """Loop properties of one plant.

    ``crossover_hz``: lowest frequency where |L| falls through 1 (NaN if none); ``phase_margin_deg``:
    180 + angle L there; ``gain_margin_db``: -20 log10 |L| at the lowest phase crossing (angle L = -180
    mod 360) above the crossover (inf if none on the grid); ``peak_sensitivity_db`` and
    ``peak_sensitivity_hz``: max |S| on the grid and where.
    """

    crossover_hz: float
    phase_margin_deg: float
    gain_margin_db: float
    peak_sensitivity_db: float
    peak_sensitivity_hz: float


def closed_loop(frd: FRD, controller: Controller, *, channels=None) -> ClosedLoop:
    """S, T, U_j, Y_j of each plant of ``frd`` with ``controller``.

    ``channels``: which FRD channels are actuated (names); others are treated as failed (G_j = 0).
    The controller's channels are matched to the FRD's by name when both share names, else by order.
    """
    if abs(controller.Ts - frd.Ts) > 1e-9 * frd.Ts:
        raise ValidationError(f"controller Ts {controller.Ts:g} s differs from the data's {frd.Ts:g} s")
    if controller.n_channels != frd.n_channels:
        raise ValidationError(
            f"controller has {controller.n_channels} channels, the data {frd.n_channels}"
        )
    K = controller.freq_response(frd.omega)
    if set(controller.channel_names) == set(frd.channel_names):
        K = K[[controller.channel_names.index(c) for c in frd.channel_names]]
    G = frd.response.copy()
    if channels is not None:
        keep = {frd.channel_index(c) for c in channels}
        for j in range(frd.n_channels):
            if j not in keep:
                G[:, j] = 0
    GK = G * K[None]
    L = GK.sum(axis=1)
    S = 1.0 / (1.0 + L)
    return ClosedLoop(frd.omega, frd.Ts, L, S, L * S, K[None] * S[:, None], GK * S[:, None],
                      frd.plant_names, frd.channel_names)


def _interp_crossing(x0, x1, f0, f1):
    """Linear interpolation of the zero of f between (x0, f0) and (x1, f1)."""
    t = f0 / (f0 - f1)
    return x0 + t * (x1 - x0), t


def loop_margins(L: np.ndarray, omega: np.ndarray) -> Margins:
    """Margins of one open loop ``L`` (N,) on ``omega`` (rad/s); see :class:`Margins`."""
    L = np.asarray(L)
    f = np.asarray(omega, dtype=float) / (2 * np.pi)
    mag_db = 20 * np.log10(np.abs(L))
    phase = np.unwrap(np.angle(L))
    down = np.nonzero((mag_db[:-1] >= 0) & (mag_db[1:] < 0))[0]
    if down.size:
        i = down[0]
        fc, t = _interp_crossing(f[i], f[i + 1], mag_db[i], mag_db[i + 1])
        ph = phase[i] + t * (phase[i + 1] - phase[i])
        pm = (np.degrees(ph) + 180.0 + 180.0) % 360.0 - 180.0
        start = i
    else:
        fc, pm, start = np.nan, np.nan, 0
    # phase crossings: (phase + pi) / (2 pi) passes an integer
    q = (phase + np.pi) / (2 * np.pi)
    gm = np.inf
    for i in range(start, f.size - 1):
        if np.floor(q[i]) != np.floor(q[i + 1]):
            level = np.floor(max(q[i], q[i + 1]))
            _, t = _interp_crossing(f[i], f[i + 1], q[i] - level, q[i + 1] - level)
            gm = -(mag_db[i] + t * (mag_db[i + 1] - mag_db[i]))
            break
    S = np.abs(1.0 / (1.0 + L))
    k = int(np.argmax(S))
    return Margins(float(fc), float(pm), float(gm), float(20 * np.log10(S[k])), float(f[k]))


def margins(cl: ClosedLoop) -> list[Margins]:
    """:func:`loop_margins` of every plant of ``cl``."""
    return [loop_margins(cl.L[i], cl.omega) for i in range(cl.L.shape[0])]


def h2_norm_sq(H, omega, Ts: float) -> np.ndarray:
    """||H||_2^2 = (Ts/pi) * trapz(|H|^2, omega) over the grid in (0, pi/Ts] (METHOD section 5).

    ``H`` (..., N) complex or magnitude; ``omega`` (N,) rad/s. Returns shape ``H.shape[:-1]``.
    The result is the variance of the output when H is driven by unit-variance white noise at Ts.
    """
    omega = np.asarray(omega, dtype=float)
    H = np.asarray(H)
    if H.shape[-1] != omega.size:
        raise ValidationError(f"H has {H.shape[-1]} frequencies, omega {omega.size}")
    return Ts / np.pi * np.trapezoid(np.abs(H) ** 2, omega, axis=-1)


def amplitude_spectral_density(x, dt: float, *, nperseg: int = 2**14) -> tuple[np.ndarray, np.ndarray]:
    """Welch estimate of the one-sided amplitude spectral density of ``x`` (units/sqrt(Hz)).

    Returns (freq_hz (M,), asd (M,)); ``dt`` is the sampling time in s.
    """
    from scipy import signal

    x = np.asarray(x, dtype=float)
    f, pxx = signal.welch(x, fs=1.0 / dt, nperseg=min(int(nperseg), x.size))
    return f, np.sqrt(pxx)
