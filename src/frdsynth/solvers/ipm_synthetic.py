"""Random conic problems with the shape of the synthesis SOCPs, for solver tests and benchmarks.

The layout follows METHOD sections 4-5: per plant and frequency, 3-dimensional H-infinity cones
|W N(theta)| <= Re P(theta) - eps and 4-dimensional H2 cones ||(2 Re F, 2 Im F, Gamma - b)|| <= Gamma + b
with one slack Gamma each, an objective sum_k w_k Gamma_k, one averaged H2 bound
sum_k v_k Gamma_k <= mu coupling many slacks, and a box |theta_i| <= R as nonnegative rows so the problem
is bounded. theta = 0 with large Gamma is strictly feasible by construction.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..problem.cones import ConicProblem, LinearBlock, SOCBlock


def random_synthesis_problem(
    n_theta: int,
    n_hinf: int,
    n_h2: int,
    *,
    seed: int = 0,
    box: float = 10.0,
    coupling: bool = True,
    h2_terms: int = 1,
) -> ConicProblem:
    """A feasible, bounded problem with ``n_hinf`` 3-cones and ``h2_terms`` blocks of ``n_h2`` 4-cones.

    Coefficient sizes vary over a few orders of magnitude across cones, like the raw synthesis data.
    """
    rng = np.random.default_rng(seed)
    nt = n_theta
    soc = []
    if n_hinf:
        mag = 10.0 ** rng.uniform(-2, 2, n_hinf)
        G = rng.standard_normal((n_hinf, 3, nt)) * mag[:, None, None] / np.sqrt(nt)
        re = rng.standard_normal((n_hinf, 2)) * mag[:, None]
        h = np.column_stack([np.linalg.norm(re, axis=1) + mag * rng.uniform(0.5, 2.0, n_hinf), re])
        soc.append(SOCBlock("Hinf", G, h, plant=np.zeros(n_hinf, int), freq_index=np.arange(n_hinf)))
    n_gamma = n_h2 * h2_terms
    weights = []
    for t in range(h2_terms):
        if not n_h2:
            break
        mag = 10.0 ** rng.uniform(-1, 1, n_h2)
        beta = rng.standard_normal((n_h2, nt)) * mag[:, None] / np.sqrt(nt)
        F = rng.standard_normal((n_h2, 2, nt)) * mag[:, None, None] / np.sqrt(nt)
        b0 = mag * rng.uniform(1.0, 3.0, n_h2)
        f0 = rng.standard_normal((n_h2, 2)) * mag[:, None]
        G = np.empty((n_h2, 4, nt))
        G[:, 0] = beta
        G[:, 1:3] = 2 * F
        G[:, 3] = -beta
        h = np.column_stack([b0, 2 * f0, -b0])
        g = np.zeros((n_h2, 4))
        g[:, 0] = -1.0
        g[:, 3] = -1.0
        idx = t * n_h2 + np.arange(n_h2)
        soc.append(SOCBlock(f"H2 term {t}", G, h, gamma_index=idx, g=g,
                            plant=np.zeros(n_h2, int), freq_index=np.arange(n_h2)))
        weights.append(rng.uniform(0.5, 1.5, n_h2) / n_h2)
    c_gamma = np.concatenate(weights) if weights else np.zeros(0)
    lin = [LinearBlock("box", np.vstack([np.eye(nt), -np.eye(nt)]), sp.csr_matrix((2 * nt, n_gamma)),
                       np.full(2 * nt, box))]
    if coupling and n_gamma:
        # feasible at theta = 0: Gamma_k = |f0|^2 / b0 there; leave room
        gam0 = np.concatenate([np.sum((blk.h[:, 1:3] / 2) ** 2, axis=1) / blk.h[:, 0] for blk in soc if blk.g is not None])
        v = rng.uniform(0.5, 1.5, n_gamma) / n_gamma
        mu = 3.0 * float(v @ gam0) + 1e-3
        lin.append(LinearBlock("H2 average", np.zeros((1, nt)), sp.csr_matrix(v[None, :]), np.array([mu])))
    c_theta = np.zeros(nt)
    if not n_gamma:
        c_theta = rng.standard_normal(nt)
    return ConicProblem(c_theta, c_gamma, tuple(soc), tuple(lin))
