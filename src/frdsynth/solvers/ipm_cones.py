"""Second-order and nonnegative cone operations, vectorised over cones.

SOC arrays are component-major: (d, K) or (d, K, r) for r right-hand sides; SOC(d) = {s : s_0 >= ||s_1:||}.
``J`` is diag(1, -1, ..., -1). The Nesterov-Todd scaling of a pair (s, z) in int K is W = eta * Wbar with

    Wbar = [[w_0, w_1^T], [w_1, I + w_1 w_1^T / (1 + w_0)]],   w^T J w = 1,

so that W z = W^{-1} s = lambda (the scaled point). Wbar^{-1} = J Wbar J, Wbar^2 = 2 w w^T - J and
Wbar^{-2} = 2 (J w)(J w)^T - J (CVXOPT's coneprog notes; ECOS).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_TINY = np.finfo(float).tiny


def _det(x: np.ndarray) -> np.ndarray:
    """x^T J x per cone, as (x_0 - |x_1|)(x_0 + |x_1|) to keep accuracy near the boundary."""
    nrm = np.sqrt(np.einsum("dk,dk->k", x[1:], x[1:]))
    return (x[0] - nrm) * (x[0] + nrm)


def min_eig(x: np.ndarray) -> np.ndarray:
    """x_0 - ||x_1:|| per cone (the smaller Jordan eigenvalue)."""
    return x[0] - np.sqrt(np.einsum("dk,dk->k", x[1:], x[1:]))


def _col(v: np.ndarray, ndim: int) -> np.ndarray:
    """A (K,) array shaped to broadcast against a (K,) or (K, r) component."""
    return v if ndim == 1 else v[:, None]


@dataclass
class NTScaling:
    """NT scaling of every cone of one group: ``w`` (d, K) with w^T J w = 1, ``eta`` (K,), ``lam`` (d, K)."""

    w: np.ndarray
    eta: np.ndarray
    lam: np.ndarray

    @classmethod
    def identity(cls, d: int, K: int) -> "NTScaling":
        e = np.zeros((d, K))
        e[0] = 1.0
        return cls(e, np.ones(K), e.copy())

    @classmethod
    def of(cls, s: np.ndarray, z: np.ndarray) -> "NTScaling":
        ds = np.maximum(_det(s), _TINY)
        dz = np.maximum(_det(z), _TINY)
        sn = s / np.sqrt(ds)
        zn = z / np.sqrt(dz)
        gam = np.sqrt(np.maximum(0.5 * (1.0 + np.einsum("dk,dk->k", sn, zn)), _TINY))
        w = sn
        w[0] += zn[0]
        w[1:] -= zn[1:]
        w /= 2.0 * gam
        # w^T J w = 1 holds in exact arithmetic; renormalise the rounding away
        w[0] = np.sqrt(1.0 + np.einsum("dk,dk->k", w[1:], w[1:]))
        # eta = (det s / det z)^(1/4) as a ratio of fourth roots: the ratio itself cannot underflow to 0
        eta = np.sqrt(np.sqrt(ds)) / np.sqrt(np.sqrt(dz))
        sc = cls(w, eta, np.empty_like(s))
        sc.lam = sc.apply(z)
        return sc

    def _apply(self, x: np.ndarray, inverse: bool) -> np.ndarray:
        nd = x.ndim - 1
        w0 = _col(self.w[0], nd)
        w1 = self.w[1:] if nd == 1 else self.w[1:, :, None]
        t = np.einsum("dk,dk->k", w1, x[1:]) if nd == 1 else np.einsum("dk,dkr->kr", self.w[1:], x[1:])
        out = np.empty_like(x)
        f = _col(self.eta, nd)
        if inverse:
            out[0] = (w0 * x[0] - t) / f
            out[1:] = (x[1:] + (t / (1.0 + w0) - x[0]) * w1) / f
        else:
            out[0] = (w0 * x[0] + t) * f
            out[1:] = (x[1:] + (t / (1.0 + w0) + x[0]) * w1) * f
        return out

    def apply(self, x: np.ndarray) -> np.ndarray:
        """W x."""
        return self._apply(x, False)

    def apply_inv(self, x: np.ndarray) -> np.ndarray:
        """W^{-1} x."""
        return self._apply(x, True)

    def _apply_sq(self, x: np.ndarray, inverse: bool) -> np.ndarray:
        # f (2 v v^T - J) x with v = w (f = eta^2) or v = J w (f = eta^-2), in four passes
        nd = x.ndim - 1
        w0 = self.w[0] if nd == 0 else _col(self.w[0], nd)
        w1 = self.w[1:] if nd == 1 else self.w[1:, :, None]
        f = _col(self.eta**2 if not inverse else self.eta**-2, nd)
        t = np.einsum("dk,dk->k", self.w[1:], x[1:]) if nd == 1 else np.einsum("dk,dkr->kr", self.w[1:], x[1:])
        if inverse:
            t = w0 * x[0] - t
        else:
            t += w0 * x[0]
        t *= 2.0 * f
        out = np.empty_like(x)
        np.multiply(w0, t, out=out[0])
        out[0] -= f * x[0]
        np.multiply(w1, -t if inverse else t, out=out[1:])
        out[1:] += f * x[1:]
        return out

    def apply_sq(self, x: np.ndarray) -> np.ndarray:
        """W^2 x = eta^2 (2 w w^T - J) x."""
        return self._apply_sq(x, False)

    def apply_inv_sq(self, x: np.ndarray) -> np.ndarray:
        """W^{-2} x = eta^{-2} (2 (J w)(J w)^T - J) x."""
        return self._apply_sq(x, True)


def jordan(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a o b = (a^T b, a_0 b_1 + b_0 a_1) per cone, (d, K)."""
    out = np.empty_like(b)
    out[0] = np.einsum("dk,dk->k", a, b)
    out[1:] = a[0] * b[1:] + b[0] * a[1:]
    return out


def jordan_solve(lam: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u with lam o u = v per cone (lam in int K), (d, K)."""
    u = np.empty_like(v)
    u0 = (lam[0] * v[0] - np.einsum("dk,dk->k", lam[1:], v[1:])) / _det(lam)
    u[0] = u0
    u[1:] = (v[1:] - u0 * lam[1:]) / lam[0]
    return u


def soc_max_step(x: np.ndarray, dx: np.ndarray) -> float:
    """Largest alpha (inf if unbounded) with x + alpha dx in SOC for every cone; x in int K, (d, K)."""
    if x.shape[1] == 0:
        return np.inf
    alpha = np.full(x.shape[1], np.inf)
    # roots of a t^2 + 2 b t + c: the first positive one is where the ray leaves the cone
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a = dx[0] ** 2 - np.einsum("dk,dk->k", dx[1:], dx[1:])
        b = x[0] * dx[0] - np.einsum("dk,dk->k", x[1:], dx[1:])
        c = np.maximum(_det(x), 0.0)
        disc = b * b - a * c
        sq = np.sqrt(np.maximum(disc, 0.0))
        qq = -(b + np.where(b >= 0, sq, -sq))
        real = (disc >= 0) & (a != 0)
        for r in (qq / a, c / qq):
            alpha = np.where(real & (r > 0), np.minimum(alpha, r), alpha)
        alpha = np.where((a == 0) & (b < 0), np.minimum(alpha, -c / (2.0 * b)), alpha)
        # the first component turning negative bounds the step as well
        alpha = np.where(dx[0] < 0, np.minimum(alpha, -x[0] / dx[0]), alpha)
    return float(alpha.min())


def nonneg_max_step(x: np.ndarray, dx: np.ndarray) -> float:
    neg = dx < 0
    if not np.any(neg):
        return np.inf
    return float(np.min(-x[neg] / dx[neg]))
