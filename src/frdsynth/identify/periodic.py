"""Frequency responses from periodic excitation (PRBS, multisine): period detection, the DFT of every
whole period, and the estimate averaged over periods with its standard deviation from their spread.

With M whole periods of N samples after the transient ones, U_m, Y_m and X_m are the DFTs of period m
of the input, the output and the excitation on the bins k = 1 ... floor(N/2) (f_k = k / (N Ts) Hz; DC
dropped, at most Nyquist); the excitation is the reference r in a closed loop, and in open loop the
input's periodic part, the mean of U_m over the record's periods. The estimate is

    G = sum_m Y_m conj(X_m) / sum_m U_m conj(X_m),

which is mean(Y)/mean(U) whenever X repeats exactly (always in open loop; in a closed loop r does), the
ratio of the parts of y and u that are locked to the excitation: noise on a measured input, or fed back
through the controller, is in U_m and Y_m alike and averages out of both, where a ratio of Y_m to U_m
(or their cross-spectrum over |U_m|^2) would keep it. (Records pooled by ``--merge`` keep their own X,
so that experiments whose excitations differ in phase still add up.) Its standard deviation is that of
the mean of the per-period estimates G_m, std(G_m)/sqrt(M) with the sample std (M - 1 degrees of
freedom), computed from the residuals E_m = Y_m - G U_m:

    std^2 = [sum_m |E_m|^2 / (M - 1)] sum_m |X_m|^2 / |sum_m U_m conj(X_m)|^2

(the same as std(G_m)^2/M when U repeats exactly; it never divides by a noisy U_m). It assumes the
noise is stationary and independent between periods, the transient gone after the dropped periods,
and the excitation exactly periodic. The excited bins are those where the excitation's power is at
least 10^-6 (-60 dB) of its largest: every bin of a PRBS, the chosen lines of a multisine (the others
hold only noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError

PERIOD_MISMATCH = 0.01  # a signal repeats when what changes from period to period is below 1 % of its power
DECORRELATED = 0.5  # before its period, a signal must change by half its power (else it is merely smooth)
EXCITED_POWER = 1e-6  # an excited bin has at least this fraction of the excitation's largest power


def mismatch(x: np.ndarray) -> np.ndarray:
    """d(L) for the lags L = 0 ... n - 1 of the signal ``x`` (n,), mean removed: the energy of
    x[t + L] - x[t] relative to that of x[t] and x[t + L], over t = 0 ... n - L - 1. 0 for a lag at
    which ``x`` repeats exactly, about 1 for a random signal. Computed with FFTs (O(n log n))."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = x.size
    size = 1 << (2 * n - 1).bit_length()
    spec = np.fft.rfft(x, size)
    corr = np.fft.irfft(spec * np.conj(spec), size)[:n]  # sum_t x[t] x[t+L]
    energy = np.concatenate([[0.0], np.cumsum(x * x)])
    head = energy[n - np.arange(n)]  # sum of x[t]^2, t < n - L
    tail = energy[n] - energy[np.arange(n)]  # sum of x[t]^2, t >= L
    total = head + tail
    with np.errstate(invalid="ignore", divide="ignore"):
        d = (total - 2 * corr) / total
    return np.where(total > 0, np.maximum(d, 0.0), np.inf)


def find_period(x: np.ndarray) -> int | None:
    """The period of ``x`` in samples, or None when it has none that repeats at least twice.

    The period is the first lag L >= 2 at which the mismatch d(L) (:func:`mismatch`) is at most
    :data:`PERIOD_MISMATCH` after it has exceeded :data:`DECORRELATED` at a shorter lag: a smooth
    signal (oversampled noise or chirp) also changes little over a few samples, but, unlike a periodic
    one, it never comes back.
    """
    d = mismatch(x)
    n = d.size
    lags = np.arange(n)
    apart = np.maximum.accumulate(np.where(lags >= 1, d, 0.0)) > DECORRELATED
    ok = (lags >= 2) & (lags <= n // 2) & (d <= PERIOD_MISMATCH) & np.concatenate([[False], apart[:-1]])
    return int(np.argmax(ok)) if ok.any() else None


@dataclass(frozen=True)
class PeriodSpectra:
    """The DFTs of the whole periods of one record after the dropped ones, on bins 1 ... floor(N/2).

    Parameters
    ----------
    period : int
        N, samples.
    dropped : int
        Transient periods dropped at the start.
    U, Y, X : (M, floor(N/2)) complex
        Input, output and excitation (r, or in open loop the mean of U over the periods) per period.
    """

    period: int
    dropped: int
    U: np.ndarray
    Y: np.ndarray
    X: np.ndarray

    @property
    def periods(self) -> int:
        return self.U.shape[0]


def period_spectra(u, y, x, *, period: int, drop: int, src: str) -> PeriodSpectra:
    """Cut the record into whole periods, drop the first ``drop``, transform the rest; ``x`` is the
    excitation (the reference r), or None for the periodic part of ``u`` (open loop).

    Raises
    ------
    ValidationError
        Fewer than 2 periods left: the std rests on the spread between periods (``src`` names the file).
    """
    n = np.size(y)
    whole = n // period
    used = whole - drop
    if used < 2:
        raise ValidationError(
            f"{src}: {whole} whole period(s) of {period} samples in {n} samples, {max(used, 0)} left after dropping "
            f"{drop} for the transient; the std needs at least 2 (the period-to-period spread): record more periods"
            + (" or lower --drop-periods" if drop and whole >= 2 else ""))
    k = period // 2
    start, stop = drop * period, whole * period

    def dft(s):
        return np.fft.rfft(np.asarray(s, dtype=float)[start:stop].reshape(used, period), axis=1)[:, 1:k + 1]
    U = dft(u)
    X = np.broadcast_to(U.mean(axis=0), U.shape) if x is None else dft(x)
    return PeriodSpectra(period, drop, U, dft(y), X)


@dataclass(frozen=True)
class PeriodicEstimate:
    """The estimate on the excited bins of N-sample periods, pooled over one or more records.

    Parameters
    ----------
    period : int
        N, samples.
    periods : int
        M, the periods averaged (the std has M - 1 degrees of freedom).
    bins : (K,) int
        The excited bins k (frequency k / (N Ts)).
    G, std : (K,) complex, float
        The response and its standard deviation at those bins.
    power : (floor(N/2),) float
        The excitation's mean power |X_m|^2 on every bin, for the report.
    excited : (floor(N/2),) bool
        Which bins are excited (those in ``bins``).
    """

    period: int
    periods: int
    bins: np.ndarray
    G: np.ndarray
    std: np.ndarray
    power: np.ndarray
    excited: np.ndarray


def periodic_estimate(spectra: list[PeriodSpectra]) -> PeriodicEstimate:
    """Pool the periods of the records (the same N) into one estimate (formulas in the module docstring)."""
    U = np.concatenate([s.U for s in spectra])
    Y = np.concatenate([s.Y for s in spectra])
    X = np.concatenate([s.X for s in spectra])
    M = U.shape[0]
    power = np.mean(np.abs(X) ** 2, axis=0)
    den = np.sum(U * np.conj(X), axis=0)
    excited = (power >= EXCITED_POWER * power.max()) & (np.abs(den) > 0) if power.max() > 0 else \
        np.zeros(power.size, bool)
    with np.errstate(all="ignore"):
        G = np.sum(Y * np.conj(X), axis=0) / np.where(excited, den, 1.0)
        E = Y - G[None, :] * U
        std = np.sqrt((np.sum(np.abs(E) ** 2, axis=0) / (M - 1)) * np.sum(np.abs(X) ** 2, axis=0)) \
            / np.abs(np.where(excited, den, 1.0))
    excited &= np.isfinite(G) & np.isfinite(std)  # signals of extreme scale under- or overflow
    return PeriodicEstimate(spectra[0].period, M, np.flatnonzero(excited) + 1, G[excited], std[excited], power,
                            excited)
