"""The learning law, exactly as it runs in firmware, and its simulation in any linear sampled loop.

A table ``c`` of ``period`` entries (zero at t = 0) is subtracted from the sampled error:
e'(k) = e(k) - c[k mod period]; e' is the controller's input. At the end of every sample with
k mod period = period - 1, after e'(k) has been formed, the table is updated from the period just
finished, e'_rev = e'(k - period + 1 ... k)::

    c <- c + Re IFFT(L * FFT(e'_rev)),   L[h] = gain_h, L[period - h] = conj(gain_h)

for the learned harmonics h (1 <= h < period / 2), L = 0 elsewhere. In harmonic terms, with
X_h = FFT(x)_h / period: c_h <- c_h + gain_h e'_h, so with a loop sensitivity S(w_h) from the table to e'
the table's error at harmonic h shrinks by (1 - gain_h S(w_h)) per period (quasi-static: the loop's
transient settles within a period).

The update is linear, c <- c + F e'_rev with F = :func:`learning_matrix` (period x period, real,
circulant). For a loop x[k+1] = A x + B r', e' = r' - (C x + D r') driven by r' = r - c, one period is
the lifted map x_{j+1} = Phi x_j + Gamma r'_j, e'_j = (I - T) r'_j - O x_j; :func:`run_table` iterates it
(exact: the same arithmetic as the step-by-step law, regrouped).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._threads import blas_threads
from ..errors import ValidationError

FORMAT_KEY = "rro_learning"
MAX_PERIOD = 65536  # tables beyond this are not a servo's (and the C export's indices stay small)


@dataclass(frozen=True)
class LearningLaw:
    """Learned harmonics and their complex gains for a table of ``period`` samples.

    ``harmonics`` (H,) int in 1 .. ceil(period/2) - 1, strictly increasing; ``gain`` (H,) complex.
    """

    period: int
    harmonics: np.ndarray
    gain: np.ndarray

    def __post_init__(self) -> None:
        if (not isinstance(self.period, (int, np.integer)) or isinstance(self.period, bool)
                or not 3 <= self.period <= MAX_PERIOD):
            raise ValidationError(f"rro_learning.period must be an integer in 3..{MAX_PERIOD} (got {self.period!r})")
        h = np.asarray(self.harmonics)
        g = np.asarray(self.gain, dtype=complex)
        if h.ndim != 1 or (h.size and not np.issubdtype(h.dtype, np.integer)):
            raise ValidationError("rro_learning.harmonics must be a list of integers")
        h = h.astype(int)
        if g.shape != h.shape:
            raise ValidationError(
                f"rro_learning: {h.size} harmonics but {g.size} gains (gain_re and gain_im need one per harmonic)")
        top = (self.period + 1) // 2 - 1
        if h.size and (h.min() < 1 or h.max() > top or np.any(np.diff(h) <= 0)):
            raise ValidationError(
                f"rro_learning.harmonics must be strictly increasing integers in 1..{top} for period {self.period}")
        if not np.all(np.isfinite(g)):
            raise ValidationError("rro_learning gains must be finite")
        object.__setattr__(self, "period", int(self.period))
        object.__setattr__(self, "harmonics", h)
        object.__setattr__(self, "gain", g)

    # ------------------------------------------------------------ the law
    def filter(self) -> np.ndarray:
        """L (period,) complex: gain_h at h, conj(gain_h) at period - h, zero elsewhere."""
        L = np.zeros(self.period, dtype=complex)
        L[self.harmonics] = self.gain
        L[self.period - self.harmonics] = np.conj(self.gain)
        return L

    def update(self, table: np.ndarray, e_rev: np.ndarray) -> np.ndarray:
        """The table after one period: ``table + Re IFFT(L FFT(e_rev))`` (a new array)."""
        return table + np.fft.ifft(self.filter() * np.fft.fft(e_rev)).real

    def frequencies_hz(self, Ts: float) -> np.ndarray:
        """Frequencies of the learned harmonics (Hz) for sampling time ``Ts``."""
        return self.harmonics / (self.period * Ts)

    # ------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        return {
            "period": self.period,
            "harmonics": [int(v) for v in self.harmonics],
            "gain_re": [float(v) for v in self.gain.real],
            "gain_im": [float(v) for v in self.gain.imag],
        }

    @classmethod
    def from_dict(cls, d, *, src: str = "controller") -> "LearningLaw":
        """Parse the ``rro_learning`` block; malformations are one-line ``ValidationError``s."""
        if not isinstance(d, dict):
            raise ValidationError(f"{src}: field 'rro_learning' must be an object")
        for key in ("period", "harmonics", "gain_re", "gain_im"):
            if key not in d:
                raise ValidationError(f"{src}: missing field 'rro_learning.{key}'")
        period = d["period"]
        if not isinstance(period, int) or isinstance(period, bool):
            raise ValidationError(f"{src}: field 'rro_learning.period' must be an integer")
        h = d["harmonics"]
        if not isinstance(h, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in h):
            raise ValidationError(f"{src}: field 'rro_learning.harmonics' must be a list of integers")
        if not all(1 <= v <= MAX_PERIOD for v in h):  # before NumPy, which cannot hold every Python integer
            raise ValidationError(f"{src}: field 'rro_learning.harmonics' must lie in 1..{MAX_PERIOD}")
        for key in ("gain_re", "gain_im"):
            v = d[key]
            if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
                raise ValidationError(f"{src}: field 'rro_learning.{key}' must be a list of numbers")
        try:
            re = np.asarray(d["gain_re"], dtype=float)
            im = np.asarray(d["gain_im"], dtype=float)
        except OverflowError:  # an integer beyond any float
            re = im = np.array([np.inf])
        if not (np.all(np.isfinite(re)) and np.all(np.isfinite(im))):
            raise ValidationError(f"{src}: 'rro_learning' gains must be finite numbers")
        if re.ndim != 1 or im.shape != re.shape:
            raise ValidationError(f"{src}: 'rro_learning.gain_re' and 'gain_im' must be lists of equal length")
        try:
            return cls(period, np.asarray(h, dtype=int), re + 1j * im)
        except ValidationError as exc:
            raise ValidationError(f"{src}: {exc}") from None


def learning_matrix(law: LearningLaw) -> np.ndarray:
    """F (period x period, real) with Re IFFT(L FFT(e)) = F e."""
    n = law.period
    return np.fft.ifft(law.filter()[:, None] * np.fft.fft(np.eye(n), axis=0), axis=0).real


def harmonic_basis(law: LearningLaw) -> np.ndarray:
    """An orthonormal basis Q (period, 2H) of the learned harmonics' cosines and sines: the table always
    lies in its span (it starts at zero and every update is in the range of F)."""
    k = np.arange(law.period)[:, None]
    arg = 2 * np.pi * k * law.harmonics[None, :] / law.period
    Q = np.hstack([np.cos(arg), np.sin(arg)]) * np.sqrt(2.0 / law.period)
    return Q


@dataclass(frozen=True)
class LiftedLoop:
    """One period of a sampled loop x+ = A x + B r', e' = r' - (C x + D r'):
    x_{j+1} = Phi x_j + Gamma r'_j, e'_j = M r'_j - O x_j with M = I - T."""

    Phi: np.ndarray
    Gamma: np.ndarray
    O: np.ndarray
    M: np.ndarray

    @classmethod
    def build(cls, A, B, C, D, period: int) -> "LiftedLoop":
        A = np.atleast_2d(np.asarray(A, dtype=float))
        n = A.shape[0]
        b = np.asarray(B, dtype=float).reshape(n)
        c = np.asarray(C, dtype=float).reshape(n)
        d = float(np.asarray(D, dtype=float).reshape(-1)[0])
        O = np.empty((period, n))
        Gam = np.empty((n, period))
        ci = c.copy()
        for i in range(period):
            O[i] = ci
            ci = ci @ A
        g = b.copy()
        for i in range(period - 1, -1, -1):
            Gam[:, i] = g
            g = A @ g
        Phi = np.linalg.matrix_power(A, period)
        markov = np.empty(period)
        markov[0] = d
        markov[1:] = O[: period - 1] @ b
        idx = np.arange(period)
        T = np.where(idx[:, None] >= idx[None, :], markov[np.clip(idx[:, None] - idx[None, :], 0, None)], 0.0)
        return cls(Phi, Gam, O, np.eye(period) - T)

    def convergence_radius(self, law: LearningLaw) -> float:
        """Spectral radius of the homogeneous per-period map of (loop state, table) with the law running:
        < 1 exactly when the table converges in this loop (no quasi-static approximation)."""
        Q = harmonic_basis(law)
        if Q.shape[1] == 0:
            return float(np.max(np.abs(np.linalg.eigvals(self.Phi)), initial=0.0))
        with blas_threads():
            F = learning_matrix(law)
            QF = Q.T @ F
            top = np.hstack([self.Phi, -self.Gamma @ Q])
            bot = np.hstack([-QF @ self.O, np.eye(Q.shape[1]) - QF @ self.M @ Q])
            return float(np.max(np.abs(np.linalg.eigvals(np.vstack([top, bot])))))


def run_table(lifted: LiftedLoop, law: LearningLaw, r: np.ndarray) -> np.ndarray:
    """The table subtracted at every sample, c[k mod period] of the revolution k falls in, shape like ``r``.

    ``r`` (K,): the loop's input without the table (e.g. RRO minus the disturbances at the sampled
    output); the loop starts from zero state and c = 0. A last partial period gets no update.
    """
    n = law.period
    r = np.asarray(r, dtype=float).ravel()
    K = r.size
    out = np.zeros(K)
    c = np.zeros(n)
    x = np.zeros(lifted.Phi.shape[0])
    full = K // n
    for j in range(full):
        s = slice(j * n, (j + 1) * n)
        out[s] = c
        rp = r[s] - c
        e = lifted.M @ rp - lifted.O @ x
        x = lifted.Phi @ x + lifted.Gamma @ rp
        c = law.update(c, e)
    out[full * n:] = c[: K - full * n]
    return out


def run_reference(A, B, C, D, law: LearningLaw, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The law step by step, literally as stated (slow; for tests): returns (table used at each k, e'(k))."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n_x = A.shape[0]
    b = np.asarray(B, dtype=float).reshape(n_x)
    c_row = np.asarray(C, dtype=float).reshape(n_x)
    d = float(np.asarray(D, dtype=float).reshape(-1)[0])
    n = law.period
    r = np.asarray(r, dtype=float).ravel()
    x = np.zeros(n_x)
    table = np.zeros(n)
    used = np.empty(r.size)
    ep = np.empty(r.size)
    for k in range(r.size):
        used[k] = table[k % n]
        rp = r[k] - table[k % n]
        ep[k] = rp - (c_row @ x + d * rp)
        x = A @ x + b * rp
        if k % n == n - 1:
            table = law.update(table, ep[k - n + 1:k + 1])
    return used, ep
