"""The multi-rate filters F_mv, F_mp at TS/2, built from their notch parameters (SPEC section 5)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import params as P


@dataclass(frozen=True)
class DiscreteSS:
    """x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k] at sampling time ``Ts`` (s); SISO."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Ts: float

    def freq_response(self, omega) -> np.ndarray:
        """Response at z = exp(j omega Ts), ``omega`` in rad/s (any shape)."""
        omega = np.asarray(omega, dtype=float)
        z = np.exp(1j * omega.ravel() * self.Ts)
        lam, V = np.linalg.eig(self.A)
        cv = (self.C @ V).ravel()
        vb = np.linalg.solve(V, self.B).ravel()
        h = (cv * vb) @ (1.0 / (z[None, :] - lam[:, None])) + self.D[0, 0]
        return h.reshape(omega.shape)


def _series(first: DiscreteSS, second: DiscreteSS) -> DiscreteSS:
    """u -> first -> second."""
    n1, n2 = first.A.shape[0], second.A.shape[0]
    A = np.zeros((n1 + n2, n1 + n2))
    A[:n1, :n1] = first.A
    A[n1:, :n1] = second.B @ first.C
    A[n1:, n1:] = second.A
    B = np.vstack([first.B, second.B @ first.D])
    C = np.hstack([second.D @ first.C, second.C])
    return DiscreteSS(A, B, C, second.D @ first.D, first.Ts)


def notch_section(f_hz: float, zeta_z: float, zeta_p: float, T: float) -> DiscreteSS:
    """One notch at sampling time ``T``: zeros and poles exp(sT) of s = -zeta w +- j w sqrt(1-zeta^2),
    static gain so that the DC gain is 1. Realised as a biquad in controllable form."""
    w = 2 * np.pi * f_hz

    def pair(zeta):
        r = np.exp(-zeta * w * T)
        return np.array([1.0, -2 * r * np.cos(w * np.sqrt(1 - zeta**2) * T), r * r])

    b = pair(zeta_z)
    a = pair(zeta_p)
    b = b * (a.sum() / b.sum())
    A = np.array([[-a[1], -a[2]], [1.0, 0.0]])
    B = np.array([[1.0], [0.0]])
    C = np.array([[b[1] - b[0] * a[1], b[2] - b[0] * a[2]]])
    return DiscreteSS(A, B, C, np.array([[b[0]]]), T)


def notch_cascade(notches, T: float = P.TS_FILTER) -> DiscreteSS:
    """The cascade of ``notches`` ((f Hz, zeta_z, zeta_p), ...) at sampling time ``T`` (s)."""
    sections = [notch_section(*n, T) for n in notches]
    out = sections[0]
    for s in sections[1:]:
        out = _series(out, s)
    return out


def fm_vcm() -> DiscreteSS:
    """F_mv (24 states) at TS/2."""
    return notch_cascade(P.FMV_NOTCHES)


def fm_pzt() -> DiscreteSS:
    """F_mp (10 states) at TS/2."""
    return notch_cascade(P.FMP_NOTCHES)
