"""Specification + FRD + current controller -> structured conic problem (METHOD sections 3-5).

With Delta = (1 - z^-1)^r for the r known plant poles at z = 1, G~_j = Delta G_j and
P~ = Delta Y + sum_j G~_j X_j (affine in theta), every closed-loop map is N/P~ with an affine numerator
N (``S``: Delta Y, ``T``: sum G~_j X_j, ``U_j``: Delta X_j, ``Y_j``: G~_j X_j). With Pc the value of P~ at
a reference controller (the current one: phase-aligned form; Pc = 1: the paper's plain form):

* H-infinity, one 3-dimensional cone per plant and frequency:
  ``|W N| <= (1 - eps) Re(P~ conj(Pc)) / |Pc|``. It implies |W M| < 1 and Re(P~ conj Pc) > 0 on the grid,
  hence the winding-number stability argument of METHOD section 3. The margin is relative, so the current
  controller (|W Mc| <= 1 - eps) is feasible for the next linearisation.
* H2, one cone and one slack per plant, frequency and group of terms with the same actuators (the
  same P~): the rotated cone ``gamma * b >= sum_t |F_t|^2`` with F_t = D_t N_t / |Pc| and
  b = 2 Re(P~/Pc) - 1 <= |P~|^2/|Pc|^2, written as
  ``||(2 Re F_1, 2 Im F_1, ..., a gamma - c b)|| <= a gamma + c b`` (dimension 2 + 2T) with a c = 1
  balancing the two factors at the current point. gamma bounds |M D|^2 from above, the objective is the plant-averaged trapezoid rule of
  (Ts/pi) sum_k w_k gamma_k (METHOD section 5).

Below the grid: a DC row P~(z=1) >= dc_floor and stability-only cones Re(P~ conj Pc) >= 0 at points
down to 1e-3 of the first frequency, with G~ extrapolated by its low-frequency expansion (the rigid-body
pitfall, METHOD section 3). H2 constraints are linear rows over the slacks.

Everything is vectorised over plants and frequencies; the only loops are over constraint groups.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import ValidationError
from ..frd import FRD, Spectrum
from ..parametrization import Parametrization
from ..spec import H2Term, Spec
from .cones import ConicProblem, LinearBlock, PolyRows, SOCBlock

LOW_POINTS = 12
LOW_FIT = 8


def trapezoid_weights(omega: np.ndarray) -> np.ndarray:
    """w with sum_k w_k f(omega_k) = trapezoid rule of f over the grid (rad/s)."""
    d = np.diff(omega)
    w = np.zeros(omega.size)
    w[1:] += d / 2
    w[:-1] += d / 2
    return w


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
        Y, X = self.polys_at(theta, param)
        P = np.broadcast_to(self.delta * Y, (self.l, self.N)).copy()
        for j in A:
            P += self.Gt[:, j] * X[j][None]
        return P

    def N_at(self, theta: np.ndarray, m: str, channel, A: tuple[int, ...],
             param: Parametrization | None = None) -> np.ndarray:
        Y, X = self.polys_at(theta, param)
        if m == "S":
            return np.broadcast_to(self.delta * Y, (self.l, self.N))
        if m == "T":
            return sum((self.Gt[:, j] * X[j][None] for j in A), np.zeros((self.l, self.N), complex))
        j = self.frd.channel_index(channel)
        if m == "U":
            return np.broadcast_to(self.delta * X[j], (self.l, self.N))
        return self.Gt[:, j] * X[j][None] if j in A else np.zeros((self.l, self.N), complex)

    def map_at(self, theta: np.ndarray, m: str, channel=None, actuators=None,
               param: Parametrization | None = None) -> np.ndarray:
        """The closed-loop map on the grid, (l, N) complex."""
        A = self.subset(actuators)
        return self.N_at(theta, m, channel, A, param) / self.P_at(theta, A, param)

    def spectrum(self, term: H2Term) -> np.ndarray:
        sp_ = self.spectra[term.spectrum] if isinstance(term.spectrum, str) else term.spectrum
        return np.sqrt(term.scale) * sp_.for_plants(self.l)

    def term_values(self, theta: np.ndarray, term: H2Term) -> np.ndarray:
        """||M D||_2^2 per plant (the trapezoid rule on the grid), shape (l,)."""
        H = self.map_at(theta, term.map, term.channel, term.actuators) * self.spectrum(term)
        return self.h2_factor * (np.abs(H) ** 2 @ self.trap)

    def objective_at(self, theta: np.ndarray) -> float:
        """The true plant-averaged H2 objective (not the convex bound)."""
        return float(sum(self.term_values(theta, t).mean() for t in self.spec.objective))

    def hinf_values(self, theta: np.ndarray, param: Parametrization | None = None) -> list[np.ndarray]:
        """|W M| per H-infinity constraint, each (l, N) (zero for plants the constraint excludes)."""
        out = []
        for c in self.spec.hinf:
            M = np.abs(self.map_at(theta, c.map, c.channel, c.actuators, param)) * c.weight.magnitude(self.frd.omega)[None]
            if c.plants is not None:
                mask = np.zeros(self.l, bool)
                mask[list(c.plants)] = True
                M = np.where(mask[:, None], M, 0.0)
            out.append(M)
        return out

    def group_values(self, theta: np.ndarray) -> list[GroupValue]:
        out = []
        f = self.frd.freq_hz
        for c, M in zip(self.spec.hinf, self.hinf_values(theta)):
            i, k = np.unravel_index(np.argmax(M), M.shape)
            out.append(GroupValue(c.name, "hinf", float(M[i, k]), 1.0, float(f[k]), int(i)))
        for h in self.spec.h2:
            v = sum(self.term_values(theta, t) for t in h.terms)
            if h.mode == "average":
                out.append(GroupValue(h.name, "h2", float(v.mean()), h.bound))
            else:
                i = int(np.argmax(v))
                out.append(GroupValue(h.name, "h2", float(v[i]), h.bound, plant=i))
        return out

    def reference_P(self, reference: "Reference | None", A: tuple[int, ...]) -> np.ndarray:
        """Pc (l, N) on this grid: P~ of the reference controller, or 1 (the plain form)."""
        if reference is None:
            return np.ones((self.l, self.N), complex)
        return self.P_at(reference.theta, A, reference.param)

    def violations(self, theta: np.ndarray, reference: "Reference | None",
                   param: Parametrization | None = None, hinf_relax=None) -> np.ndarray:
        """Indices of grid points where ``theta`` breaks an H-infinity bound or the Re-condition
        Re(P~ conj Pc) > 0 with respect to ``reference``."""
        bad = np.zeros(self.N, bool)
        for M, gam in zip(self.hinf_values(theta, param), hinf_relax or (1.0,) * len(self.spec.hinf)):
            bad |= np.any(M >= gam, axis=0)
        for A in sorted({self.subset(c.actuators) for c in self.spec.hinf}):
            P = self.P_at(theta, A, param)
            bad |= np.any(np.real(P * np.conj(self.reference_P(reference, A))) <= 0, axis=0)
        return np.flatnonzero(bad)


class DesignData(Evaluator):
    """The design grid's affine pieces (independent of the current controller) and the conic problem.

    The affine maps are kept in the parametrisation's block form (``Parametrization.theta_blocks``): a
    map's coefficient of theta block beta is a complex number per plant and frequency times the block's
    monomials z^-(power + j), so every cone is stored as a few complex numbers per row
    (``problem.cones.PolyRows``), not n_theta reals."""

    def __init__(self, frd: FRD, spec: Spec, param: Parametrization, spectra: dict[str, Spectrum] | None = None):
        super().__init__(frd, spec, param, spectra)
        self.blocks = param.theta_blocks
        self.nb = len(self.blocks)
        self.fac = param.block_factors(self.zi)  # (nb, N)
        self.fac_low = param.block_factors(self.zi_low)  # (nb, M)
        self.Y0 = self.fac[0]  # the constant term of Y is its fixed factor

    # ------------------------------------------------------------ affine pieces, block form
    def _blocks(self, delta, fac, Gt, A, which: str, j: int | None = None) -> np.ndarray:
        """(l, P, nb) block coefficients of P~ (``which="P"``) or of a numerator (S, T, U, Y)."""
        l, P = Gt.shape[0], fac.shape[1]
        B = np.zeros((l, P, self.nb), complex)
        if which in ("P", "S"):
            B[:, :, 0] = (delta * fac[0])[None]
        for i in A if which in ("P", "T") else ():
            B[:, :, 1 + i] = Gt[:, i] * fac[1 + i][None]
        if which == "U":
            B[:, :, 1 + j] = (delta * fac[1 + j])[None]
        if which == "Y":
            B[:, :, 1 + j] = Gt[:, j] * fac[1 + j][None]
        return B

    def P_blocks(self, A: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """P~ on the grid: constant part P0 (l, N) and block coefficients (l, N, nb)."""
        return (np.broadcast_to(self.delta * self.Y0, (self.l, self.N)),
                self._blocks(self.delta, self.fac, self.Gt, A, "P"))

    def N_blocks(self, m: str, channel: str | None, A: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Numerator of map ``m``: constant part N0 (l, N) and block coefficients (l, N, nb)."""
        l, N = self.l, self.N
        if m == "S":
            return np.broadcast_to(self.delta * self.Y0, (l, N)), self._blocks(self.delta, self.fac, self.Gt, A, "S")
        if m == "T":
            return np.zeros((l, N), complex), self._blocks(self.delta, self.fac, self.Gt, A, "T")
        j = self.frd.channel_index(channel)
        if m == "U":
            return np.zeros((l, N), complex), self._blocks(self.delta, self.fac, self.Gt, A, "U", j)
        if j not in A:
            raise ValidationError(f"map Y_{channel} with {channel!r} not among the acting actuators")
        return np.zeros((l, N), complex), self._blocks(self.delta, self.fac, self.Gt, A, "Y", j)

    def P_affine(self, A: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """P~ = P0 + Pt theta on the grid, dense: P0 (l, N), Pt (l, N, n_theta) (for checks)."""
        P0, Pb = self.P_blocks(A)
        Pt = np.zeros((self.l, self.N, self.nt), complex)
        for b, (start, length, power) in enumerate(self.blocks):
            mono = self.zi[:, None] ** (power + np.arange(length))[None, :]
            Pt[:, :, start : start + length] = Pb[:, :, b, None] * mono[None]
        return np.array(P0), Pt

    def _poly(self, z, point, C) -> PolyRows:
        return PolyRows(z, point, np.ascontiguousarray(C))

    # ------------------------------------------------------------ the conic problem
    def problem(self, reference: "Reference | None" = None, *,
                with_objective: bool = True, with_h2_constraints: bool = True,
                hinf_relax: tuple[float, ...] | None = None) -> ConicProblem:
        """The SOCP linearised at ``reference`` (the current controller: phase-aligned form; a controller
        of another parametrisation; or None: the plain form, Pc = 1). ``hinf_relax``: one factor
        gamma >= 1 per H-infinity constraint, relaxing it to ||W M|| < gamma (the initial phase)."""
        eps = self.spec.margin
        l, N, nb, nt = self.l, self.N, self.nb, self.nt
        plant_tag = np.repeat(np.arange(l), N)
        freq_tag = np.tile(np.arange(N), l)
        Pc_cache: dict = {}

        def Pc(A):
            if A not in Pc_cache:
                Pc_cache[A] = self.reference_P(reference, A)
            return Pc_cache[A]

        soc: list[SOCBlock] = []
        relax = hinf_relax or (1.0,) * len(self.spec.hinf)
        for c, gam in zip(self.spec.hinf, relax):
            A = self.subset(c.actuators)
            P0, Pb = self.P_blocks(A)
            pc = Pc(A)
            u = np.conj(pc) / np.abs(pc)
            N0, Nb = self.N_blocks(c.map, c.channel, A)
            W = c.weight.magnitude(self.frd.omega)[None, :] / gam
            plants = np.array(c.plants if c.plants is not None else range(l))
            h = np.stack([(1 - eps) * np.real(u * P0), np.real(W * N0), np.imag(W * N0)], axis=-1)
            # G rows -(1-eps) Re(u P~), -Re(W N), -Im(W N) = -Re(-i W N)
            C = np.stack([-(1 - eps) * u[..., None] * Pb, -W[..., None] * Nb, 1j * W[..., None] * Nb], axis=2)
            soc.append(SOCBlock(
                c.name, None,
                np.ascontiguousarray(h[plants].reshape(-1, 3)),
                plant=np.repeat(plants, N), freq_index=np.tile(np.arange(N), plants.size),
                poly=self._poly(self.zi, np.tile(np.arange(N), plants.size), C[plants].reshape(-1, 3, nb)),
            ))

        for A in sorted({self.subset(c.actuators) for c in self.spec.hinf}):
            Pb = self._blocks(self.delta_low, self.fac_low, self.Gt_low, A, "P")
            M = self.low_omega.size
            P0 = np.broadcast_to(self.delta_low * self.fac_low[0], (l, M))
            pc = np.ones_like(P0) if reference is None else self.P_low_at(reference.theta, A, reference.param)
            u = np.conj(pc) / np.abs(pc)
            h = np.zeros((l, M, 3))
            h[..., 0] = np.real(u * P0)
            C = np.zeros((l, M, 3, nb), complex)
            C[..., 0, :] = -u[..., None] * Pb
            names = "+".join(self.frd.channel_names[j] for j in A)
            soc.append(SOCBlock(
                f"stability below the grid [{names}]", None, h.reshape(-1, 3),
                plant=np.repeat(np.arange(l), M), freq_index=np.zeros(l * M, int),
                poly=self._poly(self.zi_low, np.tile(np.arange(M), l), C.reshape(-1, 3, nb)),
            ))

        n_gamma = 0
        c_gamma_parts: list[np.ndarray] = []
        base = self.h2_factor * self.trap  # (N,)

        def h2_block(terms: list[H2Term], name: str) -> tuple[SOCBlock, np.ndarray]:
            """One rotated cone per plant and frequency for terms sharing the actuator set (so the
            denominator P~): gamma b >= sum_t |F_t|^2, i.e. ||(2 F_1, ..., 2 F_T, a gamma - c b)||
            <= a gamma + c b, dimension 2 + 2T. Equivalent to one cone and slack per term (the terms
            of a sum carry the same weights), with fewer cones and slacks."""
            nonlocal n_gamma
            A = self.subset(terms[0].actuators)
            P0, Pb = self.P_blocks(A)
            pc = Pc(A)
            inv_pc = 1.0 / pc
            T = len(terms)
            d = 2 + 2 * T
            h = np.empty((l, N, d))
            C = np.empty((l, N, d, nb), complex)
            mag2 = np.zeros((l, N))
            dd2 = np.zeros((l, N))
            for i, term in enumerate(terms):
                N0, Nb = self.N_blocks(term.map, term.channel, A)
                D = self.spectrum(term)
                Fs = D / np.abs(pc)  # F' = D N / |Pc|
                F0 = Fs * N0
                h[..., 1 + 2 * i] = 2 * np.real(F0)
                h[..., 2 + 2 * i] = 2 * np.imag(F0)
                FC = (2 * Fs)[..., None] * Nb
                # G rows -2 Re F_theta, -2 Im F_theta = -Re(-i 2 F_theta)
                C[..., 1 + 2 * i, :] = -FC
                C[..., 2 + 2 * i, :] = 1j * FC
                # balance the rotated cone at the reference: |F'| there is |D N/Pc| ~ |D M|
                M_ref = 1.0 if reference is None else np.abs(
                    self.map_at(reference.theta, term.map, term.channel, term.actuators, reference.param))
                mag2 = mag2 + (D * M_ref) ** 2
                dd2 = dd2 + D**2
            est = mag2 + 1e-6 * mag2.max(initial=0.0) + 1e-12 * dd2 + 1e-300
            a = 1.0 / np.sqrt(est)
            cc = np.sqrt(est)
            b0 = 2 * np.real(inv_pc * P0) - 1
            h[..., 0] = cc * b0
            h[..., d - 1] = -cc * b0
            # G rows -cc b_theta (first), +cc b_theta (last) with b_theta = 2 Re(P~_theta / Pc)
            bC = (2 * cc * inv_pc)[..., None] * Pb
            C[..., 0, :] = -bC
            C[..., d - 1, :] = bC
            g = np.zeros((l, N, d))
            g[..., 0] = -a
            g[..., d - 1] = -a
            idx = n_gamma + np.arange(l * N)
            n_gamma += l * N
            blk = SOCBlock(
                name, None,
                np.ascontiguousarray(h.reshape(-1, d)),
                gamma_index=idx,
                g=np.ascontiguousarray(g.reshape(-1, d)),
                plant=plant_tag, freq_index=freq_tag,
                poly=self._poly(self.zi, freq_tag, C.reshape(-1, d, nb)),
            )
            return blk, idx

        def by_actuators(terms) -> list[list[H2Term]]:
            groups: dict = {}
            for t in terms:
                groups.setdefault(self.subset(t.actuators), []).append(t)
            return list(groups.values())

        if with_objective:
            for ts in by_actuators(self.spec.objective):
                blk, idx = h2_block(ts, "H2 objective " + " + ".join(t.label for t in ts))
                soc.append(blk)
                c_gamma_parts.append((idx, np.tile(base, l) / l))
        linear: list[tuple] = []
        if with_h2_constraints:
            for hc in self.spec.h2:
                rows = []
                for ts in by_actuators(hc.terms):
                    blk, idx = h2_block(ts, f"{hc.name}: " + " + ".join(t.label for t in ts))
                    soc.append(blk)
                    rows.append(idx)
                linear.append((hc, rows))

        c_gamma = np.zeros(n_gamma)
        for idx, coef in c_gamma_parts:
            c_gamma[idx] = coef
        lin_blocks = []
        for A in sorted({self.subset(c.actuators) for c in self.spec.hinf}):
            P0, Pt = self.P_dc_affine(A)
            # P~(1) >= dc_floor: the same absolute bound in every step, so the current controller stays
            # feasible and the bound cannot shrink from step to step; a reference with a smaller (positive)
            # P~(1), a low-gain start, sets the floor at half its own value so that it stays feasible too.
            floor = np.full(l, self.spec.dc_floor)
            if reference is not None:
                pc1 = self.P_dc_at(reference.theta, A, reference.param)
                floor = np.where((pc1 > 0) & (pc1 < 2 * floor), pc1 / 2, floor)
            names = "+".join(self.frd.channel_names[j] for j in A)
            lin_blocks.append(LinearBlock(
                f"DC sign [{names}]", -Pt, sp.csr_matrix((l, n_gamma)), P0 - floor, "nonneg"))

        for hc, rows in linear:
            idx = np.concatenate(rows)
            w = np.tile(np.tile(base, l), len(rows))
            plant = np.tile(plant_tag, len(rows))
            if hc.mode == "average":
                Gg = sp.csr_matrix((w / l, (np.zeros(idx.size, int), idx)), shape=(1, n_gamma))
                h = np.array([hc.bound])
            else:
                Gg = sp.csr_matrix((w, (plant, idx)), shape=(l, n_gamma))
                h = np.full(l, hc.bound)
            lin_blocks.append(LinearBlock(hc.name, np.zeros((h.size, nt)), Gg, h, "nonneg"))
        return ConicProblem(np.zeros(nt), c_gamma, tuple(soc), tuple(lin_blocks), self.param.theta_names,
                           self.blocks)
