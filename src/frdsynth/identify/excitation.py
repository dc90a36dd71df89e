"""Periodic excitation signals: maximum-length PRBS and random-phase multisines (one period each; repeat
it with ``np.tile`` for the experiment)."""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError

__all__ = ["prbs", "multisine"]

# feedback taps of maximum-length Fibonacci LFSRs of n bits (period 2^n - 1), from the tables of
# P. Alfke, "Efficient shift registers, LFSR counters, and long pseudo-random sequence generators",
# Xilinx XAPP 052 (1996)
_TAPS = {2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5), 10: (10, 7),
         11: (11, 9), 12: (12, 6, 4, 1), 13: (13, 4, 3, 1), 14: (14, 5, 3, 1), 15: (15, 14), 16: (16, 15, 13, 4),
         17: (17, 14), 18: (18, 11), 19: (19, 6, 2, 1), 20: (20, 17)}


def prbs(period: int, *, amplitude: float = 1.0) -> np.ndarray:
    """One period of a maximum-length PRBS of ``period`` = 2^n - 1 samples (n = 2 ... 20), values
    +-``amplitude``. Its DFT has the same magnitude on every bin but DC: it excites every bin
    k / (period Ts), k = 1 ... floor(period/2), with equal power."""
    n = int(period + 1).bit_length() - 1
    if period + 1 != 1 << n or n not in _TAPS:
        raise ValidationError(f"a PRBS period must be 2^n - 1 with n = 2 ... 20 (e.g. 511, 1023); got {period}")
    state = [1] * n
    out = np.empty(period)
    for t in range(period):
        out[t] = state[-1]
        bit = 0
        for tap in _TAPS[n]:
            bit ^= state[tap - 1]
        state = [bit] + state[:-1]
    return amplitude * (2 * out - 1)


def multisine(period: int, bins, *, rng: np.random.Generator, amplitude: float = 1.0) -> np.ndarray:
    """One period (``period`` samples) of a random-phase multisine exciting only the DFT ``bins``
    (integers in 1 ... floor(period/2)) with equal amplitude, scaled to the peak ``amplitude``."""
    bins = np.unique(np.asarray(bins, dtype=int))
    if bins.size == 0 or bins[0] < 1 or bins[-1] > period // 2:
        raise ValidationError(f"multisine bins must lie in 1 ... {period // 2}")
    spec = np.zeros(period // 2 + 1, dtype=complex)
    spec[bins] = np.exp(2j * np.pi * rng.random(bins.size))
    x = np.fft.irfft(spec, period)
    return amplitude * x / np.max(np.abs(x))
