"""Discrete-time SIMO controllers u_j = K_j e, one path per actuator channel.

A controller designed by frdsynth has a common denominator: K = X Y^-1 with polynomials in z^-1
(METHOD section 1). Controllers from elsewhere (the benchmark's examples) may have one realisation per
path; both are represented here. The ground floor: imports nothing of the package but its errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ValidationError

FORMAT = "frdsynth.controller/1"


def _as_matrix(value, name: str, shape=None) -> np.ndarray:
    try:
        arr = np.atleast_2d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ValidationError(f"{name} must be a numeric matrix") from None
    if not np.all(np.isfinite(arr)):
        raise ValidationError(f"{name} contains NaN or inf")
    if shape is not None and arr.shape != shape:
        raise ValidationError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def _monic(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``num / den[0]``, ``den / den[0]``; a tiny ``den[0]`` that takes a coefficient beyond any float is
    a ``ValidationError``."""
    with np.errstate(over="ignore"):
        num, den = num / den[0], den / den[0]
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ValidationError("the coefficients divided by den[0] (the z^0 coefficient) exceed any floating-point "
                              "number: den[0] is too small")
    return num, den


@dataclass(frozen=True)
class ControllerPath:
    """One SISO path e -> u_j, as a transfer function in z^-1 and a state-space realisation.

    ``num``, ``den``: coefficients of powers z^0, z^-1, ..., ``den[0] == 1``.
    ``A, B, C, D``: a realisation x[k+1] = A x[k] + B e[k], u[k] = C x[k] + D e[k].
    """

    num: np.ndarray
    den: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @classmethod
    def from_tf(cls, num, den) -> "ControllerPath":
        num = np.atleast_1d(np.asarray(num, dtype=float))
        den = np.atleast_1d(np.asarray(den, dtype=float))
        if num.ndim != 1 or den.ndim != 1 or den.size == 0:
            raise ValidationError("num and den must be 1-D coefficient lists")
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise ValidationError("controller coefficients contain NaN or inf")
        if den[0] == 0:
            raise ValidationError("the denominator's first coefficient (z^0) must be non-zero")
        num, den = _monic(num, den)
        q = max(num.size, den.size) - 1
        num = np.pad(num, (0, q + 1 - num.size))
        den = np.pad(den, (0, q + 1 - den.size))
        # Controllable canonical form in z^-1: exactly the difference equation.
        A = np.zeros((q, q))
        if q:
            A[0, :] = -den[1:]
            A[1:, :-1] = np.eye(q - 1)
        B = np.zeros((q, 1))
        if q:
            B[0, 0] = 1.0
        C = (num[1:] - num[0] * den[1:])[None, :]
        D = np.array([[num[0]]])
        return cls(num, den, A, B, C, D)

    @classmethod
    def from_ss(cls, A, B, C, D) -> "ControllerPath":
        A = _as_matrix(A, "A") if np.size(A) else np.zeros((0, 0))
        nx = A.shape[0] if A.size else 0
        if A.size and A.shape[0] != A.shape[1]:
            raise ValidationError(f"A must be square, got {A.shape}")
        B = _as_matrix(B, "B").reshape(nx, 1) if nx else np.zeros((0, 1))
        C = _as_matrix(C, "C").reshape(1, nx) if nx else np.zeros((1, 0))
        D = _as_matrix(D, "D", (1, 1))
        if nx:
            from scipy import signal  # here, not at the top: importing scipy.signal takes seconds

            with np.errstate(all="ignore"):  # a realisation beyond floating-point range is refused below
                num, den = signal.ss2tf(A, B, C, D)
            num = np.atleast_2d(num)[0]
            if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
                raise ValidationError("the realisation's transfer function exceeds floating-point range")
        else:
            num, den = D[0].copy(), np.ones(1)
        return cls(np.asarray(num, float), np.asarray(den, float), A, B, C, D)

    @classmethod
    def from_zpk(cls, zeros, poles, gain) -> "ControllerPath":
        zeros = np.atleast_1d(np.asarray(zeros, dtype=complex))
        poles = np.atleast_1d(np.asarray(poles, dtype=complex))
        if zeros.size > poles.size:
            raise ValidationError("an improper path (more zeros than poles) cannot be realised")
        # K(z) = k prod(z - z_i)/prod(z - p_i) = k z^-(np-nz) prod(1 - z_i z^-1)/prod(1 - p_i z^-1)
        num = float(gain) * np.real_if_close(np.poly(zeros), tol=1e6).real
        den = np.real_if_close(np.poly(poles), tol=1e6).real
        num = np.concatenate([np.zeros(poles.size - zeros.size), num])
        return cls.from_tf(num, den)

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def freq_response(self, z: np.ndarray) -> np.ndarray:
        """K(z) at the points ``z`` (complex array), from the transfer function."""
        zi = 1.0 / np.asarray(z)
        return np.polyval(self.num[::-1], zi) / np.polyval(self.den[::-1], zi)

    def zpk(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Zeros, poles (z-plane) and gain k of K(z) = k prod(z - z_i) / prod(z - p_i)."""
        # trailing zero coefficients in z^-1 are zeros at z = 0 (np.roots keeps them); leading ones
        # are delays (zeros at infinity, which np.roots strips)
        nz = np.flatnonzero(self.num)
        b = self.num[nz[0]:] if nz.size else np.zeros(0)
        zeros = np.roots(b) if b.size > 1 else np.zeros(0, complex)
        poles = np.roots(self.den) if self.den.size > 1 else np.zeros(0, complex)
        return zeros, poles, float(b[0]) if b.size else 0.0


@dataclass(frozen=True)
class Controller:
    """A discrete-time controller u = K e with one path per actuator channel.

    Parameters
    ----------
    Ts : float
        Sampling time in s.
    paths : tuple of ControllerPath
        One per channel, in the order of ``channel_names``.
    channel_names : tuple of str
    den, num : ndarray or None
        The common-denominator form K = X/Y when known (synthesis results): ``den`` (q+1,) monic in
        z^-1, ``num`` (channels, q+1).
    rro_learning : frdsynth.periodic.LearningLaw or None
        A periodic-disturbance learning table run in front of the controller (e' = e - c[k mod period]);
        kept through the controller file's ``rro_learning`` block.
    """

    Ts: float
    paths: tuple[ControllerPath, ...]
    channel_names: tuple[str, ...] = field(default=())
    den: np.ndarray | None = None
    num: np.ndarray | None = None
    rro_learning: object | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.Ts) and self.Ts > 0):
            raise ValidationError(f"controller Ts must be a positive number of seconds (got {self.Ts!r})")
        if not self.paths:
            raise ValidationError("a controller needs at least one path")
        names = self.channel_names or tuple(f"u{j + 1}" for j in range(len(self.paths)))
        if len(names) != len(self.paths):
            raise ValidationError(f"{len(names)} channel names for {len(self.paths)} paths")
        object.__setattr__(self, "channel_names", tuple(names))
        object.__setattr__(self, "Ts", float(self.Ts))

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_polynomials(cls, den, num, Ts: float, channel_names=()) -> "Controller":
        """K_j = num[j] / den, coefficients of z^0, z^-1, ...; ``den[0]`` must be 1 after scaling."""
        den = np.asarray(den, dtype=float)
        num = np.atleast_2d(np.asarray(num, dtype=float))
        if den.ndim != 1 or den.size == 0 or not np.all(np.isfinite(den)):
            raise ValidationError("den must be a finite 1-D coefficient list")
        if not np.all(np.isfinite(num)):
            raise ValidationError("num contains NaN or inf")
        if den[0] == 0:
            raise ValidationError("den[0] (the z^0 coefficient) must be non-zero")
        num, den = _monic(num, den)
        q = max(den.size, num.shape[1]) - 1
        den = np.pad(den, (0, q + 1 - den.size))
        num = np.pad(num, ((0, 0), (0, q + 1 - num.shape[1])))
        paths = tuple(ControllerPath.from_tf(row, den) for row in num)
        return cls(Ts, paths, tuple(channel_names), den, num)

    @classmethod
    def from_zpk(cls, zpks, Ts: float, channel_names=()) -> "Controller":
        """``zpks``: one (zeros, poles, gain) per channel, z-plane."""
        return cls(Ts, tuple(ControllerPath.from_zpk(*zpk) for zpk in zpks), tuple(channel_names))

    @classmethod
    def from_ss(cls, systems, Ts: float, channel_names=()) -> "Controller":
        """``systems``: one (A, B, C, D) per channel (SISO)."""
        return cls(Ts, tuple(ControllerPath.from_ss(*abcd) for abcd in systems), tuple(channel_names))

    # ------------------------------------------------------------ views
    @property
    def n_channels(self) -> int:
        return len(self.paths)

    @property
    def order(self) -> int:
        """Number of states of the realisation used in simulation."""
        if self.den is not None:
            return self.den.size - 1
        return sum(p.order for p in self.paths)

    def freq_response(self, omega: np.ndarray) -> np.ndarray:
        """K_j(exp(j omega Ts)), shape (channels, N); ``omega`` in rad/s."""
        z = np.exp(1j * np.asarray(omega, dtype=float) * self.Ts)
        return np.stack([p.freq_response(z) for p in self.paths])

    def ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One SIMO realisation (A, B (nx,1), C (channels,nx), D (channels,1)).

        With a common denominator, the shared companion form of order q; otherwise the paths'
        realisations stacked block-diagonally.
        """
        if self.den is not None and self.num is not None:
            ref = ControllerPath.from_tf(self.num[0], self.den)
            C = np.vstack([self.num[j, 1:] - self.num[j, 0] * self.den[1:] for j in range(self.n_channels)])
            D = self.num[:, :1].copy()
            return ref.A, ref.B, C.reshape(self.n_channels, -1), D
        nx = [p.order for p in self.paths]
        n = sum(nx)
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        C = np.zeros((self.n_channels, n))
        D = np.zeros((self.n_channels, 1))
        o = 0
        for j, p in enumerate(self.paths):
            A[o : o + nx[j], o : o + nx[j]] = p.A
            B[o : o + nx[j]] = p.B
            C[j, o : o + nx[j]] = p.C
            D[j] = p.D
            o += nx[j]
        return A, B, C, D

    def poles(self) -> np.ndarray:
        """Poles of the realisation returned by :meth:`ss` (z-plane)."""
        A = self.ss()[0]
        return np.linalg.eigvals(A) if A.size else np.zeros(0, complex)

    def to_control(self) -> list:
        """One python-control ``TransferFunction`` (in z) per path."""
        import control

        out = []
        for p in self.paths:
            # coefficients of z^-i equal coefficients of z^(q-i) over z^q
            out.append(control.TransferFunction(p.num, p.den, self.Ts))
        return out
