"""RRO learning on the benchmark: gains designed from the exact FRD of the 9 cases, verified, predicted.

The table enters the loop like the RRO with the opposite sign (e' = e - c), so per harmonic h of 120 Hz
the sampled sensitivity S_i(w_h) = 1 / (1 + sum_j P_ij K_j) of case i maps the table error to e'
(both actuators; with the PZT failed, 1 / (1 + P_i,vcm K_vcm)), and T_i = 1 - S_i maps it to the
head position y_d. Gains: :func:`frdsynth.periodic.gains.design_gains` with

* convergence required on all 9 cases in both modes (|1 - g S| <= ``rho_max``);
* the random error's per-revolution coefficient variance sigma2 = |S|^2 (|W_dp|^2 + |W_df|^2) / 420 from
  the design spectra (METHOD section 7, nm);
* the RRO's design spectrum (flat, 0.05 nm per harmonic: |d_h|^2 = (0.025 nm)^2);
* the scored revolutions 12 .. 131 (0.1 s to 1.1 s).

Verification: the exact per-revolution map of (loop state, table) of each case's lifted state-space model
(spectral radius < 1), both actuators and PZT failed; the per-harmonic factor on the model's FRD (the
design's own quasi-static model on its own points) is reported beside it, not counted as evidence. Prediction (:func:`rro_variance`, used by :func:`frdsynth.hdd.analyze`):
the RRO's share of the sampled head position's variance, without and with learning.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..analysis import closed_loop, h2_norm_sq
from ..controller import Controller
from ..errors import ValidationError
from ..periodic.gains import HarmonicChoice, convergence_factors, design_gains, predicted_power
from ..periodic.law import LearningLaw, LiftedLoop
from ..verify.checks import Check, CheckKind
from . import params as P
from .disturbances import disturbance_spectra
from .lifting import benchmark_frd, design_grid
from .plants import CASES, resolve_cases
from .stability import LOOPS, controller_ss, slow_closed_loop

HARMONICS = np.arange(1, P.RRO_HARMONICS + 1)
FIRST_SCORED_REV = P.N_SKIP_FAST // (P.MR_P * P.SECTORS)  # 12
SCORED_REVS = P.N_WINDOW_FAST // (P.MR_P * P.SECTORS)  # 120
WINDOW = (FIRST_SCORED_REV, FIRST_SCORED_REV + SCORED_REVS)
RRO_COEF2_NM2 = (P.RRO_AMPLITUDE_NM / 2) ** 2
DEFAULT_RHO_MAX = 0.995
FOCUS = 20.0




def predicted_variance(controller: Controller, cases=None, *, n_points: int = 4000) -> np.ndarray:
    """Predicted variance (nm^2) of the sampled head position per case: d_p and d_f through S from the
    design spectra (H2 norms on ``design_grid(n_points)``) plus :func:`rro_variance`."""
    omega = design_grid(n_points)
    S, _ = sensitivities(controller, omega, cases)
    sp = disturbance_spectra(omega, cases)
    w2 = sp["d_p"].magnitude ** 2 + sp["d_f"].magnitude ** 2
    return h2_norm_sq(np.abs(S) * np.sqrt(w2), omega, P.TS) + rro_variance(controller, cases)


def harmonic_omega(harmonics=HARMONICS) -> np.ndarray:
    return 2 * np.pi * P.RPM_HZ * np.asarray(harmonics, dtype=float)


def sensitivities(controller: Controller, omega, cases=None) -> tuple[np.ndarray, np.ndarray]:
    """(S_dsa, S_vcm) (cases, N) of ``controller`` on the benchmark's exact FRD at ``omega`` (rad/s)."""
    controller_ss(controller)  # checks Ts and channels
    frd = benchmark_frd(omega, cases)
    return closed_loop(frd, controller).S, closed_loop(frd, controller, channels=("vcm",)).S


def noise_coefficient_variance(S_dsa, omega, cases=None) -> np.ndarray:
    """Variance (nm^2) of the random error's per-revolution harmonic coefficient, (cases, N)."""
    sp = disturbance_spectra(omega, cases)
    w2 = sp["d_p"].magnitude ** 2 + sp["d_f"].magnitude ** 2
    return np.abs(S_dsa) ** 2 * w2 / P.SECTORS


@dataclass(frozen=True)
class LearningDesign:
    """The learning law designed for a controller, the per-harmonic decisions, and the factors."""

    law: LearningLaw
    choices: tuple[HarmonicChoice, ...]
    factors_dsa: np.ndarray  # (cases, H learned)
    factors_vcm: np.ndarray
    rho_max: float

    def controller(self, feedback: Controller) -> Controller:
        return replace(feedback, rro_learning=self.law)


def design_learning(controller: Controller, *, rho_max: float = DEFAULT_RHO_MAX, harmonics=HARMONICS,
                    cases=None, focus: float = FOCUS, population=()) -> LearningDesign:
    """Learning gains for ``controller`` from the exact FRD of the cases (default all 9).

    The benchmark scores the worst case, so the per-harmonic cost weighs case i by
    (V_i / max V)^focus, V_i the predicted variance of the sampled position without learning (``focus``
    0: the plain average). ``population``: more plant units (drives) on which the table must converge too,
    both modes: the cases are the corners of a spread, and a drive's S moves between and beyond them."""
    for c in resolve_cases(cases):
        for vcm_only in (False, True):
            rad = slow_closed_loop(controller, c, vcm_only=vcm_only).pole_radius()
            if rad >= 1.0:
                raise ValidationError(
                    f"the feedback loop is unstable ({'VCM only' if vcm_only else 'DSA'}, case {c.number}, pole "
                    f"radius {rad:.4f}): learning gains need a loop stable with both actuators and with the PZT failed")
    om = harmonic_omega(harmonics)
    S_dsa, S_vcm = sensitivities(controller, om, cases)
    T2 = np.abs(1 - S_dsa) ** 2
    sigma2 = noise_coefficient_variance(S_dsa, om, cases)
    amp2 = np.full(om.size, RRO_COEF2_NM2)
    V = predicted_variance(replace(controller, rro_learning=None), cases)
    weights = (V / V.max()) ** focus
    conv = [S_dsa, S_vcm]
    if population:
        conv += list(sensitivities(controller, om, list(population)))
    law, choices = design_gains(harmonics, np.vstack(conv), S_dsa, T2, sigma2, amp2,
                                period=P.SECTORS, window=WINDOW, rho_max=rho_max, weights=weights)
    sel = np.searchsorted(np.asarray(harmonics), law.harmonics)
    return LearningDesign(law, tuple(choices), convergence_factors(law, S_dsa[:, sel]),
                          convergence_factors(law, S_vcm[:, sel]), rho_max)


def lifted_radius(controller: Controller, case, *, vcm_only: bool = False) -> float:
    """Exact convergence radius of the controller's law in the lifted per-revolution model of ``case``."""
    loop = slow_closed_loop(controller, case, vcm_only=vcm_only)
    lifted = LiftedLoop.build(loop.A, loop.B, loop.C_yc[0], loop.D_yc[0], P.SECTORS)
    return lifted.convergence_radius(controller.rro_learning)


def learning_checks(controller: Controller) -> list[Check]:
    """Convergence of the controller's learning law on every case, both actuators and PZT failed: the
    spectral radius of the exact lifted per-revolution map (one check per mode), with the per-harmonic
    factor max |1 - g S| on the model's FRD beside it (the design's quasi-static model, evaluated on the
    points the gains were chosen on: information, not evidence)."""
    law = controller.rro_learning
    if law is None:
        return []
    checks = []
    om = harmonic_omega(law.harmonics)
    S_dsa, S_vcm = sensitivities(controller, om)
    for (label, acts, vcm_only), S in zip(LOOPS, (S_dsa, S_vcm)):
        name = f"RRO learning converges {label} (lifted state-space map, 9 cases)"
        loops = [slow_closed_loop(controller, c, vcm_only=vcm_only) for c in CASES]
        poles = [lp.pole_radius() for lp in loops]
        if max(poles) >= 1.0:
            w = int(np.argmax(poles))
            checks.append(Check(name, False, f"the feedback loop itself is unstable (case {w + 1}, pole radius "
                                f"{poles[w]:.6f}): no table can converge",
                                {"evidence": "lifted state-space model", "pole_radius": poles},
                                kind=CheckKind.LEARNING_CONVERGENCE, actuators=acts))
            continue
        # the per-harmonic factor is the design's own model (quasi-static, on the FRD points the gains were
        # chosen on): reported beside the evidence, not as evidence
        f = convergence_factors(law, S)
        fmax = float(f.max()) if f.size else 0.0
        radii = [LiftedLoop.build(lp.A, lp.B, lp.C_yc[0], lp.D_yc[0], P.SECTORS).convergence_radius(law)
                 for lp in loops]
        w = int(np.argmax(radii))
        checks.append(Check(
            name, max(radii) < 1.0,
            f"largest spectral radius of the per-revolution map {radii[w]:.6f} (case {w + 1}); per-harmonic factor "
            f"|1 - g S| at most {fmax:.4f} over {law.harmonics.size} harmonics (the design's quasi-static model)",
            {"evidence": "lifted state-space model", "radius": radii,
             "max_factor_per_case": f.max(axis=1).tolist() if f.size else [0.0] * len(CASES)},
            kind=CheckKind.LEARNING_CONVERGENCE, actuators=acts,
        ))
    return checks


def rro_variance(controller: Controller, cases=None) -> np.ndarray:
    """Predicted variance (nm^2) of the sampled head position due to the RRO, per case: its line spectrum
    through T, 2 |T(w_h)|^2 |d_h|^2 per harmonic; for the harmonics the controller's law learns,
    :func:`frdsynth.periodic.gains.predicted_power` (residual of the zero start over the scored revolutions
    plus the random error the table absorbs and re-injects)."""
    om = harmonic_omega()
    S, _ = sensitivities(controller, om, cases)
    T2 = np.abs(1 - S) ** 2
    power = 2 * T2 * RRO_COEF2_NM2
    law = controller.rro_learning
    if law is not None and law.harmonics.size:
        if law.period != P.SECTORS:
            raise ValidationError(f"the controller's rro_learning period is {law.period}; the benchmark's is {P.SECTORS}")
        sig2 = noise_coefficient_variance(S, om, cases)
        for g, h in zip(law.gain, law.harmonics - 1):
            power[:, h] = predicted_power(g, S[:, h], T2[:, h], sig2[:, h], RRO_COEF2_NM2, WINDOW)
    return power.sum(axis=1)
