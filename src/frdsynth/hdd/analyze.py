"""Frequency-domain analysis of a controller on the benchmark: margins, |S| peak, stability, and the
H2 prediction of the sampled position's 3 sigma per disturbance (METHOD sections 3, 5, 7)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis import Margins, closed_loop, h2_norm_sq, loop_margins
from ..controller import Controller
from . import params as P
from .disturbances import disturbance_spectra
from .lifting import benchmark_frd, design_grid
from .plants import Case, resolve_cases
from .rro_learning import rro_variance
from .stability import controller_ss, is_stable


@dataclass(frozen=True)
class PredictedThreeSigma:
    """Predicted 3 sigma of the sampled y_d in % of the track pitch, per disturbance and in total."""

    d_p: float
    d_f: float
    rro: float
    total: float

    def as_dict(self) -> dict:
        return {"d_p": self.d_p, "d_f": self.d_f, "rro": self.rro, "total": self.total}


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


def analyze(controller: Controller, *, cases=None, n_points: int = 20000) -> list[CaseAnalysis]:
    """Per-case margins, sensitivity peak, stability (DSA and VCM only) and predicted 3 sigma(y_d).

    The margins are :func:`frdsynth.analysis.loop_margins` of the DSA loop on ``design_grid(n_points)``.
    The H2 predictions use the exact slow-rate FRD on the same grid with the design spectra of d_p and
    d_f (:func:`disturbance_spectra`); the RRO term uses its exact line spectrum,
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
    out = []
    for i, c in enumerate(cs):
        stable = is_stable(controller, c)
        prediction = None
        if stable:
            prediction = PredictedThreeSigma(
                float(_pct(var_dp[i])), float(_pct(var_df[i])), float(_pct(var_rro[i])),
                float(_pct(var_dp[i] + var_df[i] + var_rro[i])),
            )
        out.append(CaseAnalysis(
            case=c,
            margins=loop_margins(cl.L[i], omega),
            stable_dsa=stable,
            stable_vcm_only=is_stable(controller, c, vcm_only=True),
            predicted_three_sigma=prediction,
        ))
    return out
