"""The controller parametrisation K = X Y^-1 in z^-1 (METHOD section 1), with fixed factors.

Y(z) = F_Y(z^-1) * (1 + y_1 z^-1 + ... + y_m z^-m), X_j(z) = F_j(z^-1) * (x_j0 + ... + x_jm_j z^-m_j),
with deg Y = deg X_j = ``order``. theta = (y_1..y_m, x_10..x_1m_1, x_20..). The basis is the monomials
z^-i, which are orthogonal on the unit circle, so the map theta -> frequency response is well conditioned
on a uniform grid at every order; what degrades at high order is only the coefficient -> root map, which the
conversions handle in double precision (checked up to order 30 in the tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .controller import Controller
from .errors import ValidationError


def _poly(c, what: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(c, dtype=float))
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)) or arr[0] == 0:
        raise ValidationError(f"{what} must be a finite coefficient list in z^-1 with a non-zero first entry")
    return arr


INTEGRATOR = np.array([1.0, -1.0])


@dataclass(frozen=True)
class Parametrization:
    """Map between the decision vector theta and the controller.

    Parameters
    ----------
    order : int
        p, the degree of Y and of each X_j in z^-1, fixed factors included.
    channel_names : tuple of str
        One per actuator.
    Ts : float
        Sampling time in s.
    fixed_den : array, optional
        F_Y in z^-1 (``[1, -1]`` is an integrator); first coefficient 1.
    fixed_num : dict channel -> array, optional
        F_j in z^-1 for the channels that have one.
    """

    order: int
    channel_names: tuple[str, ...]
    Ts: float
    fixed_den: np.ndarray = field(default_factory=lambda: np.ones(1))
    fixed_num: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.order, (int, np.integer)) or self.order < 1:
            raise ValidationError(f"controller order must be a positive integer (got {self.order!r})")
        fd = _poly(self.fixed_den, "fixed denominator factor")
        if fd[0] != 1:
            fd = fd / fd[0]
        unknown = set(self.fixed_num) - set(self.channel_names)
        if unknown:
            raise ValidationError(
                f"fixed numerator factor for unknown channel(s) {sorted(unknown)}; channels are {list(self.channel_names)}"
            )
        fn = {k: _poly(v, f"fixed numerator factor of {k!r}") for k, v in self.fixed_num.items()}
        if fd.size - 1 >= self.order:
            raise ValidationError(
                f"order {self.order} is not above the fixed denominator factor's degree {fd.size - 1}"
            )
        for k, v in fn.items():
            if v.size - 1 > self.order:
                raise ValidationError(
                    f"order {self.order} is below the degree {v.size - 1} of the fixed numerator factor of {k!r}"
                )
        object.__setattr__(self, "fixed_den", fd)
        object.__setattr__(self, "fixed_num", fn)
        object.__setattr__(self, "channel_names", tuple(self.channel_names))

    # ------------------------------------------------------------ sizes
    @property
    def n_channels(self) -> int:
        return len(self.channel_names)

    @property
    def n_y(self) -> int:
        return self.order - (self.fixed_den.size - 1)

    def n_x(self, j: int) -> int:
        f = self.fixed_num.get(self.channel_names[j])
        return self.order - (0 if f is None else f.size - 1) + 1

    @property
    def n_theta(self) -> int:
        return self.n_y + sum(self.n_x(j) for j in range(self.n_channels))

    def x_slice(self, j: int) -> slice:
        start = self.n_y + sum(self.n_x(i) for i in range(j))
        return slice(start, start + self.n_x(j))

    @property
    def theta_names(self) -> tuple[str, ...]:
        names = [f"y{i}" for i in range(1, self.n_y + 1)]
        for j, ch in enumerate(self.channel_names):
            names += [f"x_{ch}{i}" for i in range(self.n_x(j))]
        return tuple(names)

    @property
    def theta_blocks(self) -> tuple[tuple[int, int, int], ...]:
        """((start, length, power), ...): block Y (y_1..y_m, powers 1..m of z^-1), then one block X_j
        per channel (powers 0..m_j); each column is its block's fixed factor times z^-(power + j)."""
        blocks = [(0, self.n_y, 1)]
        for j in range(self.n_channels):
            sl = self.x_slice(j)
            blocks.append((sl.start, sl.stop - sl.start, 0))
        return tuple(blocks)

    def block_factors(self, zi: np.ndarray) -> np.ndarray:
        """(1 + channels, P) complex: the fixed factor of every theta block at the points z^-1 = ``zi``."""
        zi = np.asarray(zi, dtype=complex)
        out = np.empty((1 + self.n_channels, zi.size), complex)
        out[0] = np.polyval(self.fixed_den[::-1], zi)
        for j, ch in enumerate(self.channel_names):
            f = self.fixed_num.get(ch)
            out[1 + j] = 1.0 if f is None else np.polyval(f[::-1], zi)
        return out

    # ------------------------------------------------------------ frequency domain
    def basis(self, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Affine maps on the grid: Y = Y0 + Ytheta @ theta, X_j = Xtheta[j] @ theta.

        Returns ``Y0`` (N,), ``Ytheta`` (N, n_theta), ``Xtheta`` (channels, N, n_theta), complex.
        """
        zi = np.exp(-1j * np.asarray(omega, dtype=float) * self.Ts)
        powers = zi[:, None] ** np.arange(self.order + 1)[None, :]
        N = zi.size

        def factor(f):
            return powers[:, : f.size] @ f

        fY = factor(self.fixed_den)
        Y0 = fY.copy()
        Yt = np.zeros((N, self.n_theta), complex)
        Yt[:, : self.n_y] = fY[:, None] * powers[:, 1 : self.n_y + 1]
        Xt = np.zeros((self.n_channels, N, self.n_theta), complex)
        for j, ch in enumerate(self.channel_names):
            f = self.fixed_num.get(ch)
            fX = factor(f) if f is not None else np.ones(N, complex)
            Xt[j, :, self.x_slice(j)] = fX[:, None] * powers[:, : self.n_x(j)]
        return Y0, Yt, Xt

    # ------------------------------------------------------------ controllers
    def polynomials(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(den (p+1,), num (channels, p+1)) in z^-1, fixed factors multiplied in."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.n_theta,):
            raise ValidationError(f"theta must have {self.n_theta} entries, got {theta.shape}")
        den = np.convolve(self.fixed_den, np.concatenate([[1.0], theta[: self.n_y]]))
        num = np.zeros((self.n_channels, self.order + 1))
        for j, ch in enumerate(self.channel_names):
            f = self.fixed_num.get(ch, np.ones(1))
            nj = np.convolve(f, theta[self.x_slice(j)])
            num[j, : nj.size] = nj
        return den, num

    def controller(self, theta: np.ndarray) -> Controller:
        den, num = self.polynomials(theta)
        return Controller.from_polynomials(den, num, self.Ts, self.channel_names)

    def theta_from_polynomials(self, den: np.ndarray, num: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`polynomials` (exact division by the fixed factors; least squares)."""
        from numpy.polynomial import polynomial as P

        theta = np.zeros(self.n_theta)
        q, r = P.polydiv(np.asarray(den, float), self.fixed_den)
        if np.max(np.abs(r), initial=0) > 1e-8 * max(1.0, np.max(np.abs(den))):
            raise ValidationError("the denominator does not contain the fixed factor")
        theta[: self.n_y] = np.pad(q[1:], (0, max(0, self.n_y - q.size + 1)))[: self.n_y]
        for j, ch in enumerate(self.channel_names):
            f = self.fixed_num.get(ch, np.ones(1))
            qj, rj = P.polydiv(np.asarray(num[j], float), f)
            theta[self.x_slice(j)] = np.pad(qj, (0, max(0, self.n_x(j) - qj.size)))[: self.n_x(j)]
        return theta


def theta_of(controller: Controller, param: Parametrization) -> np.ndarray:
    """theta of ``controller`` in ``param`` (same channels and Ts; order at most ``param.order``; the fixed
    factors of ``param`` must divide its polynomials)."""
    if abs(controller.Ts - param.Ts) > 1e-9 * param.Ts:
        raise ValidationError(f"the initial controller's Ts {controller.Ts:g} s differs from the design's {param.Ts:g} s")
    if set(controller.channel_names) != set(param.channel_names):
        raise ValidationError(f"the initial controller's channels {list(controller.channel_names)} differ from the "
                              f"design's {list(param.channel_names)}")
    paths = [controller.paths[controller.channel_names.index(c)] for c in param.channel_names]
    if controller.den is not None and controller.num is not None:
        order = [controller.channel_names.index(c) for c in param.channel_names]
        den, num = controller.den, controller.num[order]
    else:
        # common denominator of the paths: den = prod den_j, num_j = num_j prod_{i != j} den_i
        den = np.ones(1)
        for p in paths:
            den = np.convolve(den, p.den)
        num = []
        for j, p in enumerate(paths):
            nj = p.num
            for i, q in enumerate(paths):
                if i != j:
                    nj = np.convolve(nj, q.den)
            num.append(nj)
        width = max(den.size, max(n.size for n in num))
        den = np.pad(den, (0, width - den.size))
        num = np.array([np.pad(n, (0, width - n.size)) for n in num])
    den = np.trim_zeros(np.asarray(den, float), "b")
    q = max(den.size - 1, max(np.flatnonzero(np.abs(n) > 0).max(initial=0) for n in num))
    if q > param.order:
        raise ValidationError(f"the initial controller has order {q}, above the design order {param.order}: "
                              "raise --order or give a lower-order controller")
    num = np.asarray(num, float)[:, : q + 1]
    try:
        theta = param.theta_from_polynomials(den, num)
    except ValidationError as exc:
        raise ValidationError(f"the initial controller does not fit the design's fixed factors: {exc}") from None
    d2, n2 = param.polynomials(theta)
    ref = np.max(np.abs(np.concatenate([den, num.ravel()])))
    if (np.max(np.abs(np.pad(den, (0, d2.size - den.size)) - d2)) > 1e-8 * ref
            or np.max(np.abs(np.pad(num, ((0, 0), (0, n2.shape[1] - num.shape[1]))) - n2)) > 1e-8 * ref):
        raise ValidationError("the initial controller does not contain the design's fixed factors")
    return theta
