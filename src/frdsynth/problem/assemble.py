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

import numpy as np
import scipy.sparse as sp

from ..errors import ValidationError
from ..frd import FRD, Spectrum
from ..maps import Evaluator, Reference
from ..parametrization import Parametrization
from ..spec import H2Term, Spec
from .cones import ConicProblem, LinearBlock, PolyRows, SOCBlock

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
        Pc_cache: dict = {}

        def Pc(A):
            if A not in Pc_cache:
                Pc_cache[A] = self.reference_P(reference, A)
            return Pc_cache[A]

        relax = hinf_relax or (1.0,) * len(self.spec.hinf)
        soc = [self._hinf_block(c, gam, Pc(self.subset(c.actuators))) for c, gam in zip(self.spec.hinf, relax)]
        soc += [self._low_block(A, reference) for A in self.hinf_subsets()]
        base = np.tile(self.h2_factor * self.trap, self.l)  # trapezoid weights per cone of an H2 block
        n_gamma = 0
        c_gamma_parts = []
        h2_rows: list[tuple] = []
        for kind, groups in (("objective", [(None, self.spec.objective)] if with_objective else []),
                             ("constraint", [(hc, hc.terms) for hc in self.spec.h2] if with_h2_constraints else [])):
            for hc, terms in groups:
                rows = []
                for ts in self._by_actuators(terms):
                    name = ("H2 objective " if hc is None else f"{hc.name}: ") + " + ".join(t.label for t in ts)
                    blk = self._h2_block(ts, name, Pc(self.subset(ts[0].actuators)), reference, n_gamma)
                    n_gamma += blk.count
                    soc.append(blk)
                    rows.append(blk.gamma_index)
                    if hc is None:
                        c_gamma_parts.append((blk.gamma_index, base / self.l))
                if hc is not None:
                    h2_rows.append((hc, rows))
        c_gamma = np.zeros(n_gamma)
        for idx, coef in c_gamma_parts:
            c_gamma[idx] = coef
        lin_blocks = [self._dc_block(A, reference, n_gamma) for A in self.hinf_subsets()]
        lin_blocks += [self._h2_constraint_block(hc, rows, base, n_gamma) for hc, rows in h2_rows]
        return ConicProblem(np.zeros(self.nt), c_gamma, tuple(soc), tuple(lin_blocks), self.param.theta_names,
                            self.blocks)

    def _by_actuators(self, terms) -> list[list[H2Term]]:
        groups: dict = {}
        for t in terms:
            groups.setdefault(self.subset(t.actuators), []).append(t)
        return list(groups.values())

    def _hinf_block(self, c, gam: float, pc: np.ndarray) -> SOCBlock:
        """One 3-dimensional cone per plant and frequency: |W N| / gam <= (1 - eps) Re(P~ conj Pc)/|Pc|."""
        eps, l, N, nb = self.spec.margin, self.l, self.N, self.nb
        A = self.subset(c.actuators)
        P0, Pb = self.P_blocks(A)
        u = np.conj(pc) / np.abs(pc)
        N0, Nb = self.N_blocks(c.map, c.channel, A)
        W = c.weight.magnitude(self.frd.omega)[None, :] / gam
        plants = np.array(c.plants if c.plants is not None else range(l))
        h = np.stack([(1 - eps) * np.real(u * P0), np.real(W * N0), np.imag(W * N0)], axis=-1)
        # G rows -(1-eps) Re(u P~), -Re(W N), -Im(W N) = -Re(-i W N)
        C = np.stack([-(1 - eps) * u[..., None] * Pb, -W[..., None] * Nb, 1j * W[..., None] * Nb], axis=2)
        return SOCBlock(
            c.name, None,
            np.ascontiguousarray(h[plants].reshape(-1, 3)),
            plant=np.repeat(plants, N), freq_index=np.tile(np.arange(N), plants.size),
            poly=self._poly(self.zi, np.tile(np.arange(N), plants.size), C[plants].reshape(-1, 3, nb)),
        )

    def _low_block(self, A: tuple[int, ...], reference) -> SOCBlock:
        """Stability-only cones Re(P~ conj Pc) >= 0 below the grid, G~ from its low-frequency expansion."""
        l, nb = self.l, self.nb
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
        return SOCBlock(
            f"stability below the grid [{names}]", None, h.reshape(-1, 3),
            plant=np.repeat(np.arange(l), M), freq_index=np.zeros(l * M, int),
            poly=self._poly(self.zi_low, np.tile(np.arange(M), l), C.reshape(-1, 3, nb)),
        )

    def _h2_block(self, terms: list[H2Term], name: str, pc: np.ndarray, reference, gamma_offset: int) -> SOCBlock:
        """One rotated cone per plant and frequency for terms sharing the actuator set (so the
        denominator P~): gamma b >= sum_t |F_t|^2, i.e. ||(2 F_1, ..., 2 F_T, a gamma - c b)||
        <= a gamma + c b, dimension 2 + 2T, its slacks numbered from ``gamma_offset``. Equivalent to one
        cone and slack per term (the terms of a sum carry the same weights), with fewer cones and slacks."""
        l, N, nb = self.l, self.N, self.nb
        A = self.subset(terms[0].actuators)
        P0, Pb = self.P_blocks(A)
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
        freq_tag = np.tile(np.arange(N), l)
        return SOCBlock(
            name, None,
            np.ascontiguousarray(h.reshape(-1, d)),
            gamma_index=gamma_offset + np.arange(l * N),
            g=np.ascontiguousarray(g.reshape(-1, d)),
            plant=np.repeat(np.arange(l), N), freq_index=freq_tag,
            poly=self._poly(self.zi, freq_tag, C.reshape(-1, d, nb)),
        )

    def _dc_block(self, A: tuple[int, ...], reference, n_gamma: int) -> LinearBlock:
        """P~(1) >= dc_floor: the same absolute bound in every step, so the current controller stays
        feasible and the bound cannot shrink from step to step; a reference with a smaller (positive)
        P~(1), a low-gain start, sets the floor at half its own value so that it stays feasible too."""
        P0, Pt = self.P_dc_affine(A)
        floor = np.full(self.l, self.spec.dc_floor)
        if reference is not None:
            pc1 = self.P_dc_at(reference.theta, A, reference.param)
            floor = np.where((pc1 > 0) & (pc1 < 2 * floor), pc1 / 2, floor)
        names = "+".join(self.frd.channel_names[j] for j in A)
        return LinearBlock(f"DC sign [{names}]", -Pt, sp.csr_matrix((self.l, n_gamma)), P0 - floor, "nonneg")

    def _h2_constraint_block(self, hc, rows: list[np.ndarray], base: np.ndarray, n_gamma: int) -> LinearBlock:
        """The H2 bound as linear rows over its slacks: the plant average (one row) or each plant."""
        l = self.l
        idx = np.concatenate(rows)
        w = np.tile(base, len(rows))
        plant = np.tile(np.repeat(np.arange(l), self.N), len(rows))
        if hc.mode == "average":
            Gg = sp.csr_matrix((w / l, (np.zeros(idx.size, int), idx)), shape=(1, n_gamma))
            h = np.array([hc.bound])
        else:
            Gg = sp.csr_matrix((w, (plant, idx)), shape=(l, n_gamma))
            h = np.full(l, hc.bound)
        return LinearBlock(hc.name, np.zeros((h.size, self.nt)), Gg, h, "nonneg")
