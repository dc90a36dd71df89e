"""One scaling for both backends (problem.scaling): the structured IPM and the Clarabel adapter use the same
``Scaling`` and see the same scaled problem; the factored and the dense sums of squares agree with a plain
pass-by-pass equilibration of the standard form; both backends reach the same optimum."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp

from frdsynth.errors import ValidationError
from frdsynth.maps import Reference
from frdsynth.problem.assemble import DesignData
from frdsynth.problem.cones import LinearBlock
from frdsynth.problem.scaling import Scaling, compute_scaling, equilibrate, factored_rows
from frdsynth.solvers.base import SolverSettings, Status, get_backend
from frdsynth.solvers.ipm_data import build
from frdsynth.solvers.ipm_kernels import kernel_threads

from _synth_shared import small_problem
from _synthetic import random_synthesis_problem

REL = 1e-12


@pytest.fixture(scope="module")
def problems():
    """A plain-form and a phase-aligned synthesis problem (factored rows) and a dense random problem
    whose equality row comes after its inequality rows (not the standard form's order)."""
    frd, spec, param, spectra = small_problem(n_plants=3, n_freq=30, seed=0, order=3)
    dd = DesignData(frd, spec, param, spectra)
    plain = dd.problem(None)
    theta = get_backend("ipm").solve(plain, SolverSettings()).theta
    aligned = dd.problem(Reference(param, theta))
    dense = random_synthesis_problem(10, 300, 100, seed=1, h2_terms=2)
    eq = LinearBlock("sum", np.ones((1, dense.n_theta)), sp.csr_matrix((1, dense.n_gamma)), np.zeros(1), "zero")
    dense = replace(dense, linear=dense.linear + (eq,))
    return {"plain": plain, "aligned": aligned, "dense": dense}


CASES = ["plain", "aligned", "dense"]


def _rel(a, b) -> float:
    """Largest relative difference of a from b, elementwise (0 where both are 0)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), np.finfo(float).tiny), initial=0.0))


def _assert_same_scaling(s: Scaling, r: Scaling, rel: float = REL) -> None:
    assert _rel(s.d_theta, r.d_theta) <= rel
    assert _rel(s.d_gamma, r.d_gamma) <= rel
    assert len(s.cone_scale) == len(r.cone_scale) and len(s.row_scale) == len(r.row_scale)
    for a, b in zip(s.cone_scale + s.row_scale, r.cone_scale + r.row_scale):
        assert a.shape == b.shape and _rel(a, b) <= rel
    assert _rel(s.objective_scale, r.objective_scale) <= rel


def _reference_scaling(problem, passes: int = 3) -> Scaling:
    """The scaling's definition (``problem.scaling`` module docstring) carried out literally on the dense
    standard form A (rows: zero, nonneg, then the cones), scaling A itself at every step."""
    q, A, _, cones = problem.to_standard()
    A = A.toarray()
    nt = problem.n_theta
    groups, o = [], 0  # (first row, rows, is a cone)
    for kind, dim, count in cones:
        if kind == "soc":
            groups += [(o + k * dim, dim, True) for k in range(count)]
            o += dim * count
        else:
            groups += [(o + r, 1, False) for r in range(dim)]
            o += dim
    scale = np.ones(len(groups))
    d = np.ones(A.shape[1])
    for _ in range(passes):
        for j, (a, m, cone) in enumerate(groups):
            size = np.sqrt(np.sum(A[a : a + m] ** 2) / (m if cone else 1))
            size = size if size > 0 else 1.0
            A[a : a + m] /= size
            scale[j] *= size
        col = np.sum(A**2, axis=0)
        col[:nt] /= A.shape[0]
        c = np.sqrt(col)
        c = np.where(c > 0, c, 1.0)
        A /= c[None, :]
        d /= c
    cmax = np.abs(q * d).max(initial=0.0)
    # back to the problem's blocks: linear rows (standard order: zero, then nonneg), cones per block
    lin_order = [i for kind in ("zero", "nonneg") for i, b in enumerate(problem.linear) if b.kind == kind and b.rows]
    row_scale, o = [np.ones(b.rows) for b in problem.linear], 0
    for i in lin_order:
        row_scale[i] = scale[o : o + problem.linear[i].rows]
        o += problem.linear[i].rows
    cone_scale = []
    for b in problem.soc:
        cone_scale.append(scale[o : o + b.count])
        o += b.count
    return Scaling(d[:nt], d[nt:], tuple(cone_scale), tuple(row_scale), 1.0 / cmax if cmax > 0 else 1.0)


@pytest.mark.parametrize("case", CASES)
def test_factored_and_dense_sums_match_the_definition(problems, case):
    p = problems[case]
    assert factored_rows(p) == (case != "dense")
    ref = _reference_scaling(p)
    _assert_same_scaling(compute_scaling(p, factored=False), ref)
    if factored_rows(p):
        _assert_same_scaling(compute_scaling(p, factored=True), ref)
    else:
        with pytest.raises(ValidationError):
            compute_scaling(p, factored=True)


@pytest.mark.parametrize("case", CASES)
def test_ipm_and_clarabel_see_one_scaled_problem(problems, case):
    """The Scaling each backend uses, and the scaled problem each builds from it: the IPM's layout
    (objective, right-hand side, G x and G^T v) against the standard form of Clarabel's scaled copy."""
    p = problems[case]
    data = build(p)
    scaled, s = equilibrate(p)
    _assert_same_scaling(data.scaling, s)
    q, A, b, _ = scaled.to_standard()
    assert _rel(data.c, q) <= REL
    assert _rel(data.h_flat(), b) <= REL
    rng = np.random.default_rng(0)
    absA = abs(A)
    x = rng.standard_normal((data.n, 2))
    v = rng.standard_normal((data.m, 2))
    with kernel_threads(data.n_cones):  # the kernels as the solver runs them (the parallel ones: test_solvers)
        gx, gtv = data.matvec(x), data.rmatvec(v)
    # rounding is relative to |A| |x|, not to the (possibly cancelling) result
    np.testing.assert_array_less(np.abs(gx - A @ x), REL * (absA @ np.abs(x)) + 1e-300)
    np.testing.assert_array_less(np.abs(gtv - A.T @ v), REL * (absA.T @ np.abs(v)) + 1e-300)


@pytest.mark.parametrize("case", CASES)
def test_backends_reach_one_optimum(problems, case):
    p = problems[case]
    ref, sol = (get_backend(b).solve(p, SolverSettings()) for b in ("clarabel", "ipm"))
    assert ref.status == Status.OPTIMAL and sol.status == Status.OPTIMAL
    assert sol.objective == pytest.approx(ref.objective, rel=1e-6, abs=1e-9)
