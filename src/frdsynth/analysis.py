"""Closed-loop maps, loop margins and H2 predictions from an FRD and a controller.

Generic (no benchmark knowledge). Sign convention: e = r - y, u_j = K_j e, y = sum_j G_j u_j + d, so
L = sum_j G_j K_j, S = 1/(1 + L) (d -> e), T = L/(1 + L), U_j = K_j S (d -> u_j), Y_j = G_j K_j S
(d -> actuator j's output).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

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


def _json_float(x: float) -> float | None:
    """``x`` as a Python float, or None when it is inf or NaN (strict JSON has neither)."""
    return float(x) if np.isfinite(x) else None


@dataclass(frozen=True)
class Crossing:
    """One crossing of the open loop: where (``freq_hz``, Hz) and the margin read there.

    At a phase crossing (angle L = -180 deg mod 360) ``margin`` is the gain margin -20 log10 |L| in dB;
    at a gain crossing (|L| = 1) it is the phase margin 180 deg + angle L wrapped to (-180, 180] deg.
    """

    freq_hz: float
    margin: float

    def as_dict(self) -> dict:
        """``{"freq_hz": float, "margin": float}``, each None when inf or NaN."""
        return {"freq_hz": _json_float(self.freq_hz), "margin": _json_float(self.margin)}


@dataclass(frozen=True)
class Margins:
    """Loop margins of one plant, in the convention of python-control's ``stability_margins`` (close to
    MATLAB's ``margin``; the crossing lists as ``allmargin``), the balanced disk margin and the
    sensitivity peak.

    The crossings are located on the grid by linear interpolation of 20 log10 |L| and of the unwrapped
    phase between neighbouring grid points; their frequency is interpolated geometrically (linearly in
    log f, exact where |L| and angle L follow a power law). Margins are stability margins only when the
    nominal closed loop is stable; they are reported regardless.

    Attributes
    ----------
    crossover_hz : float
        Lowest frequency (Hz) where |L| falls through 1; NaN when it never does on the grid.
    gain_margin_db : float
        The gain margin of the phase crossing closest to 0 dB: python-control's rule for its
        "minimum stability margins", ``gmidx = np.where(np.abs(np.log(GM)) == np.min(np.abs(np.log(GM))))``
        over all phase crossings, GM = 1/|L| (the first, i.e. lowest-frequency, on a tie). It is
        negative (a gain reduction margin) when that crossing has |L| > 1, as below the crossover of
        a conditionally stable loop. inf when the phase never crosses -180 deg mod 360 on the grid.
    gain_margin_hz : float
        Frequency (Hz) of that phase crossing; NaN when there is none.
    phase_margin_deg : float
        The phase margin of smallest magnitude over all gain crossings (up and down), in deg in
        (-180, 180] (python-control wraps to [-180, 180): they differ only where L = +1); inf when
        |L| never crosses 1 on the grid (as python-control).
    phase_margin_hz : float
        Frequency (Hz) of that gain crossing; NaN when there is none.
    phase_crossings : tuple of Crossing
        Every phase crossing in increasing frequency, ``margin`` = gain margin in dB.
    gain_crossings : tuple of Crossing
        Every gain crossing in increasing frequency, ``margin`` = phase margin in deg.
    disk_margin : float
        Balanced (skew sigma = 0) disk margin alpha = 1 / max |S - 1/2| = 1 / max |(S - T)/2| on the
        grid (Seiler, Packard and Gahinet, "An introduction to disk margins", IEEE Control Systems
        Magazine 2020; python-control's ``disk_margins(L, omega, skew=0)``): the loop tolerates any
        simultaneous gain and phase change f = (1 + delta alpha/2) / (1 - delta alpha/2), |delta| < 1.
    disk_margin_hz : float
        Frequency (Hz) of the grid point where alpha is attained.
    disk_gain_margin_db : float
        The gain variation the disk allows, 20 log10 ((2 + alpha) / (2 - alpha)) dB (+- in dB); inf
        when alpha >= 2.
    disk_phase_margin_deg : float
        The phase variation the disk allows, 2 arctan(alpha / 2) in deg (+-).
    peak_sensitivity_db : float
        max |S| on the grid, in dB.
    peak_sensitivity_hz : float
        Where that peak lies (Hz).
    modulus_margin : float
        1 / max |S| = the smallest distance of L from -1 on the grid (python-control's ``sm``).
    """

    crossover_hz: float
    gain_margin_db: float
    gain_margin_hz: float
    phase_margin_deg: float
    phase_margin_hz: float
    phase_crossings: tuple[Crossing, ...]
    gain_crossings: tuple[Crossing, ...]
    disk_margin: float
    disk_margin_hz: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    peak_sensitivity_db: float
    peak_sensitivity_hz: float
    modulus_margin: float

    def as_dict(self) -> dict:
        """The fields by name, JSON-ready: floats (None for inf and NaN) and, for ``phase_crossings``
        and ``gain_crossings``, lists of :meth:`Crossing.as_dict`."""
        out = {}
        for field in fields(self):
            value = getattr(self, field.name)
            if isinstance(value, tuple):
                out[field.name] = [c.as_dict() for c in value]
            else:
                out[field.name] = _json_float(value)
        return out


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


def _geometric(f: np.ndarray, i: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The frequency a fraction ``t`` of the way from ``f[i]`` to ``f[i + 1]`` in log f."""
    return f[i] * (f[i + 1] / f[i]) ** t


def _smallest(crossings: list[Crossing]) -> tuple[float, float]:
    """(margin, freq_hz) of the lowest-frequency crossing of smallest |margin|; (inf, NaN) when none."""
    if not crossings:
        return np.inf, np.nan
    c = min(crossings, key=lambda c: abs(c.margin))
    return c.margin, c.freq_hz


def loop_margins(L: np.ndarray, omega: np.ndarray) -> Margins:
    """Gain, phase and disk margins of one open loop; see :class:`Margins` for the conventions.

    Parameters
    ----------
    L : (N,) complex
        Open-loop response on ``omega``, finite and nonzero.
    omega : (N,) float
        Frequencies in rad/s, positive and strictly increasing. Only crossings between grid points
        are found: a grid that misses a resonance misses its crossings.

    Returns
    -------
    Margins

    Raises
    ------
    ValidationError
        When ``L`` and ``omega`` differ in shape or ``L`` has a zero or non-finite sample.
    """
    L = np.asarray(L)
    f = np.asarray(omega, dtype=float) / (2 * np.pi)
    if L.shape != f.shape or L.ndim != 1:
        raise ValidationError(f"L has shape {L.shape}, omega {f.shape}: expected two equal (N,) arrays")
    if not np.all(np.isfinite(L) & (L != 0)):
        raise ValidationError("L must be finite and nonzero at every frequency")
    mag_db = 20 * np.log10(np.abs(L))
    phase = np.unwrap(np.angle(L))

    # gain crossings: 20 log10 |L| changes sign
    above = mag_db >= 0
    i = np.flatnonzero(above[:-1] != above[1:])
    t = mag_db[i] / (mag_db[i] - mag_db[i + 1])
    pm = 180.0 + np.degrees(phase[i] + t * (phase[i + 1] - phase[i]))
    pm -= 360.0 * np.ceil((pm - 180.0) / 360.0)
    fg = _geometric(f, i, t)
    gain_crossings = [Crossing(float(a), float(b)) for a, b in zip(fg, pm)]
    down = ~above[i + 1]
    crossover_hz = float(fg[down][0]) if down.any() else np.nan

    # phase crossings: q = (phase + pi) / (2 pi) passes an integer; the unwrapped phase moves by at most
    # pi per step, so at most one integer lies between neighbours
    q = (phase + np.pi) / (2 * np.pi)
    level = np.floor(q)
    i = np.flatnonzero(level[:-1] != level[1:])
    top = np.maximum(level[i], level[i + 1])
    t = (q[i] - top) / (q[i] - q[i + 1])
    gm = -(mag_db[i] + t * (mag_db[i + 1] - mag_db[i]))
    phase_crossings = [Crossing(float(a), float(b)) for a, b in zip(_geometric(f, i, t), gm)]

    gain_margin_db, gain_margin_hz = _smallest(phase_crossings)
    phase_margin_deg, phase_margin_hz = _smallest(gain_crossings)

    S = 1.0 / (1.0 + L)
    k = int(np.argmax(np.abs(S)))
    j = int(np.argmax(np.abs(S - 0.5)))
    alpha = 1.0 / abs(S[j] - 0.5)
    disk_gm = 20 * np.log10((2 + alpha) / (2 - alpha)) if alpha < 2 else np.inf
    return Margins(
        crossover_hz=crossover_hz,
        gain_margin_db=float(gain_margin_db),
        gain_margin_hz=float(gain_margin_hz),
        phase_margin_deg=float(phase_margin_deg),
        phase_margin_hz=float(phase_margin_hz),
        phase_crossings=tuple(phase_crossings),
        gain_crossings=tuple(gain_crossings),
        disk_margin=float(alpha),
        disk_margin_hz=float(f[j]),
        disk_gain_margin_db=float(disk_gm),
        disk_phase_margin_deg=float(np.degrees(2 * np.arctan(alpha / 2))),
        peak_sensitivity_db=float(20 * np.log10(abs(S[k]))),
        peak_sensitivity_hz=float(f[k]),
        modulus_margin=float(1.0 / abs(S[k])),
    )


def margins(cl: ClosedLoop) -> list[Margins]:
    """:func:`loop_margins` of every plant of ``cl``."""
    return [loop_margins(cl.L[i], cl.omega) for i in range(cl.L.shape[0])]


def trapezoid_weights(omega: np.ndarray) -> np.ndarray:
    """w with sum_k w_k f(omega_k) = trapezoid rule of f over the grid (rad/s)."""
    d = np.diff(omega)
    w = np.zeros(omega.size)
    w[1:] += d / 2
    w[:-1] += d / 2
    return w


def h2_norm_sq(H, omega, Ts: float) -> np.ndarray:
    """||H||_2^2 = (Ts/pi) * trapz(|H|^2, omega) over the grid in (0, pi/Ts] (METHOD section 5).

    ``H`` (..., N) complex or magnitude; ``omega`` (N,) rad/s. Returns shape ``H.shape[:-1]``.
    The result is the variance of the output when H is driven by unit-variance white noise at Ts.
    """
    omega = np.asarray(omega, dtype=float)
    H = np.asarray(H)
    if H.shape[-1] != omega.size:
        raise ValidationError(f"H has {H.shape[-1]} frequencies, omega {omega.size}")
    return Ts / np.pi * (np.abs(H) ** 2 @ trapezoid_weights(omega))


def amplitude_spectral_density(x, dt: float, *, nperseg: int = 2**14) -> tuple[np.ndarray, np.ndarray]:
    """Welch estimate of the one-sided amplitude spectral density of ``x`` (units/sqrt(Hz)).

    Returns (freq_hz (M,), asd (M,)); ``dt`` is the sampling time in s.
    """
    from scipy import signal

    x = np.asarray(x, dtype=float)
    f, pxx = signal.welch(x, fs=1.0 / dt, nperseg=min(int(nperseg), x.size))
    return f, np.sqrt(pxx)
