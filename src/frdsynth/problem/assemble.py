"""Specification + FRD + current controller -> structured conic problem (METHOD sections 3-5).

With Delta = (1 - z^-1)^r for the r known plant poles at z = 1, G~_j = Delta G_j and
P~ = Delta Y + sum_j G~_j X_j (affine in theta), every closed-loop map is N/P~ with an affine numerator
N (``S``: Delta Y, ``T``: sum G~_j X_j, ``U_j``: Delta X_j, ``Y_j``: G~_j X_j). With Pc the value of P~ at
a reference controller (the current one: phase-aligned form; Pc = 1: the paper's plain form):

* H-infinity, one cone per plant and frequency (``GroupForm``: linear form):
  ``|W N| <= (1 - eps) Re(P~ conj(Pc)) / |Pc|``. It implies |W M| < 1 and Re(P~ conj Pc) > 0 on the grid,
  hence the winding-number stability argument of METHOD section 3. The margin is relative, so the current
  controller (|W Mc| <= 1 - eps) is feasible for the next linearisation.
* H-infinity in epigraph form (a group's level as a variable: phase 1 and H-infinity objectives): one
  more theta block t (length 1, power 0) and one rotated cone per point, ``t b >= |W N / Pc|^2`` with
  b = 2 Re(P~/Pc) - 1 <= |P~/Pc|^2, so that t bounds the squared level |W M|^2 from above and the current
  controller is feasible with t = its own largest squared level (the convex-concave procedure: the true
  level never increases over the linearisations).
* Disks of uncertainty (data with a std, ``docs/uncertainty.md``): with rho~_j = |Delta| k std_j the
  linear form becomes |W N0| + sum_j c_j |X_j| <= (1 - eps) Re(P~0 conj Pc)/|Pc| with c_j = rho~_j
  (+ |W| rho~_j when G_j is in the numerator), for every G in the disks. The sum of norms is one cone by
  Cauchy-Schwarz, |a_0| + sum_i |a_i| <= ||(a_0/sqrt(l_0), a_1/sqrt(l_1), ...)|| for any l_i > 0 summing to
  1, with equality when l_i is proportional to |a_i|: the l_i are taken at the reference controller, so
  the cone is tangent there (exact at the current controller, which stays feasible) and conservative
  elsewhere. Dimension 1 + 2 (1 + channels).
* H2, one cone and one slack per plant, frequency and group of terms with the same actuators (the
  same P~): the rotated cone ``gamma * b >= sum_t |F_t|^2`` with F_t = D_t N_t / |Pc| (terms with the
  same numerator N share one F, D^2 the sum of their D_t^2) and
  b = 2 Re(P~/Pc) - 1 <= |P~|^2/|Pc|^2, written as
  ``||(2 Re F_1, 2 Im F_1, ..., a gamma - c b)|| <= a gamma + c b`` (dimension 2 + 2T) with a c = 1
  balancing the two factors at the current point. gamma bounds |M D|^2 from above, the objective is the
  plant-averaged trapezoid rule of (Ts/pi) sum_k w_k gamma_k (METHOD section 5).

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
from ..maps import Evaluator, Reference
from ..parametrization import Parametrization
from ..spec import H2Term, HinfConstraint, HinfObjective, Spec
from .cones import ConicProblem, LinearBlock, PolyRows, SOCBlock

LAMBDA_FLOOR = 1e-3  # smallest share of a term in the tangent Cauchy-Schwarz split (module docstring)


@dataclass(frozen=True)
class Epigraph:
    """An epigraph variable t >= |W M|^2 at every point of its group (a theta block of its own).

    ``weight``: its objective coefficient; ``current``: t at the reference (the reference's largest squared
    level), which balances the rotated cones and is feasible; ``floor``: t >= floor (phase 1 does not push a
    group below its bound); ``cap``: t <= cap (with uncertainty the disk bound is safe only while t does
    not exceed the reference's value)."""

    name: str
    weight: float
    current: float
    floor: float = 0.0
    cap: float | None = None


@dataclass(frozen=True)
class GroupForm:
    """How one H-infinity constraint enters the problem: the linear form relaxed to ||W M|| < ``relax``,
    or, with ``epigraph`` (an index into the problem's epigraph variables), the epigraph form. ``kappa``
    (N,) in (0, 1] keeps the level below ``kappa`` times the bound at each design point (what the
    verification's between-points estimate needs); ``active`` (l, N) bool selects the cones that are in
    the problem (a working set; None: all)."""

    relax: float = 1.0
    epigraph: int | None = None
    kappa: np.ndarray | None = None
    active: np.ndarray | None = None

class DesignData(Evaluator):
    """The design grid's affine pieces (independent of the current controller) and the conic problem.

    The affine maps are kept in the parametrisation's block form (``Parametrization.theta_blocks``): a
    map's coefficient of theta block beta is a complex number per plant and frequency times the block's
    monomials z^-(power + j), so every cone is stored as a few complex numbers per row
    (``problem.cones.PolyRows``), not n_theta reals. Epigraph variables are theta blocks of length 1 and
    power 0 after the controller's."""

    def __init__(self, frd: FRD, spec: Spec, param: Parametrization, spectra: dict[str, Spectrum] | None = None):
        super().__init__(frd, spec, param, spectra)
        self.blocks = param.theta_blocks
        self.nb = len(self.blocks)
        self.fac = param.block_factors(self.zi)  # (nb, N)
        self.fac_low = param.block_factors(self.zi_low)  # (nb, M)
        self.Y0 = self.fac[0]  # the constant term of Y is its fixed factor

    # ------------------------------------------------------------ affine pieces, block form
    def _blocks(self, delta, fac, Gt, A, which: str, j: int | None = None, nbt: int | None = None) -> np.ndarray:
        """(l, P, nbt) block coefficients of P~ (``which="P"``) or of a numerator (S, T, U, Y); ``nbt``
        (default ``nb``) leaves room for epigraph blocks (zero here)."""
        l, P = Gt.shape[0], fac.shape[1]
        B = np.zeros((l, P, nbt or self.nb), complex)
        if which in ("P", "S"):
            B[:, :, 0] = (delta * fac[0])[None]
        for i in A if which in ("P", "T") else ():
            B[:, :, 1 + i] = Gt[:, i] * fac[1 + i][None]
        if which == "U":
            B[:, :, 1 + j] = (delta * fac[1 + j])[None]
        if which == "Y":
            B[:, :, 1 + j] = Gt[:, j] * fac[1 + j][None]
        return B

    def P_blocks(self, A: tuple[int, ...], nbt: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """P~ on the grid: constant part P0 (l, N) and block coefficients (l, N, nbt)."""
        return (np.broadcast_to(self.delta * self.Y0, (self.l, self.N)),
                self._blocks(self.delta, self.fac, self.Gt, A, "P", nbt=nbt))

    def N_blocks(self, m: str, channel: str | None, A: tuple[int, ...],
                 nbt: int | None = None, output: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Numerator of map ``m`` (to the performance output ``output``, default the measured one):
        constant part N0 (l, N) and block coefficients (l, N, nbt)."""
        l, N = self.l, self.N
        Gz = self.Gt if output is None else self.Gz[output]
        if m == "S":
            B = self._blocks(self.delta, self.fac, self.Gt, A, "S", nbt=nbt)
            if output is not None:  # + sum_j (G~_j - G~_zj) X_j
                B += self._blocks(self.delta, self.fac, self.Gt - Gz, A, "T", nbt=nbt)
            return np.broadcast_to(self.delta * self.Y0, (l, N)), B
        if m == "T":
            return np.zeros((l, N), complex), self._blocks(self.delta, self.fac, Gz, A, "T", nbt=nbt)
        j = self.frd.channel_index(channel)
        if m == "U":
            return np.zeros((l, N), complex), self._blocks(self.delta, self.fac, self.Gt, A, "U", j, nbt=nbt)
        if j not in A:
            raise ValidationError(f"map Y_{channel} with {channel!r} not among the acting actuators")
        return np.zeros((l, N), complex), self._blocks(self.delta, self.fac, Gz, A, "Y", j, nbt=nbt)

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
                hinf_relax: tuple[float, ...] | None = None, forms: tuple[GroupForm, ...] | None = None,
                phase1: dict[int, Epigraph] | None = None, objective_weight: float = 1.0) -> ConicProblem:
        """The SOCP linearised at ``reference`` (the current controller: phase-aligned form; a controller
        of another parametrisation; or None: the plain form, Pc = 1).

        ``hinf_relax``: one factor >= 1 per H-infinity constraint, relaxing it to ||W M|| < factor;
        ``forms``: one :class:`GroupForm` per H-infinity constraint instead (relaxation, derating,
        working set); ``phase1``: constraint index -> :class:`Epigraph`: those constraints in epigraph
        form, their epigraph variables minimised (weight / current each). With ``with_objective`` the
        spec's H-infinity objectives are epigraph variables too, weighted by their scale; without it, their
        loops' Re-condition alone (``Spec.objective_loops``). The decision
        vector is (controller theta, epigraph variables); ``ConicProblem.theta_names`` names them.
        ``objective_weight`` multiplies the spec's objective (phase 1 keeps it small beside its levels)."""
        if forms is None:
            forms = tuple(GroupForm(relax=g) for g in (hinf_relax or (1.0,) * len(self.spec.hinf)))
        epis: list[Epigraph] = []
        groups: list[tuple] = []  # (group, form) of every H-infinity cone block
        for i, (c, form) in enumerate(zip(self.spec.hinf, forms)):
            if phase1 and i in phase1:
                form = GroupForm(epigraph=len(epis), kappa=form.kappa, active=form.active)
                epis.append(phase1[i])
            groups.append((c, form))
        if with_objective:
            for c in self.spec.hinf_objective:
                cur = max(float(self.level(reference.theta, c, reference.param).max()), 1e-12) ** 2 \
                    if reference is not None else 1.0
                groups.append((c, GroupForm(epigraph=len(epis))))
                epis.append(Epigraph(f"t:{c.name}", objective_weight * c.scale, cur,
                                     cap=cur if self.rho is not None else None))
        else:
            # without the objective its loops must still stay stable (a spec may have no constraint at all)
            groups += [(c, GroupForm()) for c in self.spec.objective_loops]
        nbt = self.nb + len(epis)
        Pc_cache: dict = {}

        def Pc(A, m="S"):
            key = (A, m == "L")
            if key not in Pc_cache:
                Pc_cache[key] = self.reference_P(reference, A, m)
            return Pc_cache[key]

        soc = [self._hinf_block(c, form, Pc(self.subset(c.actuators), c.map), reference, nbt,
                                None if form.epigraph is None else epis[form.epigraph]) for c, form in groups]
        soc += [self._low_block(A, reference, nbt) for A in self.hinf_subsets()]
        l2 = self.h2_index.size
        base = np.tile(self.h2_factor * self.trap, l2)  # trapezoid weights per cone of an H2 block
        n_gamma = 0
        c_gamma_parts = []
        h2_rows: list[tuple] = []
        for kind, h2groups in (("objective", [(None, self.spec.objective)] if with_objective else []),
                               ("constraint", [(hc, hc.terms) for hc in self.spec.h2] if with_h2_constraints else [])):
            for hc, terms in h2groups:
                rows = []
                for ts in self._by_actuators(terms):
                    name = ("H2 objective " if hc is None else f"{hc.name}: ") + " + ".join(t.label for t in ts)
                    blk = self._h2_block(ts, name, Pc(self.subset(ts[0].actuators)), reference, n_gamma, nbt)
                    n_gamma += blk.count
                    soc.append(blk)
                    rows.append(blk.gamma_index)
                    if hc is None:
                        c_gamma_parts.append((blk.gamma_index, objective_weight * base / l2))
                if hc is not None:
                    h2_rows.append((hc, rows))
        c_gamma = np.zeros(n_gamma)
        for idx, coef in c_gamma_parts:
            c_gamma[idx] = coef
        ntt = self.nt + len(epis)
        lin_blocks = [self._dc_block(A, reference, n_gamma, ntt) for A in self.hinf_subsets()]
        lin_blocks += [self._h2_constraint_block(hc, rows, base, n_gamma, ntt) for hc, rows in h2_rows]
        lin_blocks += self._epigraph_rows(epis, n_gamma)
        c_theta = np.zeros(ntt)
        for e, ep in enumerate(epis):
            # phase 1: the sum of the levels relative to the current ones; objectives: their scale
            c_theta[self.nt + e] = ep.weight
        blocks = self.blocks + tuple((self.nt + e, 1, 0) for e in range(len(epis)))
        names = self.param.theta_names + tuple(ep.name for ep in epis)
        return ConicProblem(c_theta, c_gamma, tuple(soc), tuple(lin_blocks), names, blocks)

    def _by_actuators(self, terms) -> list[list[H2Term]]:
        groups: dict = {}
        for t in terms:
            groups.setdefault(self.subset(t.actuators), []).append(t)
        return list(groups.values())

    def _uncertain_terms(self, c, A: tuple[int, ...], W: np.ndarray, s_ref) -> list[tuple[int, np.ndarray]]:
        """The terms c_j |X_j| of the disks of uncertainty (module docstring) as (channel j, c_j (l, N));
        ``s_ref`` (1, N) multiplies the denominator's part (the level it is compared with)."""
        if self.rho is None:
            return []
        num = self.numerator_channels(c.map, c.channel, A)
        den = self.denominator_channels(c.map, A)
        return [(j, (s_ref * self.rho[:, j] if j in den else 0.0) + (W * self.rho[:, j] if j in num else 0.0))
                for j in sorted(set(num) | set(den))]

    def _hinf_block(self, c: HinfConstraint | HinfObjective, form: GroupForm, pc: np.ndarray, reference, nbt: int,
                    epi: Epigraph | None) -> SOCBlock:
        """One cone per plant and (active) frequency of an H-infinity group (module docstring)."""
        eps, l, N = self.spec.margin, self.l, self.N
        A = self.subset(c.actuators)
        # the denominator: P~, or Delta Y for the loop gain L (whose numerator G~_j X_j has every channel)
        P0, Pb = self.N_blocks("S", None, A, nbt) if c.map == "L" else self.P_blocks(A, nbt)
        N0, Nb = self.N_blocks("Y" if c.map == "L" else c.map, c.channel,
                               tuple(range(self.n)) if c.map == "L" else A, nbt)
        kappa = np.ones(N) if form.kappa is None else form.kappa
        W = c.weight.magnitude(self.frd.omega)[None, :] / (form.relax if epi is None else 1.0)
        # the factor of the disks' part of the denominator, moved to the left: level <= (1 - eps) kappa in
        # the linear form, level <= sqrt(t) kappa with sqrt(t) <= sqrt(current) in the epigraph form (the
        # rows there are divided by kappa)
        s_ref = ((1 - eps) if epi is None else np.sqrt(epi.current)) * kappa[None]
        terms = [(W * N0, W[..., None] * Nb)]
        unc = self._uncertain_terms(c, A, W, s_ref)
        for j, coef in unc:
            B = np.zeros((l, N, nbt), complex)
            B[:, :, 1 + j] = coef * self.fac[1 + j][None]
            terms.append((np.zeros((l, N), complex), B))
        if unc:
            # the tangent split of the sum of norms (module docstring), at the reference's values
            if reference is None:
                lam = np.full((len(terms), l, N), 1.0 / len(terms))
            else:
                _, Xr = self.polys_at(reference.theta, reference.param)
                mags = np.stack([np.abs(W * self.N_at(reference.theta, c.map, c.channel, A, reference.param))]
                                + [coef * np.abs(Xr[j])[None] for j, coef in unc])
                total = mags.sum(axis=0)
                lam = np.maximum(mags, LAMBDA_FLOOR * total[None]) + 1e-300
                lam = lam / lam.sum(axis=0, keepdims=True)
            terms = [(T0 / np.sqrt(lm), Tb / np.sqrt(lm)[..., None]) for (T0, Tb), lm in zip(terms, lam)]
        u = np.conj(pc) / np.abs(pc)
        plants = np.array(c.plants if c.plants is not None else range(l))
        if epi is None:
            rows_h = [(1 - eps) * kappa[None] * np.real(u * P0)]
            rows_C = [-(1 - eps) * (kappa[None] * u)[..., None] * Pb]
            for T0, Tb in terms:
                # G rows -Re(T), -Im(T) = -Re(-i T)
                rows_h += [np.real(T0), np.imag(T0)]
                rows_C += [-Tb, 1j * Tb]
        else:
            # t b >= sum_i |F_i|^2 (F_i = T_i / (kappa |Pc|), b = 2 Re(P~/Pc) - 1):
            # ||(2 F, a t - cc b)|| <= a t + cc b with a = 1/sqrt(current), cc = sqrt(current)
            e_col = self.nb + form.epigraph
            a, cc = 1.0 / np.sqrt(epi.current), np.sqrt(epi.current)
            inv_pc = 1.0 / pc
            b0 = 2 * np.real(inv_pc * P0) - 1
            bC = (2 * cc * inv_pc)[..., None] * Pb
            scale = 2.0 / (kappa[None] * np.abs(pc))
            rows_h = [cc * b0]
            first = -bC.copy()
            first[..., e_col] -= a
            rows_C = [first]
            for T0, Tb in terms:
                rows_h += [scale * np.real(T0), scale * np.imag(T0)]
                rows_C += [-scale[..., None] * Tb, 1j * scale[..., None] * Tb]
            last = bC.copy()
            last[..., e_col] -= a
            rows_h.append(-cc * b0)
            rows_C.append(last)
        h = np.stack(rows_h, axis=-1)
        C = np.stack(rows_C, axis=2)
        d = h.shape[-1]
        sel = np.zeros((l, N), bool)
        sel[plants] = True
        if form.active is not None:
            sel &= form.active
        if c.map == "L":
            # a loop-gain bound has no stability role: no cone where it does not apply
            sel &= (W > 0)
        pi, ki = np.nonzero(sel)
        return SOCBlock(
            c.name, None,
            np.ascontiguousarray(h[pi, ki].reshape(-1, d)),
            plant=pi, freq_index=ki,
            poly=self._poly(self.zi, ki, C[pi, ki].reshape(-1, d, nbt)),
        )

    def _low_block(self, A: tuple[int, ...], reference, nbt: int) -> SOCBlock:
        """Stability-only cones Re(P~ conj Pc) >= 0 below the grid, G~ from its low-frequency expansion."""
        l = self.l
        Pb = self._blocks(self.delta_low, self.fac_low, self.Gt_low, A, "P", nbt=nbt)
        M = self.low_omega.size
        P0 = np.broadcast_to(self.delta_low * self.fac_low[0], (l, M))
        pc = np.ones_like(P0) if reference is None else self.P_low_at(reference.theta, A, reference.param)
        u = np.conj(pc) / np.abs(pc)
        h = np.zeros((l, M, 3))
        h[..., 0] = np.real(u * P0)
        C = np.zeros((l, M, 3, nbt), complex)
        C[..., 0, :] = -u[..., None] * Pb
        names = "+".join(self.frd.channel_names[j] for j in A)
        return SOCBlock(
            f"stability below the grid [{names}]", None, h.reshape(-1, 3),
            plant=np.repeat(np.arange(l), M), freq_index=np.zeros(l * M, int),
            poly=self._poly(self.zi_low, np.tile(np.arange(M), l), C.reshape(-1, 3, nbt)),
        )

    def _h2_block(self, terms: list[H2Term], name: str, pc: np.ndarray, reference, gamma_offset: int,
                  nbt: int) -> SOCBlock:
        """One rotated cone per plant and frequency for terms sharing the actuator set (so the
        denominator P~): gamma b >= sum_t |F_t|^2, i.e. ||(2 F_1, ..., 2 F_T, a gamma - c b)||
        <= a gamma + c b, dimension 2 + 2T, its slacks numbered from ``gamma_offset``. Equivalent to one
        cone and slack per term (the terms of a sum carry the same weights), with fewer cones and slacks."""
        pl = self.h2_index  # the plants the H2 terms are about (Spec.h2_plants)
        l, N = pl.size, self.N
        A = self.subset(terms[0].actuators)
        P0, Pb = self.P_blocks(A, nbt)
        P0, Pb, pc = P0[pl], Pb[pl], pc[pl]
        inv_pc = 1.0 / pc
        # terms of one numerator (map, channel, output) share F up to their spectra: sum_t |D_t N|^2 =
        # (sum_t D_t^2) |N|^2, one pair of rows with D = sqrt(sum_t D_t^2) (exact; the intersample terms
        # of a benchmark design put d_p and d_f on each output's S)
        numerators: dict = {}
        for term in terms:
            key = (term.map, term.channel, term.output)
            numerators[key] = numerators.get(key, 0.0) + self.spectrum(term)[pl] ** 2
        T = len(numerators)
        d = 2 + 2 * T
        h = np.empty((l, N, d))
        C = np.empty((l, N, d, nbt), complex)
        mag2 = np.zeros((l, N))
        dd2 = np.zeros((l, N))
        for i, ((m, channel, output), D2) in enumerate(numerators.items()):
            N0, Nb = self.N_blocks(m, channel, A, nbt, output)
            N0, Nb = N0[pl], Nb[pl]
            D = np.sqrt(D2)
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
                self.map_at(reference.theta, m, channel, terms[0].actuators, reference.param, output))[pl]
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
        freq_tag = np.tile(np.arange(N), l)
        return SOCBlock(
            name, None,
            np.ascontiguousarray(h.reshape(-1, d)),
            gamma_index=gamma_offset + np.arange(l * N),
            g=np.ascontiguousarray(g.reshape(-1, d)),
            plant=np.repeat(pl, N), freq_index=freq_tag,
            poly=self._poly(self.zi, freq_tag, C.reshape(-1, d, nbt)),
        )

    def _dc_block(self, A: tuple[int, ...], reference, n_gamma: int, ntt: int) -> LinearBlock:
        """P~(1) >= dc_floor: the same absolute bound in every step, so the current controller stays
        feasible and the bound cannot shrink from step to step; a reference with a smaller (positive)
        P~(1), a low-gain start, sets the floor at half its own value so that it stays feasible too."""
        P0, Pt = self.P_dc_affine(A)
        floor = np.full(self.l, self.spec.dc_floor)
        if reference is not None:
            pc1 = self.P_dc_at(reference.theta, A, reference.param)
            floor = np.where((pc1 > 0) & (pc1 < 2 * floor), pc1 / 2, floor)
        names = "+".join(self.frd.channel_names[j] for j in A)
        G = np.zeros((self.l, ntt))
        G[:, : self.nt] = -Pt
        return LinearBlock(f"DC sign [{names}]", G, sp.csr_matrix((self.l, n_gamma)), P0 - floor, "nonneg")

    def _h2_constraint_block(self, hc, rows: list[np.ndarray], base: np.ndarray, n_gamma: int,
                             ntt: int) -> LinearBlock:
        """The H2 bound as linear rows over its slacks: the plant average (one row) or each plant (of the
        plants the H2 terms are about)."""
        l = self.h2_index.size
        idx = np.concatenate(rows)
        w = np.tile(base, len(rows))
        plant = np.tile(np.repeat(np.arange(l), self.N), len(rows))
        if hc.mode == "average":
            Gg = sp.csr_matrix((w / l, (np.zeros(idx.size, int), idx)), shape=(1, n_gamma))
            h = np.array([hc.bound])
        else:
            Gg = sp.csr_matrix((w, (plant, idx)), shape=(l, n_gamma))
            h = np.full(l, hc.bound)
        return LinearBlock(hc.name, np.zeros((h.size, ntt)), Gg, h, "nonneg")

    def _epigraph_rows(self, epis: list[Epigraph], n_gamma: int) -> list[LinearBlock]:
        """t >= floor and t <= cap of the epigraph variables that have them."""
        ntt = self.nt + len(epis)
        rows, h = [], []
        for e, ep in enumerate(epis):
            if ep.floor > 0:
                r = np.zeros(ntt)
                r[self.nt + e] = -1.0  # h - G t = t - floor >= 0
                rows.append(r)
                h.append(-ep.floor)
            if ep.cap is not None:
                r = np.zeros(ntt)
                r[self.nt + e] = 1.0  # cap - t >= 0
                rows.append(r)
                h.append(ep.cap)
        if not rows:
            return []
        return [LinearBlock("epigraph bounds", np.array(rows), sp.csr_matrix((len(rows), n_gamma)), np.array(h),
                            "nonneg")]
