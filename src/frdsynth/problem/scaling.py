"""Diagonal scaling of a ConicProblem, solver-neutral.

Every cone is divided by a positive number (which leaves the cone membership unchanged), and every
variable is replaced by a scaled one (x = d * x'). Generic interior-point equilibration fails on the raw
synthesis data (METHOD section 9: NumericalError at iteration 1), because the rows of different cones
differ by many orders of magnitude; after this scaling every cone row block and every column has unit
size.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from .cones import ConicProblem


@dataclass(frozen=True)
class Scaling:
    """x = d * x' with ``d_theta`` (n_theta,), ``d_gamma`` (n_gamma,); cone k of block b divided by
    ``cone_scale[b][k]``, linear row r of block b by ``row_scale[b][r]``."""

    d_theta: np.ndarray
    d_gamma: np.ndarray
    cone_scale: tuple[np.ndarray, ...]
    row_scale: tuple[np.ndarray, ...]

    def unscale_primal(self, theta_s: np.ndarray, gamma_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return theta_s * self.d_theta, gamma_s * self.d_gamma

    def scale_primal(self, theta: np.ndarray, gamma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return theta / self.d_theta, gamma / self.d_gamma

    def unscale_dual_soc(self, z: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
        # s = sigma * s'  and  z' . s' = z . s  give  z = z' / sigma
        return tuple(zb / sc[:, None] for zb, sc in zip(z, self.cone_scale))


def _safe(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, 1.0)


def equilibrate(problem: ConicProblem, *, passes: int = 3) -> tuple[ConicProblem, Scaling]:
    """A scaled copy of ``problem`` and the scaling that maps its solution back."""
    nt, ng = problem.n_theta, problem.n_gamma
    d_theta = np.ones(nt)
    d_gamma = np.ones(ng)
    soc = list(problem.soc)
    lin = list(problem.linear)
    cone_scale = [np.ones(b.count) for b in soc]
    row_scale = [np.ones(b.rows) for b in lin]
    for _ in range(passes):
        # 1. normalise every cone and every linear row by the size of its coefficients
        for i, b in enumerate(soc):
            size = np.sqrt(np.einsum("kdn,kdn->k", b.G, b.G) / b.dim)
            if b.g is not None:
                size = np.sqrt(size**2 + np.einsum("kd,kd->k", b.g, b.g) / b.dim)
            s = _safe(size)
            cone_scale[i] = cone_scale[i] * s
            soc[i] = b.replace(
                G=b.G / s[:, None, None],
                h=b.h / s[:, None],
                g=None if b.g is None else b.g / s[:, None],
            )
        for i, b in enumerate(lin):
            size = np.sqrt(np.sum(b.G_theta**2, axis=1) + np.asarray(b.G_gamma.multiply(b.G_gamma).sum(axis=1)).ravel())
            s = _safe(size)
            row_scale[i] = row_scale[i] * s
            lin[i] = replace(b, G_theta=b.G_theta / s[:, None], G_gamma=sp.csr_matrix(sp.diags(1 / s) @ b.G_gamma), h=b.h / s)
        # 2. normalise every column (root-mean-square over the rows it touches)
        col_t = np.zeros(nt)
        cnt_t = 0
        col_g = np.zeros(ng)
        for b in soc:
            col_t += np.einsum("kdn,kdn->n", b.G, b.G)
            cnt_t += b.count * b.dim
            if b.g is not None:
                np.add.at(col_g, b.gamma_index, np.einsum("kd,kd->k", b.g, b.g))
        for b in lin:
            col_t += np.sum(b.G_theta**2, axis=0)
            cnt_t += b.rows
            col_g += np.asarray(b.G_gamma.multiply(b.G_gamma).sum(axis=0)).ravel()
        ct = 1.0 / _safe(np.sqrt(col_t / max(cnt_t, 1)))
        cg = 1.0 / _safe(np.sqrt(col_g))
        d_theta *= ct
        d_gamma *= cg
        for i, b in enumerate(soc):
            soc[i] = b.replace(
                G=b.G * ct[None, None, :],
                g=None if b.g is None else b.g * cg[b.gamma_index][:, None],
            )
        for i, b in enumerate(lin):
            lin[i] = replace(b, G_theta=b.G_theta * ct[None, :], G_gamma=sp.csr_matrix(b.G_gamma @ sp.diags(cg)))
    c_theta = problem.c_theta * d_theta
    c_gamma = problem.c_gamma * d_gamma
    # 3. an objective of unit size
    cmax = max(np.abs(c_theta).max(initial=0.0), np.abs(c_gamma).max(initial=0.0))
    cs = 1.0 / cmax if cmax > 0 else 1.0
    scaled = ConicProblem(c_theta * cs, c_gamma * cs, tuple(soc), tuple(lin), problem.theta_names)
    return scaled, Scaling(d_theta, d_gamma, tuple(cone_scale), tuple(row_scale))


def objective_scale(problem: ConicProblem, scaled: ConicProblem, scaling: Scaling) -> float:
    """Factor f with objective(problem) = f * objective(scaled) at corresponding points."""
    c = np.concatenate([problem.c_theta * scaling.d_theta, problem.c_gamma * scaling.d_gamma])
    cs = np.concatenate([scaled.c_theta, scaled.c_gamma])
    k = np.argmax(np.abs(cs)) if cs.size else 0
    return float(c[k] / cs[k]) if cs.size and cs[k] != 0 else 1.0
