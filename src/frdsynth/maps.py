"""Closed-loop maps of a controller theta on a frequency grid, the design's way (METHOD sections 2-5).

With Delta = (1 - z^-1)^r for the r known plant poles at z = 1, G~_j = Delta G_j and
P~ = Delta Y + sum_j G~_j X_j, every closed-loop map is N/P~ with an affine numerator N (``S``: Delta Y,
``T``: sum G~_j X_j, ``U_j``: Delta X_j, ``Y_j``: G~_j X_j). :class:`Evaluator` computes them, the H2
terms (trapezoid rule, :func:`frdsynth.analysis.trapezoid_weights`), the constraint levels and the
Re-condition's violations for any theta, on any grid (no affine tensors: cheap on dense verification
grids); it also extrapolates P~ below the grid from the low-frequency expansion of G~. The conic problem
(:mod:`frdsynth.problem.assemble`) builds on it.

Data with a std per point (``FRD.std``) and ``k = spec.k_sigma(frd) > 0`` are known only to within a disk
|G_j - G0_j| <= k std_j around the measurement (REAL-DATA section 2). Then every H-infinity level is the
largest over the disks, bounded by

    level = (|W N0| + |W| sum_{j in num} rho~_j |X_j|) / (|P~0| - sum_{j in A} rho~_j |X_j|),

rho~_j = |Delta| k std_j, ``num`` the channels whose G_j is in the numerator (T, Y_j), A the acting
ones: exact for S and U (the numerator does not depend on G), an upper bound for T and Y (numerator and
denominator bounded separately); infinite where the disk reaches P~ = 0 (no stability for every response
there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .analysis import trapezoid_weights
from .errors import ValidationError
from .frd import FRD, Spectrum
from .parametrization import Parametrization
from .spec import H2Term, HinfConstraint, HinfObjective, Spec

LOW_POINTS = 12
LOW_FIT = 8


@dataclass(frozen=True)
class GroupValue:
    """A constraint group's value at a controller: ``worst`` |W M| (H-infinity) or the variance
    (H2 constraints, the worst plant for ``each``), with ``limit`` (1, or the bound)."""

    name: str
    kind: str
    worst: float
    limit: float
    where_hz: float | None = None
    plant: int | None = None

    @property
    def margin(self) -> float:
        """Relative slack: 1 - worst/limit (> 0 satisfied)."""
        return 1.0 - self.worst / self.limit


@dataclass(frozen=True)
class ObjectiveLevel:
    """An H-infinity objective at a controller: its ``level``, the largest |W M| over its plants and the
    grid, reached at ``where_hz`` for the plant named ``plant``; it adds :attr:`value` = ``scale`` * level^2
    to the objective."""

    name: str
    level: float
    where_hz: float
    plant: str
    scale: float

    @property
    def value(self) -> float:
        return self.scale * self.level**2


@dataclass(frozen=True)
class Reference:
    """A linearisation point: the controller ``param.controller(theta)``, evaluated on any grid."""

    param: Parametrization
    theta: np.ndarray


class Evaluator:
    """Closed-loop maps, H2 terms and constraint values of a controller theta on a grid (no affine
    tensors: cheap on dense verification grids).

    Parameters
    ----------
    frd : the plants' frequency responses.
    spec : the specification.
    param : the controller parametrisation (channel names must equal ``frd.channel_names``).
    spectra : disturbance spectra by name on the grid (needed only for H2 terms).
    """

    def __init__(self, frd: FRD, spec: Spec, param: Parametrization, spectra: dict[str, Spectrum] | None = None):
        spectra = dict(spectra or {})
        if tuple(param.channel_names) != tuple(frd.channel_names):
            raise ValidationError(
                f"controller channels {list(param.channel_names)} differ from the data's {list(frd.channel_names)}"
            )
        if abs(param.Ts - frd.Ts) > 1e-12 * frd.Ts:
            raise ValidationError(f"controller Ts {param.Ts:g} s differs from the data's {frd.Ts:g} s")
        spec.check_against(frd, spectra)
        self.frd, self.spec, self.param, self.spectra = frd, spec, param, spectra
        omega = frd.omega
        self.l, self.n, self.N = frd.n_plants, frd.n_channels, omega.size
        self.nt = param.n_theta
        self.zi = np.exp(-1j * omega * frd.Ts)
        self.delta = (1 - self.zi) ** spec.poles_at_one
        self.Gt = frd.response * self.delta[None, None, :]  # (l, n, N)
        # the performance outputs' G~_z (l, n, N), by name (FRD.outputs; H2 terms with an output)
        self.Gz = {k: g * self.delta[None, None, :] for k, g in (frd.outputs or {}).items()}
        self.k_sigma = spec.k_sigma(frd)
        self.h2_index = np.arange(self.l) if spec.h2_plants is None else np.array(spec.h2_plants, dtype=int)
        # radii of the disks of uncertainty of G~ (l, n, N), or None without uncertainty
        self.rho = (self.k_sigma * frd.std * np.abs(self.delta)[None, None, :]) if self.k_sigma > 0 else None
        self.trap = trapezoid_weights(omega)
        self.h2_factor = frd.Ts / np.pi
        self._polys_cache: dict = {}
        # The grid starts above DC, where the plain Re-condition would leave the sign of the loop's DC
        # gain free (the rigid-body pitfall of METHOD section 3). Anchor it: P~(z=1) with G~(1)
        # extrapolated by G~'s low-frequency expansion (G~ is analytic at z = 1, real coefficients):
        # Re G~ = a + b omega^2, Im G~ = c omega, fitted by least squares to the lowest grid points (at
        # most LOW_FIT, within 4x the lowest frequency) so that measurement noise is averaged, not
        # amplified by a two-point extrapolation.
        fit = np.flatnonzero(omega <= 4 * omega[0])[:LOW_FIT]
        if fit.size < 3:
            fit = np.arange(min(3, self.N))
        wf = omega[fit]
        A_re = np.stack([np.ones_like(wf), wf**2], axis=1)
        coef_re = np.linalg.lstsq(A_re, self.Gt[:, :, fit].real.reshape(-1, fit.size).T, rcond=None)[0]
        coef_im = np.linalg.lstsq(wf[:, None], self.Gt[:, :, fit].imag.reshape(-1, fit.size).T, rcond=None)[0]
        shape = self.Gt.shape[:2]
        self.Gt_dc = coef_re[0].reshape(shape)  # (l, n)
        b_lf = coef_re[1].reshape(shape)
        c_lf = coef_im[0].reshape(shape)
        Y0d, Ytd, Xtd = param.basis(np.zeros(1))
        self.delta_dc = 0.0 if spec.poles_at_one else 1.0
        self.Y0_dc, self.Yt_dc, self.Xt_dc = Y0d[0].real, Ytd[0].real, Xtd[:, 0, :].real
        # Between DC and the first grid point the controller's slow dynamics could still turn P~ by more
        # than the Re-condition allows (a change of winding number no grid point sees). Close the gap
        # with stability-only points below the grid, where G~ is extrapolated by its low-frequency
        # expansion Re G~ = a + b omega^2, Im G~ = c omega (G~ is analytic at z = 1).
        self.low_omega = omega[0] * np.geomspace(1e-3, 1.0, LOW_POINTS + 1)[:-1]
        wl = self.low_omega[None, None, :]
        self.Gt_low = self.Gt_dc[..., None] + b_lf[..., None] * wl**2 + 1j * c_lf[..., None] * wl  # (l, n, M)
        self.zi_low = np.exp(-1j * self.low_omega * frd.Ts)
        self.delta_low = (1 - self.zi_low) ** spec.poles_at_one

    def subset(self, actuators) -> tuple[int, ...]:
        if actuators is None:
            return tuple(range(self.n))
        return tuple(self.frd.channel_index(c) for c in actuators)

    def hinf_subsets(self) -> list[tuple[int, ...]]:
        """The actuator subsets (channel indices) the H-infinity constraints and objectives name, sorted:
        one loop each (a loop-gain bound, map L, names no loop)."""
        return sorted({self.subset(c.actuators) for c in self.spec.hinf + self.spec.hinf_objective if c.map != "L"})

    def P_dc_affine(self, A: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """P~ at z = 1 (real): P0 (l,), Pt (l, nt)."""
        P0 = np.full(self.l, self.delta_dc * self.Y0_dc)
        Pt = np.broadcast_to(self.delta_dc * self.Yt_dc, (self.l, self.nt)).copy()
        for j in A:
            Pt += self.Gt_dc[:, j, None] * self.Xt_dc[j][None, :]
        return P0, Pt

    def P_dc_at(self, theta: np.ndarray, A: tuple[int, ...], param: Parametrization | None = None) -> np.ndarray:
        """P~ at z = 1 (real) of ``theta`` (of ``param``, default this one), (l,)."""
        den, num = (param or self.param).polynomials(theta)
        P = np.full(self.l, self.delta_dc * den.sum())
        for j in A:
            P = P + self.Gt_dc[:, j] * num[j].sum()
        return P

    def P_low_at(self, theta: np.ndarray, A: tuple[int, ...], param: Parametrization | None = None) -> np.ndarray:
        """P~ at the stability-only points below the grid, (l, M)."""
        den, num = (param or self.param).polynomials(theta)
        P = np.broadcast_to(self.delta_low * np.polyval(den[::-1], self.zi_low), (self.l, self.low_omega.size)).copy()
        for j in A:
            P += self.Gt_low[:, j] * np.polyval(num[j][::-1], self.zi_low)[None]
        return P

    def polys_at(self, theta: np.ndarray, param: Parametrization | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Y (N,) and X (channels, N) on the grid (``param``: another parametrisation of theta).

        The last two evaluations are kept: the maps, levels and violation checks of one controller
        (and its reference) all need the same polynomials, on grids of up to 10^5-10^6 points."""
        param = param or self.param
        key = np.asarray(theta, dtype=float).tobytes()
        hit = self._polys_cache.get(key)
        if hit is not None and hit[0] is param:
            return hit[1], hit[2]
        den, num = param.polynomials(theta)
        Y = np.polyval(den[::-1], self.zi)
        X = np.stack([np.polyval(row[::-1], self.zi) for row in num])
        if len(self._polys_cache) >= 2:
            self._polys_cache.pop(next(iter(self._polys_cache)))
        self._polys_cache[key] = (param, Y, X)
        return Y, X

    def P_at(self, theta: np.ndarray, A: tuple[int, ...], param: Parametrization | None = None) -> np.ndarray:
        """P~ = Delta Y + sum_{j in A} G~_j X_j, (l, N)."""
        return self._P_of(*self.polys_at(theta, param), A)

    def N_at(self, theta: np.ndarray, m: str, channel, A: tuple[int, ...],
             param: Parametrization | None = None, output: str | None = None) -> np.ndarray:
        return self._N_of(*self.polys_at(theta, param), m, channel, A, output)

    def denominator_at(self, theta: np.ndarray, m: str, A: tuple[int, ...],
                       param: Parametrization | None = None) -> np.ndarray:
        """The denominator of map ``m``: P~, or Delta Y for the loop gain L, (l, N)."""
        return self._denominator_of(*self.polys_at(theta, param), m, A)

    # (the maps of polynomial values Y (..., N) and X (..., channels, N): one controller, or many at once
    # (leading axes, :meth:`levels_of`); results (..., l, N))
    def _shape(self, Y: np.ndarray) -> tuple[int, ...]:
        return Y.shape[:-1] + (self.l, self.N)

    def _P_of(self, Y: np.ndarray, X: np.ndarray, A: tuple[int, ...]) -> np.ndarray:
        P = np.broadcast_to(self.delta * Y[..., None, :], self._shape(Y)).copy()
        for j in A:
            P += self.Gt[:, j] * X[..., j, None, :]
        return P

    def _N_of(self, Y: np.ndarray, X: np.ndarray, m: str, channel, A: tuple[int, ...],
              output: str | None = None) -> np.ndarray:
        shape = self._shape(Y)
        Gz = self.Gt if output is None else self.Gz[output]
        if m == "S":
            N = np.broadcast_to(self.delta * Y[..., None, :], shape)
            if output is not None:  # Delta Y + sum_j (G~_j - G~_zj) X_j
                N = N + sum(((self.Gt[:, j] - Gz[:, j]) * X[..., j, None, :] for j in A), np.zeros(shape, complex))
            return N
        if m == "T":
            return sum((Gz[:, j] * X[..., j, None, :] for j in A), np.zeros(shape, complex))
        j = self.frd.channel_index(channel)
        if m == "U":
            return np.broadcast_to(self.delta * X[..., j, None, :], shape)
        if m == "L":
            return self.Gt[:, j] * X[..., j, None, :]
        return Gz[:, j] * X[..., j, None, :] if j in A else np.zeros(shape, complex)

    def _denominator_of(self, Y: np.ndarray, X: np.ndarray, m: str, A: tuple[int, ...]) -> np.ndarray:
        if m == "L":
            return np.broadcast_to(self.delta * Y[..., None, :], self._shape(Y))
        return self._P_of(Y, X, A)

    def map_at(self, theta: np.ndarray, m: str, channel=None, actuators=None,
               param: Parametrization | None = None, output: str | None = None) -> np.ndarray:
        """The closed-loop map (or the loop gain, ``L``) on the grid, (l, N) complex; ``output``: to that
        performance output (:attr:`frdsynth.frd.FRD.outputs`) instead of the measured one."""
        A = self.subset(actuators)
        return self.N_at(theta, m, channel, A, param, output) / self.denominator_at(theta, m, A, param)

    def spectrum(self, term: H2Term) -> np.ndarray:
        sp_ = self.spectra[term.spectrum] if isinstance(term.spectrum, str) else term.spectrum
        return np.sqrt(term.scale) * sp_.for_plants(self.l)

    def term_values(self, theta: np.ndarray, term: H2Term) -> np.ndarray:
        """||M D||_2^2 per plant (the trapezoid rule on the grid), shape (l,)."""
        H = self.map_at(theta, term.map, term.channel, term.actuators, output=term.output) * self.spectrum(term)
        return self.h2_factor * (np.abs(H) ** 2 @ self.trap)

    def objective_at(self, theta: np.ndarray) -> float:
        """The true objective (not the convex bound): the plant-averaged H2 terms plus, per H-infinity
        objective, its scale times its squared largest level."""
        h2 = sum(self.term_values(theta, t)[self.h2_index].mean() for t in self.spec.objective)
        return float(h2 + sum(v.value for v in self.objective_levels(theta)))

    def objective_levels(self, theta: np.ndarray) -> list[ObjectiveLevel]:
        """Every H-infinity objective's largest level on the grid, and where (:class:`ObjectiveLevel`)."""
        out = []
        for c in self.spec.hinf_objective:
            M = self.level(theta, c)
            i, k = np.unravel_index(np.argmax(M), M.shape)
            out.append(ObjectiveLevel(c.name, float(M[i, k]), float(self.frd.freq_hz[k]), self.frd.plant_names[i],
                                      c.scale))
        return out

    def numerator_channels(self, m: str, channel, A: tuple[int, ...]) -> tuple[int, ...]:
        """The acting channels whose G_j is in the numerator of map ``m`` (T: all of A; Y_j, L_j: j)."""
        if m == "T":
            return A
        if m in ("Y", "L"):
            j = self.frd.channel_index(channel)
            return (j,) if j in A or m == "L" else ()
        return ()

    @staticmethod
    def denominator_channels(m: str, A: tuple[int, ...]) -> tuple[int, ...]:
        """The channels whose G_j is in the denominator of map ``m``: P~'s acting ones (none for L)."""
        return () if m == "L" else A

    def level(self, theta: np.ndarray, c: HinfConstraint | HinfObjective,
              param: Parametrization | None = None) -> np.ndarray:
        """|W M| of one H-infinity constraint or objective, (l, N): the largest over the disks of
        uncertainty when the data carry them (module docstring), zero for plants it excludes."""
        return self._level_of(*self.polys_at(theta, param), c)

    def levels_of(self, den: np.ndarray, num: np.ndarray) -> np.ndarray:
        """The largest |W M| of every H-infinity constraint (:meth:`level`) for many controllers at once,
        given by their polynomials in z^-1 (fixed factors included, as :meth:`Parametrization.polynomials`
        gives them): ``den`` (k, p+1), ``num`` (k, channels, p+1); returns (k, constraints)."""
        V = self.zi[None, :] ** np.arange(den.shape[-1])[:, None]  # (p+1, N)
        Y, X = den @ V, num @ V
        dens: dict = {}  # the constraints of one actuator subset share their denominator
        return np.stack([self._level_of(Y, X, c, dens).max(axis=(-2, -1)) for c in self.spec.hinf], axis=-1) \
            if self.spec.hinf else np.zeros((den.shape[0], 0))

    def _level_of(self, Y: np.ndarray, X: np.ndarray, c: HinfConstraint | HinfObjective,
                  dens: dict | None = None) -> np.ndarray:
        """|W M| of ``c`` (:meth:`level`) for the polynomial values Y, X; ``dens``: the denominators'
        moduli (less their disks' radii) already computed for these Y, X, by map kind and actuator subset."""
        A = self.subset(c.actuators)
        W = c.weight.magnitude(self.frd.omega)
        if c.map == "S":  # Delta Y alone: the same for every plant, its modulus taken once
            N = np.abs(self.delta * Y)[..., None, :] * W
        else:
            N = np.abs(self._N_of(Y, X, c.map, c.channel, A)) * W
        ax = np.abs(X) if self.rho is not None else None
        if self.rho is not None:
            for j in self.numerator_channels(c.map, c.channel, A):
                N = N + W * self.rho[:, j] * ax[..., j, None, :]
        key = (c.map == "L", A)
        P = None if dens is None else dens.get(key)
        if P is None:
            P = np.abs(self._denominator_of(Y, X, c.map, A))
            if self.rho is not None:
                for j in self.denominator_channels(c.map, A):
                    P = P - self.rho[:, j] * ax[..., j, None, :]
            if dens is not None:
                dens[key] = P
        with np.errstate(divide="ignore", invalid="ignore"):
            M = N / P
        M[~(P > 0)] = np.inf  # (P <= 0 or not a number: as before, the same quotients where P > 0)
        if c.plants is not None:
            mask = np.zeros(self.l, bool)
            mask[list(c.plants)] = True
            M = np.where(mask[:, None], M, 0.0)
        return M

    def hinf_values(self, theta: np.ndarray, param: Parametrization | None = None) -> list[np.ndarray]:
        """|W M| per H-infinity constraint (:meth:`level`), each (l, N)."""
        return [self.level(theta, c, param) for c in self.spec.hinf]

    def robust_margin(self, theta: np.ndarray, A: tuple[int, ...], param: Parametrization | None = None) -> np.ndarray:
        """(|P~0| - sum_j rho~_j |X_j|) / |P~0| per plant and point (l, N): > 0 where no response within the
        disks of uncertainty moves P~ through 0 (1 without uncertainty)."""
        P = np.abs(self.P_at(theta, A, param))
        if self.rho is None:
            return np.ones_like(P)
        _, X = self.polys_at(theta, param)
        r = sum((self.rho[:, j] * np.abs(X[j])[None] for j in A), np.zeros_like(P))
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(P > 0, (P - r) / np.where(P > 0, P, 1.0), -np.inf)

    def group_values(self, theta: np.ndarray) -> list[GroupValue]:
        out = []
        f = self.frd.freq_hz
        for c, M in zip(self.spec.hinf, self.hinf_values(theta)):
            i, k = np.unravel_index(np.argmax(M), M.shape)
            out.append(GroupValue(c.name, "hinf", float(M[i, k]), 1.0, float(f[k]), int(i)))
        return out + self.h2_group_values(theta)

    def h2_group_values(self, theta: np.ndarray) -> list[GroupValue]:
        """The H2 constraints' entries of :meth:`group_values` (without the H-infinity levels' cost)."""
        out = []
        for h in self.spec.h2:
            v = sum(self.term_values(theta, t) for t in h.terms)[self.h2_index]
            if h.mode == "average":
                out.append(GroupValue(h.name, "h2", float(v.mean()), h.bound))
            else:
                i = int(np.argmax(v))
                out.append(GroupValue(h.name, "h2", float(v[i]), h.bound, plant=int(self.h2_index[i])))
        return out

    def reference_P(self, reference: "Reference | None", A: tuple[int, ...], m: str = "S") -> np.ndarray:
        """Pc (l, N) on this grid: the denominator of map ``m`` (P~; Delta Y for L) at the reference
        controller, or 1 (the plain form)."""
        if reference is None:
            return np.ones((self.l, self.N), complex)
        return self.denominator_at(reference.theta, m, A, reference.param)

    def violations(self, theta: np.ndarray, reference: "Reference | None",
                   param: Parametrization | None = None, hinf_relax=None, kappa=None) -> np.ndarray:
        """Indices of grid points where ``theta`` breaks an H-infinity bound (relaxed by ``hinf_relax``,
        derated by ``kappa``: one (N,) array per constraint or None) or the Re-condition Re(P~ conj Pc) > 0
        with respect to ``reference``."""
        bad = np.zeros(self.N, bool)
        n = len(self.spec.hinf)
        for M, gam, kap in zip(self.hinf_values(theta, param), hinf_relax or (1.0,) * n, kappa or (None,) * n):
            bad |= np.any(M >= gam * (1.0 if kap is None else kap), axis=0)
        for A in self.hinf_subsets():
            P = self.P_at(theta, A, param)
            bad |= np.any(np.real(P * np.conj(self.reference_P(reference, A))) <= 0, axis=0)
        return np.flatnonzero(bad)
