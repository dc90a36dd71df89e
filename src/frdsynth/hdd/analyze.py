"""Frequency-domain analysis of a controller on the benchmark: margins, |S| peak, stability, and the
H2 prediction of the sampled position's 3 sigma per disturbance (METHOD sections 3, 5, 7)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis import Margins, closed_loop, h2_norm_sq, loop_margins
from ..controller import Controller
from . import params as P
from .disturbances import disturbance_spectra
from .lifting import benchmark_frd, design_grid, fast_output
from .plants import Case, resolve_cases
from .rro_learning import rro_variance
from .stability import controller_ss, is_stable


@dataclass(frozen=True)
class PredictedThreeSigma:
    """Predicted 3 sigma of the sampled y_d in % of the track pitch, per disturbance and in total; ``y_c``:
    of the continuous position the benchmark scores (:func:`continuous_variance`; None with RRO
    learning)."""

    d_p: float
    d_f: float
    rro: float
    total: float
    y_c: float | None = None

    def as_dict(self) -> dict:
        return {"d_p": self.d_p, "d_f": self.d_f, "rro": self.rro, "total": self.total, "y_c": self.y_c}


@dataclass(frozen=True)
class CaseAnalysis:
    """Analysis of one case (DSA loop L = G_v K_v + G_p K_p at TS); frequencies in Hz.

    ``margins``: gain, phase and disk margins and the |S| peak of the DSA loop
    (:class:`frdsynth.analysis.Margins`); ``predicted_three_sigma``: None when the DSA loop is
    unstable, where the H2 integrals are no variances.
    """

    case: Case
    margins: Margins
    stable_dsa: bool
    stable_vcm_only: bool
    predicted_three_sigma: PredictedThreeSigma | None

    def as_dict(self) -> dict:
        """JSON-ready: case, temperature, pzt_gain, the :meth:`Margins.as_dict` keys, stable_dsa,
        stable_vcm_only and predicted_three_sigma_pct (a dict, or None for an unstable DSA loop)."""
        p = self.predicted_three_sigma
        return {
            "case": self.case.number,
            "temperature": self.case.temperature,
            "pzt_gain": self.case.pzt_gain,
            **self.margins.as_dict(),
            "stable_dsa": self.stable_dsa,
            "stable_vcm_only": self.stable_vcm_only,
            "predicted_three_sigma_pct": None if p is None else p.as_dict(),
        }


def _pct(var_nm2):
    return 3 * np.sqrt(var_nm2) / (P.TRACK_PITCH * 1e9) * 100


def continuous_variance(controller: Controller, cases, omega) -> np.ndarray | None:
    """Predicted variance (nm^2) of the continuous position y_c per case: the mean over the 20 fast
    instants m of a period of the variance of y_c(k TS + m TS/20), from the exact responses between the
    samples (:func:`frdsynth.hdd.benchmark_frd` with ``intersample=20``). For an output z with loop gain
    L_z = sum_j G_zj K_j: d_p and d_f through (1 + L - L_z)/(1 + L) (they reach y_c as they reach y_d,
    below the slow Nyquist frequency), the RRO's lines through L_z/(1 + L). None for a controller with RRO
    learning (its learned harmonics' prediction is of the sampled position)."""
    from .rro_learning import RRO_COEF2_NM2, harmonic_omega

    if controller.rro_learning is not None:
        return None
    cs = resolve_cases(cases)
    om_h = harmonic_omega()
    grids = ((omega, controller.freq_response(omega), False), (om_h, controller.freq_response(om_h), True))
    total = np.zeros(len(cs))
    for i, c in enumerate(cs):  # one case at a time: 19 outputs of 20 000 points are 12 MB a case
        spectra = disturbance_spectra(omega, [c])
        dd = spectra["d_p"].for_plants(1)[0] ** 2 + spectra["d_f"].for_plants(1)[0] ** 2
        for om, K, lines in grids:  # K: (channels, N)
            frd = benchmark_frd(om, [c], intersample=P.MR_P)
            L = frd.response[0, 0] * K[0] + frd.response[0, 1] * K[1]
            for m in range(P.MR_P):
                Gz = frd.response[0] if m == 0 else frd.outputs[fast_output(m)][0]
                Lz = Gz[0] * K[0] + Gz[1] * K[1]
                if lines:
                    total[i] += 2 * RRO_COEF2_NM2 * np.sum(np.abs(Lz / (1 + L)) ** 2) / P.MR_P
                else:
                    total[i] += float(h2_norm_sq(np.abs((1 + L - Lz) / (1 + L)) * np.sqrt(dd), om, P.TS)) / P.MR_P
    return total


def analyze(controller: Controller, *, cases=None, n_points: int = 20000) -> list[CaseAnalysis]:
    """Per-case margins, sensitivity peak, stability (DSA and VCM only) and predicted 3 sigma(y_d).

    The margins are :func:`frdsynth.analysis.loop_margins` of the DSA loop on ``design_grid(n_points)``.
    The H2 predictions use the exact slow-rate FRD on the same grid with the design spectra of d_p and
    d_f (:func:`disturbance_spectra`), and of the continuous y_c (:func:`continuous_variance`); the RRO
    term uses its exact line spectrum,
    sum_h |T(exp(j w_h TS))|^2 (0.05 nm)^2 / 2 over the harmonics h = 1..209 of 120 Hz, and for a
    controller with RRO learning the learned harmonics' predicted residual and re-injected noise
    (:func:`frdsynth.hdd.rro_learning.rro_variance`). A case whose DSA loop is unstable gets no
    prediction (None).
    """
    controller_ss(controller)  # validates Ts and channels
    cs = resolve_cases(cases)
    omega = design_grid(n_points)
    cl = closed_loop(benchmark_frd(omega, cs), controller)
    spectra = disturbance_spectra(omega, cs)
    dp = spectra["d_p"].for_plants(len(cs))
    df = spectra["d_f"].for_plants(len(cs))
    var_dp = h2_norm_sq(cl.S * dp, omega, P.TS)
    var_df = h2_norm_sq(cl.S * df, omega, P.TS)
    var_rro = rro_variance(controller, cs)
    var_yc = continuous_variance(controller, cs, omega)
    out = []
    for i, c in enumerate(cs):
        stable = is_stable(controller, c)
        prediction = None
        if stable:
            prediction = PredictedThreeSigma(
                float(_pct(var_dp[i])), float(_pct(var_df[i])), float(_pct(var_rro[i])),
                float(_pct(var_dp[i] + var_df[i] + var_rro[i])),
                None if var_yc is None else float(_pct(var_yc[i])),
            )
        out.append(CaseAnalysis(
            case=c,
            margins=loop_margins(cl.L[i], omega),
            stable_dsa=stable,
            stable_vcm_only=is_stable(controller, c, vcm_only=True),
            predicted_three_sigma=prediction,
        ))
    return out
