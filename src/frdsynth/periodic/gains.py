"""Learning gains designed per harmonic from the FRD, and their convergence check.

Per harmonic h the table's error evolves as (1 - g_h S_i(w_h)) per period for plant (and mode) i, with
S_i the sampled sensitivity from the table to e' (quasi-static: the loop settles within a period).
Robust convergence is required for every plant and mode: |1 - g_h S_i| <= rho < 1, a second-order cone
in (Re g, Im g). For a target rho the smallest such gain (least noise absorbed, below) is the SOC problem

    minimise |g|  subject to  |1 - g S_i(w_h)| <= rho  for all i,

solved with Clarabel; rho_min(h) = min_g max_i |1 - g S_i| (also an SOC problem) says whether the
harmonic can be learned robustly at all.

What learning costs and gains, per harmonic and plant (the model behind the choice and the prediction):
the table absorbs the random part of e' too. With X_h = FFT(x)_h / period and E_h the random error's
coefficient over one period (variance sigma2_h ~ Phi_e(w_h) / period for a two-sided PSD Phi_e), the
table error delta = c_h - d_h obeys delta_{j+1} = lambda delta_j + g E_j, lambda = 1 - g S: its
stationary variance is |g|^2 sigma2_h / (1 - |lambda|^2), and from the zero start |d_h|^2 |lambda|^(2j).
Both reach the output through the map W_i(w_h) from the table to the scored signal (e.g. T for a
position): predicted output variance of the harmonic pair (h, period - h)

    2 |W_i|^2 ( |d_h|^2 mean_j |lambda_i|^(2j) + |g|^2 sigma2_h / (1 - |lambda_i|^2) )

averaged over the scored periods j in [j0, j1), against 2 |W_i|^2 |d_h|^2 without learning. A harmonic
is learned only when the plant-averaged prediction improves; among the rho of :data:`RHO_GRID` that
are feasible the best is kept, then polished over the complex plane within |1 - g S_i| <= rho_max.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import ValidationError
from .law import LearningLaw

RHO_GRID = (0.3, 0.5, 0.7, 0.85, 0.93, 0.97, 0.985, 0.995)


def _solve(q, A, b, cones):
    import clarabel

    opts = clarabel.DefaultSettings()
    opts.verbose = False
    opts.max_iter = 100
    n = q.size
    solver = clarabel.DefaultSolver(sp.csc_matrix((n, n)), q, sp.csc_matrix(A), b,
                                    [clarabel.SecondOrderConeT(3)] * cones, opts)
    sol = solver.solve()
    ok = sol.status in (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved)
    return np.asarray(sol.x), ok


def _convergence_rows(S):
    """Rows of s = b - A x for |1 - g S_i| <= rho, x = (Re g, Im g, t): (3 m, 3) and b (3 m,)."""
    m = S.size
    A = np.zeros((3 * m, 3))
    A[1::3, 0], A[1::3, 1] = S.real, -S.imag
    A[2::3, 0], A[2::3, 1] = S.imag, S.real
    b = np.zeros(3 * m)
    b[1::3] = 1.0
    return A, b


def rho_min(S) -> tuple[complex, float]:
    """min_g max_i |1 - g S_i| and its g (complex), for S (m,) complex."""
    S = np.asarray(S, dtype=complex).ravel()
    A, b = _convergence_rows(S)
    A[0::3, 2] = -1.0  # first entry of each cone: rho (variable)
    x, ok = _solve(np.array([0.0, 0.0, 1.0]), A, b, S.size)
    if not ok:
        return 0j, np.inf
    g = complex(x[0], x[1])
    return g, float(np.max(np.abs(1 - g * S)))


def least_gain(S, rho: float) -> complex | None:
    """argmin |g| subject to |1 - g S_i| <= rho for all i; None when infeasible."""
    S = np.asarray(S, dtype=complex).ravel()
    A, b = _convergence_rows(S)
    b[0::3] = rho
    An = np.zeros((3, 3))
    An[0, 2], An[1, 0], An[2, 1] = -1.0, -1.0, -1.0
    x, ok = _solve(np.array([0.0, 0.0, 1.0]), np.vstack([An, A]), np.concatenate([np.zeros(3), b]), S.size + 1)
    if not ok:
        return None
    g = complex(x[0], x[1])
    if np.max(np.abs(1 - g * S)) > rho * (1 + 1e-6) + 1e-9:
        return None
    return g


def transient_factor(lam_abs, window: tuple[int, int]) -> np.ndarray:
    """mean over j in [j0, j1) of |lambda|^(2 j) (the zero start's residual power, relative): the
    geometric sum x^j0 (1 - x^n) / ((1 - x) n), x = |lambda|^2, n = j1 - j0."""
    j0, j1 = window
    n = j1 - j0
    x = np.asarray(lam_abs, dtype=float) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(np.abs(1 - x) > 1e-12, x**j0 * (1 - x**n) / ((1 - x) * n), 1.0)
    return s


def predicted_power(g, S, W2, sigma2, amp2, window) -> np.ndarray:
    """Predicted output variance of the harmonic pair per plant (see the module's model), shapes (p,)."""
    lam = np.abs(1 - g * S)
    if np.any(lam >= 1):
        return np.full(S.shape, np.inf)
    return 2 * W2 * (amp2 * transient_factor(lam, window) + abs(g) ** 2 * sigma2 / (1 - lam**2))


@dataclass(frozen=True)
class HarmonicChoice:
    """What the design decided for one harmonic; powers are plant averages in the output's units²."""

    harmonic: int
    learned: bool
    gain: complex
    rho_min: float
    rho_worst: float
    power_without: float
    power_with: float

    def as_dict(self) -> dict:
        return {"harmonic": self.harmonic, "learned": self.learned, "gain_re": self.gain.real,
                "gain_im": self.gain.imag, "rho_min": self.rho_min, "rho_worst": self.rho_worst,
                "power_without": self.power_without, "power_with": self.power_with}


def _refine(best, Sc, Sp, w2, s2, a2, window, rho_max, weights):
    """Polish the gain of the best grid point over the complex plane (Nelder-Mead on the predicted
    power; gains breaking |1 - g S| <= rho_max on any plant or mode are refused)."""
    from scipy.optimize import minimize

    refused = 1e3 * best[0] + 1.0  # finite, so that the simplex arithmetic stays finite

    def cost(x):
        g = complex(x[0], x[1])
        if np.max(np.abs(1 - g * Sc)) > rho_max:
            return refused
        return float(weights @ predicted_power(g, Sp, w2, s2, a2, window))

    g0 = best[1]
    scale = max(abs(g0), 1e-300)
    res = minimize(lambda y: cost(y * scale), [g0.real / scale, g0.imag / scale], method="Nelder-Mead",
                   options={"xatol": 1e-3, "fatol": 1e-9 * max(best[0], 1e-300), "maxiter": 120,
                            "initial_simplex": [[g0.real / scale, g0.imag / scale],
                                                [g0.real / scale * 0.9, g0.imag / scale],
                                                [g0.real / scale, g0.imag / scale + 0.1]]})
    if res.fun < best[0] and np.max(np.abs(1 - complex(res.x[0] * scale, res.x[1] * scale) * Sc)) <= rho_max:
        g = complex(res.x[0] * scale, res.x[1] * scale)
        return (float(res.fun), g, float(np.max(np.abs(1 - g * Sc))))
    return best


def design_gains(harmonics, S_conv, S_perf, W2, sigma2, amp2, *, period: int, window: tuple[int, int],
                 rho_max: float = 0.95, refine: bool = True, weights=None) -> tuple[LearningLaw, list[HarmonicChoice]]:
    """Choose the learned harmonics and their gains.

    Parameters
    ----------
    harmonics : (H,) int
        Candidate harmonics.
    S_conv : (m, H) complex
        Sensitivities from the table to e' of every plant and mode that must converge.
    S_perf : (p, H) complex
        Those of the plants scored (e.g. both actuators working).
    W2 : (p, H)
        |W|^2 from the table to the scored output.
    sigma2 : (p, H)
        Variance of the random error's harmonic coefficient per period.
    amp2 : (H,)
        |d_h|^2 of the periodic disturbance's coefficient assumed for the design.
    window : (j0, j1)
        Scored periods (transient cost of the zero start).
    rho_max : float
        Largest convergence factor accepted on any plant or mode.
    refine : bool
        Polish the best gain of the rho grid over the complex plane (:func:`_refine`).
    weights : (p,), optional
        Weights of the scored plants in the cost (default equal); e.g. larger on the worst plant when the
        score is a worst case.
    """
    harmonics = np.asarray(harmonics, dtype=int)
    S_conv = np.atleast_2d(np.asarray(S_conv, dtype=complex))
    S_perf = np.atleast_2d(np.asarray(S_perf, dtype=complex))
    if not 0 < rho_max < 1:
        raise ValidationError(f"the convergence factor bound must be in (0, 1) (got {rho_max})")
    if S_conv.shape[1] != harmonics.size or S_perf.shape[1] != harmonics.size:
        raise ValidationError("one sensitivity column per harmonic is needed")
    wts = np.full(S_perf.shape[0], 1.0 / S_perf.shape[0]) if weights is None else np.asarray(weights, float)
    if wts.shape != (S_perf.shape[0],) or np.any(wts < 0) or not wts.sum() > 0:
        raise ValidationError("one non-negative weight per scored plant is needed")
    wts = wts / wts.sum()
    chosen, gains, report = [], [], []
    for idx, h in enumerate(harmonics):
        Sc, Sp = S_conv[:, idx], S_perf[:, idx]
        w2, s2, a2 = W2[:, idx], sigma2[:, idx], float(np.asarray(amp2)[idx])
        base = float(wts @ (2 * w2 * a2))
        _, rmin = rho_min(Sc)
        best = (base, 0j, np.inf)
        if rmin < rho_max:
            for rho in RHO_GRID:
                if not rmin <= rho <= rho_max:
                    continue
                g = least_gain(Sc, rho)
                if g is None:
                    continue
                cost = float(wts @ predicted_power(g, Sp, w2, s2, a2, window))
                if cost < best[0]:
                    best = (cost, g, float(np.max(np.abs(1 - g * Sc))))
        if best[1] != 0j and refine:
            best = _refine(best, Sc, Sp, w2, s2, a2, window, rho_max, wts)
        learned = best[1] != 0j
        if learned:
            chosen.append(int(h))
            gains.append(best[1])
        report.append(HarmonicChoice(int(h), learned, complex(best[1]), float(rmin), best[2], base, best[0]))
    law = LearningLaw(period, np.asarray(chosen, dtype=int), np.asarray(gains, dtype=complex))
    return law, report


def convergence_factors(law: LearningLaw, S) -> np.ndarray:
    """|1 - g_h S_i(w_h)| (m, H) for sensitivities S (m, H) at the law's harmonics."""
    return np.abs(1 - law.gain[None, :] * np.atleast_2d(S))
