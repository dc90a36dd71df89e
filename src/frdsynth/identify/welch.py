"""Frequency responses from non-periodic excitation (noise, chirp): Welch-type averaged spectra.

Segments of L samples, periodic Hann window, 50 % overlap, each segment's mean removed; the spectra
are sums over the K segments of products of their DFTs on the bins k = 1 ... floor(L/2)
(f_k = k / (L Ts) Hz). With X the excitation (the reference r in a closed loop, the input u in open
loop):

    G = S_yx / S_ux                     (open loop: H1 = S_yu / S_uu; closed loop: S_yr / S_ur)
    S_ee = S_yy - 2 Re(conj(G) S_yu) + |G|^2 S_uu     (the residual e = y - G u; in open loop
                                                       S_yy (1 - gamma^2))
    gamma^2 = |S_yx|^2 / (|S_yx|^2 + S_ee S_xx)      (the ordinary coherence |S_yu|^2/(S_uu S_yy) in open
                                                       loop; the part of y explained through the
                                                       excitation in a closed loop)
    std = |G| sqrt(1 - gamma^2) / (|gamma| sqrt(n_d))  = sqrt(S_ee S_xx / n_d) / |S_ux|

Bendat & Piersol (*Random Data*, section 9.2) give sqrt(1 - gamma^2)/(|gamma| sqrt(2 n_d)) for the
relative std of |G| alone; the error of the complex value has as much again in phase, so the std of
the complex value (E|G - G_true|^2 = std^2, the FRD's convention) is sqrt(2) larger, as above. n_d is the
number of independent segments the average is worth, less the one degree of freedom the fit of G
takes: n_d = n_eff (K - 1)/K, with Welch's (1967) n_eff = K / (1 + 2 sum_j (1 - j/K) rho_j^2), rho_j the
window's overlap correlation at j segment steps (Hann at 50 %: rho_1 = 1/6, n_eff = 0.947 K for large
K): overlapped segments are not independent. Assumptions: noise stationary, Gaussian and uncorrelated
with the excitation, a random excitation (the rho^2 form), segments long against the plant's impulse
response (a lightly damped mode needs L well above 1/(zeta f_n Ts) samples, else leakage biases G where
the std does not show it), n_d well above 1 (gamma^2 is biased high by about (1 - gamma^2)^2/n_d). Bins
whose excitation power is below 10^-6 of the largest are not excited and left out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from .periodic import EXCITED_POWER

TARGET_SEGMENTS = 15  # the default segment length leaves at least this many segments (n_d about 13)
MIN_SEGMENTS = 4
MIN_SEGMENT = 16
_CHUNK = 64  # segments transformed at once


def default_segment(n_samples: int) -> int:
    """The largest power of two that cuts ``n_samples`` into at least :data:`TARGET_SEGMENTS` segments at
    50 % overlap (at least :data:`MIN_SEGMENT`)."""
    L = MIN_SEGMENT
    while segments(n_samples, 2 * L) >= TARGET_SEGMENTS:
        L *= 2
    return L


def segments(n_samples: int, segment: int) -> int:
    """The number of segments of ``segment`` samples at 50 % overlap in ``n_samples``."""
    return 0 if n_samples < segment else (n_samples - segment) // (segment // 2) + 1


def _window(segment: int) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(segment) / segment)  # periodic Hann


def equivalent_segments(count: int, segment: int) -> float:
    """Welch's n_eff for ``count`` Hann segments of ``segment`` samples at 50 % overlap (see the module
    docstring)."""
    w = _window(segment)
    step = segment // 2
    total = 0.0
    for j in range(1, count):
        if j * step >= segment:
            break
        rho = np.dot(w[:segment - j * step], w[j * step:]) / np.dot(w, w)
        total += (1 - j / count) * rho**2
    return count / (1 + 2 * total)


@dataclass(frozen=True)
class SegmentSums:
    """Sums over the segments of one or more records of the DFT products on bins 1 ... floor(L/2).

    Parameters
    ----------
    segment : int
        L, samples.
    count : int
        K, segments summed.
    n_eff : float
        Equivalent independent segments (sums of independent records add).
    uu, yy, xx : (floor(L/2),) float
        Sums of |U|^2, |Y|^2, |X|^2.
    yu, yx, ux : (floor(L/2),) complex
        Sums of Y conj(U), Y conj(X), U conj(X).
    """

    segment: int
    count: int
    n_eff: float
    uu: np.ndarray
    yy: np.ndarray
    xx: np.ndarray
    yu: np.ndarray
    yx: np.ndarray
    ux: np.ndarray

    def __add__(self, other: "SegmentSums") -> "SegmentSums":
        return SegmentSums(self.segment, self.count + other.count, self.n_eff + other.n_eff,
                           *(getattr(self, f) + getattr(other, f) for f in ("uu", "yy", "xx", "yu", "yx", "ux")))


def segment_sums(u, y, x, *, segment: int, src: str) -> SegmentSums:
    """The segment sums of one record (``x`` the excitation: r, or u in open loop).

    Raises
    ------
    ValidationError
        Fewer than :data:`MIN_SEGMENTS` segments (``src`` names the record).
    """
    n = np.size(y)
    count = segments(n, segment)
    if count < MIN_SEGMENTS:
        raise ValidationError(f"{src}: {n} samples give {count} segment(s) of {segment} at 50 % overlap; the Welch "
                              f"estimate needs at least {MIN_SEGMENTS} (a shorter --segment, or a longer record)")
    w = _window(segment)
    step = segment // 2
    k = segment // 2
    sums = {f: np.zeros(k, dtype=complex if len(f) == 2 and f[0] != f[1] else float)
            for f in ("uu", "yy", "xx", "yu", "yx", "ux")}
    signals = [np.asarray(s, dtype=float) for s in (u, y, x)]
    for first in range(0, count, _CHUNK):
        starts = np.arange(first, min(first + _CHUNK, count)) * step
        idx = starts[:, None] + np.arange(segment)[None, :]
        U, Y, X = (np.fft.rfft((s[idx] - s[idx].mean(axis=1, keepdims=True)) * w, axis=1)[:, 1:k + 1]
                   for s in signals)
        for name, a, b in (("uu", U, U), ("yy", Y, Y), ("xx", X, X), ("yu", Y, U), ("yx", Y, X), ("ux", U, X)):
            prod = np.sum(a * np.conj(b), axis=0)
            sums[name] += prod.real if sums[name].dtype == float else prod
    return SegmentSums(segment, count, equivalent_segments(count, segment), **sums)


@dataclass(frozen=True)
class WelchEstimate:
    """The estimate on the excited bins of L-sample segments.

    Parameters
    ----------
    segment, count : int
        L (samples) and K (segments).
    n_d : float
        The degrees of freedom the std rests on (module docstring).
    bins : (M,) int
        The excited bins k (frequency k / (L Ts)).
    G, std, coherence : (M,) complex, float, float
        Response, its standard deviation, gamma^2.
    power, excited : (floor(L/2),) float, bool
        The excitation's power per segment on every bin, and which bins are excited.
    """

    segment: int
    count: int
    n_d: float
    bins: np.ndarray
    G: np.ndarray
    std: np.ndarray
    coherence: np.ndarray
    power: np.ndarray
    excited: np.ndarray


def welch_estimate(s: SegmentSums) -> WelchEstimate:
    """G, its std and the coherence from the (pooled) segment sums (formulas in the module docstring)."""
    power = s.xx / s.count
    excited = (power >= EXCITED_POWER * power.max()) & (np.abs(s.ux) > 0) & (np.abs(s.yx) > 0) \
        if power.max() > 0 else np.zeros(power.size, bool)
    n_d = s.n_eff * (s.count - 1) / s.count
    with np.errstate(all="ignore"):
        ux = np.where(excited, s.ux, 1.0)
        G = s.yx / ux
        ee = np.maximum(s.yy - 2 * np.real(np.conj(G) * s.yu) + np.abs(G) ** 2 * s.uu, 0.0)
        yx2 = np.abs(s.yx) ** 2
        coherence = yx2 / (yx2 + ee * s.xx)
        std = np.sqrt(ee * s.xx / n_d) / np.abs(ux)
    excited &= np.isfinite(G) & np.isfinite(std) & np.isfinite(coherence)  # signals of extreme scale
    return WelchEstimate(s.segment, s.count, n_d, np.flatnonzero(excited) + 1, G[excited], std[excited],
                         coherence[excited], power, excited)
