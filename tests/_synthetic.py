"""Random conic problems with the shape of the synthesis SOCPs, for the solver tests and
``benchmarks/bench_solvers.py --synthetic``.

The layout follows METHOD sections 4-5: per plant and frequency, 3-dimensional H-infinity cones
|W N(theta)| <= Re P(theta) - eps and 4-dimensional H2 cones ||(2 Re F, 2 Im F, Gamma - b)|| <= Gamma + b
with one slack Gamma each, an objective sum_k w_k Gamma_k, one averaged H2 bound
sum_k v_k Gamma_k <= mu coupling many slacks, and a box |theta_i| <= R as nonnegative rows so the problem
is bounded. theta = 0 with large Gamma is strictly feasible by construction.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from frdsynth.problem.cones import ConicProblem, LinearBlock, PolyRows, SOCBlock


def random_synthesis_problem(
    n_theta: int,
    n_hinf: int,
    n_h2: int,
    *,
    seed: int = 0,
    box: float = 10.0,
    coupling: bool = True,
    h2_terms: int = 1,
    factored: bool = False,
    points: int | None = None,
) -> ConicProblem:
    """A feasible, bounded problem with ``n_hinf`` 3-cones and ``h2_terms`` blocks of ``n_h2`` 4-cones.

    Coefficient sizes vary over a few orders of magnitude across cones, like the raw synthesis data.
    ``factored``: the cone rows in the synthesis's factored form (``problem.cones.PolyRows``): theta in
    three blocks like a two-actuator controller (Y with powers 1.., two X with powers 0..), every cone at
    one of ``points`` random points of the unit circle (default n_hinf / 36 + 1, the benchmark's ratio),
    random complex block coefficients; otherwise dense random G.
    """
    rng = np.random.default_rng(seed)
    nt = n_theta
    soc = []
    blocks = None
    if factored:
        if nt < 3:
            raise ValueError("a factored problem needs n_theta >= 3")
        py = (nt - 2) // 3
        blocks = ((0, py, 1), (py, (nt - py) // 2, 0), (py + (nt - py) // 2, nt - py - (nt - py) // 2, 0))
        P = points or max(1, max(n_hinf, n_h2) // 36 + 1)
        zpts = np.exp(-1j * np.pi * rng.uniform(0.0, 1.0, P))

    def rows(K, d, mag):
        """(G, poly) for K cones of dimension d with sizes mag."""
        if not factored:
            return rng.standard_normal((K, d, nt)) * mag[:, None, None] / np.sqrt(nt), None
        C = (rng.standard_normal((K, d, 3)) + 1j * rng.standard_normal((K, d, 3))) * mag[:, None, None] / np.sqrt(nt)
        return None, PolyRows(zpts, rng.integers(0, P, K), C)

    if n_hinf:
        mag = 10.0 ** rng.uniform(-2, 2, n_hinf)
        G, poly = rows(n_hinf, 3, mag)
        re = rng.standard_normal((n_hinf, 2)) * mag[:, None]
        h = np.column_stack([np.linalg.norm(re, axis=1) + mag * rng.uniform(0.5, 2.0, n_hinf), re])
        soc.append(SOCBlock("Hinf", G, h, plant=np.zeros(n_hinf, int), freq_index=np.arange(n_hinf), poly=poly))
    n_gamma = n_h2 * h2_terms
    weights = []
    for t in range(h2_terms):
        if not n_h2:
            break
        mag = 10.0 ** rng.uniform(-1, 1, n_h2)
        b0 = mag * rng.uniform(1.0, 3.0, n_h2)
        f0 = rng.standard_normal((n_h2, 2)) * mag[:, None]
        G3, poly = rows(n_h2, 3, mag)  # beta and F
        if factored:
            C = np.empty((n_h2, 4, 3), complex)
            C[:, 0] = poly.C[:, 0]
            C[:, 1] = 2 * poly.C[:, 1]
            C[:, 2] = -2j * poly.C[:, 1]  # 2 Im of the same complex F
            C[:, 3] = -poly.C[:, 0]
            G, poly = None, PolyRows(poly.z, poly.point, C)
        else:
            G = np.empty((n_h2, 4, nt))
            G[:, 0] = G3[:, 0]
            G[:, 1:3] = 2 * G3[:, 1:]
            G[:, 3] = -G3[:, 0]
        h = np.column_stack([b0, 2 * f0, -b0])
        g = np.zeros((n_h2, 4))
        g[:, 0] = -1.0
        g[:, 3] = -1.0
        idx = t * n_h2 + np.arange(n_h2)
        soc.append(SOCBlock(f"H2 term {t}", G, h, gamma_index=idx, g=g,
                            plant=np.zeros(n_h2, int), freq_index=np.arange(n_h2), poly=poly))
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
    return ConicProblem(c_theta, c_gamma, tuple(soc), tuple(lin), theta_blocks=blocks)
