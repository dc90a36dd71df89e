"""The benchmark's disturbances (SPEC section 7): noise streams, filters, RRO, and design spectra.

Time-domain signals are in metres at the fast rate TS/20 (``N_FAST`` samples from t = 0);
spectra are in design units (nm, METHOD section 7).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.linalg import block_diag, expm

from ..errors import ValidationError
from ..io.files import read_text
from ..frd import Spectrum
from . import params as P
from .lti import simulate_blocked
from .plants import resolve_cases


def noise(seed: int, n: int = P.N_FAST) -> np.ndarray:
    """MATLAB ``rng(seed,'twister'); rand(n,1) - 0.5``: uniform on [-0.5, 0.5], shape (n,)."""
    return np.random.RandomState(seed).random_sample(n) - 0.5


def _tf2ss(num, den):
    """Controllable canonical form of a strictly proper num/den (powers of s): (A, B, C).

    The same realisation as ``scipy.signal.tf2ss`` (first state row holds -den[1:]/den[0]); a
    feed-through term, if the tf is only proper, is dropped (the benchmark's filters are strictly
    proper except D_f's, whose feed-through the ZOH model discards anyway)."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    num = np.concatenate([np.zeros(n + 1 - num.size), num])
    d = num[0]
    A = np.zeros((n, n))
    A[0] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = (num[1:] - d * den[1:]).reshape(1, n)
    return A, B, C


def _zoh_tf(num_s, den_s, T):
    """ZOH discretisation of a strictly proper or proper continuous tf, feed-through discarded:
    (A_d, B_d, C) of y[n] = C x[n], x[n+1] = A_d x[n] + B_d u[n] (exponential of the augmented
    matrix [[A, B], [0, 0]] T)."""
    A, B, C = _tf2ss(num_s, den_s)
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:], C


def df_filter_ss():
    """D_f at TS/20 (ZOH, feed-through dropped): (A, B, C), 3 states."""
    return _zoh_tf(*df_filter_tf(), P.TS_FAST)


def df_filter_tf():
    """D_f(s) as (num, den) in powers of s (output m per unit noise)."""
    f1, f0 = P.DF_LEAD_HZ
    fn, zn, fd, zd = P.DF_NOTCH
    wn, wd = 2 * np.pi * fn, 2 * np.pi * fd
    num = P.DF_GAIN * np.polymul([1, 2 * np.pi * f1], [1, 2 * zn * wn, wn * wn])
    den = np.polymul([1, 2 * np.pi * f0], [1, 2 * zd * wd, wd * wd])
    return num, den


def _dp_filter(g, zeta, f_hz):
    w = 2 * np.pi * f_hz
    return [g], [1, 2 * zeta * w, w * w]


def dp_filters_ss():
    """The 13 d_p filters at TS/20: list of (A, B, C), 2 states each."""
    return [_zoh_tf(*_dp_filter(*f), P.TS_FAST) for f in P.DP_FILTERS]


def df_noise() -> np.ndarray:
    """The unit noise driving d_f (seed 1), shape (N_FAST,)."""
    return noise(P.DF_SEED)


@lru_cache(maxsize=1)
def dp_signal() -> np.ndarray:
    """d_p(n), n = 0..N_FAST-1, in m: the sum of the 13 filtered noise streams (seeds 2..14).

    The 13 filters run as one block-diagonal system with 13 inputs and the summed output, from
    zero state (``lfilter`` of their transfer functions, regrouped)."""
    filters = dp_filters_ss()
    A = block_diag(*[f[0] for f in filters])
    B = block_diag(*[f[1] for f in filters])
    C = np.hstack([f[2] for f in filters])
    u = np.empty((P.N_FAST, len(filters)))
    for i, seed in enumerate(P.DP_SEEDS):
        u[:, i] = noise(seed)
    out = simulate_blocked(A, B, C, np.zeros((1, len(filters))), u)[:, 0]
    out.setflags(write=False)
    return out


@lru_cache(maxsize=1)
def df_signal() -> np.ndarray:
    """d_f(n) in the VCM's input units, shape (N_FAST,)."""
    A, B, C = df_filter_ss()
    out = simulate_blocked(A, B, C, np.zeros((1, 1)), df_noise()[:, None])[:, 0]
    out.setflags(write=False)
    return out


# ---------------------------------------------------------------- RRO
RRO_PHASE_SEED = 2022


def builtin_rro() -> np.ndarray:
    """A built-in RRO of one revolution (420 samples at TS, in m).

    Harmonics 1..209 of 120 Hz, each of amplitude exactly 0.05 nm, phases
    ``2 pi * RandomState(2022).random_sample(209)``; nothing at DC or Nyquist. The official
    sequence has the same amplitude spectrum with other phases (see SPEC section 9).
    """
    k = np.arange(P.SECTORS)
    h = np.arange(1, P.RRO_HARMONICS + 1)
    phase = 2 * np.pi * np.random.RandomState(RRO_PHASE_SEED).random_sample(P.RRO_HARMONICS)
    arg = 2 * np.pi * np.outer(k, h) / P.SECTORS + phase
    return P.RRO_AMPLITUDE_NM * 1e-9 * np.cos(arg).sum(axis=1)


def load_rro(path) -> np.ndarray:
    """Read the official ``Data_RRO.txt`` (420 comma-separated values x 0.5e-10 m); returns m, (420,)."""
    p = Path(path)
    text = read_text(p, "RRO file")
    try:
        values = np.array([float(v) for v in text.replace("\n", ",").split(",") if v.strip()])
    except ValueError:
        raise ValidationError(f"{p}: RRO file must contain comma-separated numbers") from None
    if values.size != P.SECTORS or not np.all(np.isfinite(values)):
        raise ValidationError(f"{p}: expected {P.SECTORS} finite RRO values, got {values.size}")
    return values * P.RRO_FILE_SCALE


def check_rro(rro) -> np.ndarray:
    """Validate a one-revolution RRO array (420 values in m)."""
    arr = np.asarray(rro, dtype=float).ravel()
    if arr.size != P.SECTORS or not np.all(np.isfinite(arr)):
        raise ValidationError(f"the RRO must be {P.SECTORS} finite values in m (got {arr.size})")
    return arr


# ---------------------------------------------------------------- design spectra (METHOD section 7)
def disturbance_spectra(omega, cases=None) -> dict[str, Spectrum]:
    """Amplitude spectra in nm such that each disturbance is unit-variance white noise at TS through them.

    ``"d_p"`` (1, N): sqrt(sum_i |g_i/(s^2+2 zeta_i w_i s+w_i^2)|^2 / 240) * 1e9 (independent sources);
    ``"d_f"`` (cases, N): sqrt(|P_cv(j w) D_f(j w)|^2 / 240) * 1e9 with each case's (or drive's) own
    continuous P_cv;
    ``"rro"`` (1, N): flat sqrt(RRO_VARIANCE_NM2). ``omega`` in rad/s.
    """
    omega = np.asarray(omega, dtype=float)
    s = 1j * omega
    scale = P.MR_P * 12.0
    power = np.zeros(omega.size)
    for g, zeta, f in P.DP_FILTERS:
        w = 2 * np.pi * f
        power += np.abs(g / (s * s + 2 * zeta * w * s + w * w)) ** 2
    dp = np.sqrt(power / scale) * 1e9
    num, den = df_filter_tf()
    Df = np.polyval(num, s) / np.polyval(den, s)
    df = np.stack([np.abs(c.vcm_plant().freq_response(omega) * Df) / np.sqrt(scale) * 1e9
                   for c in resolve_cases(cases)])
    rro = np.full((1, omega.size), np.sqrt(P.RRO_VARIANCE_NM2))
    return {
        "d_p": Spectrum(omega, dp[None, :], "d_p"),
        "d_f": Spectrum(omega, df, "d_f"),
        "rro": Spectrum(omega, rro, "rro"),
    }
