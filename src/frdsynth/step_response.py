"""The closed-loop step response estimated from an FRD measured on the bins of one period, with its
uncertainty.

A periodic excitation of N samples (a PRBS of period N, a multisine) measures the plants on the bins
f_k = k / (N Ts), k = 1 ... floor(N/2) (``frdsynth identify`` writes exactly these). There the closed loop
T = L / (1 + L) (reference -> output, :mod:`frdsynth.analysis`) is the DFT of the periodic impulse
response h_p[n] = sum_m h[n + m N], so the inverse DFT gives h_p, and its cumulative sum over one period
the step response. T at DC, which no FRD holds, is 1 when the loop has an integrator (a pole at z = 1 in
the plant or the controller), else extrapolated from the lowest bins (Re T is even in omega: a + c omega^2
fitted to the lowest :data:`DC_FIT_BINS`).

The estimate is the step response when the closed loop settles within one period: the part of h beyond N
samples is folded into the period (aliasing), and the estimate ends at T(DC) whatever the loop does
later. A loop that has not settled shows it in the last part of the period, where a settled estimate is
flat and a folded slow tail makes it creep (:attr:`StepResponse.tail_change`).

Uncertainty: the FRD's ``std`` is that of the complex value (E|G_hat - G|^2 = std^2), so the response of
each plant is drawn ``draws`` times as G_hat + std (a + j b) / sqrt(2), a and b standard normal at every
point and channel (independent, as the estimates of different bins are), and the band holds the given
percentiles of the step responses of the draws at every sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ValidationError
from .formatting import hz

DC_FIT_BINS = 3  # lowest bins that extrapolate Re T to DC in a loop without an integrator
GRID_RTOL = 1e-6  # relative tolerance of f_k * N * Ts = k (the grid is computed, not measured)
TAIL = 0.25  # the last part of the period over which a settled estimate is flat


@dataclass(frozen=True)
class StepResponse:
    """Closed-loop step responses (reference -> output) over one period of ``period`` samples.

    Attributes
    ----------
    t : (N,) float
        Time in s, n Ts for n = 0 ... N - 1 (the step is applied at t = 0).
    step : (plants, N) float
        The estimate from the measured responses.
    band : (2, plants, N) float or None
        The ``percentiles`` (lower, upper) of the step responses of the draws; None without a std.
    percentiles : (float, float)
        Percentiles of ``band``, e.g. (5, 95).
    draws : int
        Draws of the plants within their std per plant (0 without a std).
    period : int
        N, the samples of one period: the frequencies are the bins k / (N Ts).
    dc : (plants,) float
        T at DC used for the estimate.
    integrator : bool
        True: T(DC) = 1 (an integrator in the loop); False: extrapolated from the lowest bins.
    """

    t: np.ndarray
    step: np.ndarray
    band: np.ndarray | None
    percentiles: tuple[float, float]
    draws: int
    period: int
    dc: np.ndarray
    integrator: bool

    @property
    def peak(self) -> tuple[np.ndarray, np.ndarray]:
        """(value, time in s) of the largest value of each plant's estimate, (plants,) each."""
        k = np.argmax(self.step, axis=1)
        return self.step[np.arange(self.step.shape[0]), k], self.t[k]

    def settling_time(self, tolerance: float = 0.02) -> np.ndarray:
        """(plants,) the time (s) from which each estimate stays within ``tolerance`` x |T(DC)| of T(DC)."""
        outside = np.abs(self.step - self.dc[:, None]) > tolerance * np.abs(self.dc[:, None])
        last = np.where(outside.any(axis=1), self.step.shape[1] - 1 - np.argmax(outside[:, ::-1], axis=1), -1)
        return self.t[np.minimum(last + 1, self.t.size - 1)]

    @property
    def tail_change(self) -> np.ndarray:
        """(plants,) how much the estimate moves over the last quarter of the period: about 0 when the
        loop has settled, a creep when a part of the response slower than the period is folded into it."""
        k = int(round((1 - TAIL) * (self.period - 1)))
        return self.step[:, -1] - self.step[:, k]


def grid_period(omega: np.ndarray, Ts: float) -> int:
    """N when ``omega`` (rad/s) holds exactly the bins k / (N Ts), k = 1 ... floor(N/2), of a period of
    N samples at ``Ts`` (s); else a one-line :class:`ValidationError` saying why it is not such a grid."""
    f = np.asarray(omega, dtype=float) / (2 * np.pi)
    if f.ndim != 1 or f.size < 2:
        raise ValidationError("fewer than 2 frequencies: not the bins of a period")
    n = 1.0 / ((f[1] - f[0]) * Ts)
    N = int(round(n))
    if N < 4 or abs(n - N) > GRID_RTOL * n:
        raise ValidationError(f"the spacing of the first two frequencies, {hz(f[1] - f[0], 4)} Hz, is not 1/(N Ts) "
                              f"for a whole number N of samples (N = {n:.4g})")
    k = f * N * Ts
    bins = np.arange(1, f.size + 1)
    bad = np.abs(k - bins) > GRID_RTOL * bins
    if bad.any():
        i = int(np.argmax(bad))
        raise ValidationError(f"the frequencies are not the bins k/(N Ts) of a period of N = {N} samples from "
                              f"k = 1 on: {hz(f[i], 6)} Hz is bin {k[i]:.4g}, not {i + 1} (a log grid, a gap or "
                              "a grid that does not start at the first bin)")
    if f.size != N // 2:
        raise ValidationError(f"{f.size} bins of a period of N = {N} samples, which has {N // 2} up to Nyquist: "
                              "the bins above the last measured one are missing")
    return N


def _dc(T: np.ndarray, omega: np.ndarray, integrator: bool) -> np.ndarray:
    """T at DC for responses ``T`` (..., N): 1 with an integrator, else a of a + c omega^2 fitted to the
    real parts at the lowest bins."""
    if integrator:
        return np.ones(T.shape[:-1])
    w2 = omega[:DC_FIT_BINS] ** 2
    A = np.stack([np.ones_like(w2), w2], axis=1)
    coef = np.linalg.lstsq(A, T[..., :DC_FIT_BINS].real.reshape(-1, w2.size).T, rcond=None)[0]
    return coef[0].reshape(T.shape[:-1])


def _steps(T: np.ndarray, dc: np.ndarray, N: int) -> np.ndarray:
    """Step responses (..., N) from T (..., N//2) on the bins 1 ... N//2 and T(DC) ``dc`` (...)."""
    spectrum = np.concatenate([dc[..., None].astype(complex), T], axis=-1)
    return np.cumsum(np.fft.irfft(spectrum, n=N, axis=-1), axis=-1)


def _complementary(G: np.ndarray, K: np.ndarray) -> np.ndarray:
    """T = L / (1 + L), L = sum_j G_j K_j, for G (..., channels, N) and K (channels, N)."""
    L = np.sum(G * K, axis=-2)
    return L / (1.0 + L)


def step_response(omega, G, K, Ts: float, *, integrator: bool, std=None, draws: int = 200,
                  percentiles: tuple[float, float] = (5.0, 95.0), seed: int = 0) -> StepResponse:
    """The closed-loop step response (reference -> output) of every plant over one period (module docstring).

    Parameters
    ----------
    omega : (N/2,) float
        Frequencies in rad/s: the bins k / (N Ts), k = 1 ... floor(N/2) (:func:`grid_period`).
    G : (plants, channels, N/2) complex
        The plants' responses on ``omega``.
    K : (channels, N/2) complex
        The controller on ``omega``, channels in the order of ``G``'s.
    Ts : float
        Sampling time in s.
    integrator : bool
        Whether the loop has a pole at z = 1 (then T(DC) = 1).
    std : (plants, channels, N/2) float, optional
        Standard deviation of each complex value of ``G``; None: no band.
    draws : int
        Draws of each plant within its std for the band (at least 2).
    percentiles : (float, float)
        The band's lower and upper percentiles.
    seed : int
        Seed of the draws (the same report twice draws the same band).

    Returns
    -------
    StepResponse

    Raises
    ------
    ValidationError
        When ``omega`` is not such a grid, or the shapes do not match.
    """
    omega = np.asarray(omega, dtype=float)
    G, K = np.asarray(G, dtype=complex), np.asarray(K, dtype=complex)
    N = grid_period(omega, Ts)
    if G.ndim != 3 or G.shape[2] != omega.size or K.shape != G.shape[1:]:
        raise ValidationError(f"G has shape {G.shape}, K {K.shape}: expected (plants, channels, {omega.size}) and "
                              f"(channels, {omega.size})")
    if not 0 <= percentiles[0] < percentiles[1] <= 100:
        raise ValidationError(f"percentiles must be two increasing numbers in [0, 100] (got {percentiles})")
    T = _complementary(G, K)
    dc = _dc(T, omega, integrator)
    band = None
    n_draws = 0
    if std is not None:
        std = np.asarray(std, dtype=float)
        if std.shape != G.shape:
            raise ValidationError(f"std has shape {std.shape}, G {G.shape}")
        if int(draws) < 2:
            raise ValidationError(f"draws must be at least 2 for a band (got {draws})")
        n_draws = int(draws)
        rng = np.random.default_rng(seed)
        band = np.empty((2, G.shape[0], N))
        for i in range(G.shape[0]):  # one plant at a time: draws x channels x N/2 complex values
            noise = rng.standard_normal((n_draws, *G.shape[1:])) + 1j * rng.standard_normal((n_draws, *G.shape[1:]))
            Td = _complementary(G[i] + std[i] * noise / np.sqrt(2.0), K)
            band[:, i] = np.percentile(_steps(Td, _dc(Td, omega, integrator), N), percentiles, axis=0)
    return StepResponse(np.arange(N) * Ts, _steps(T, dc, N), band, (float(percentiles[0]), float(percentiles[1])),
                        n_draws, N, dc, bool(integrator))
