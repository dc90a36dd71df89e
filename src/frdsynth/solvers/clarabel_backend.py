"""Clarabel through its direct API: a thin adapter (data -> solve -> solution)."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..problem.cones import ConicProblem
from ..problem.scaling import equilibrate
from .base import Solution, SolverInfo, SolverSettings, Status, process_peak_rss_mb


def _status(native) -> Status:
    import clarabel

    S = clarabel.SolverStatus
    table = {
        S.Solved: Status.OPTIMAL,
        S.AlmostSolved: Status.ALMOST_OPTIMAL,
        S.PrimalInfeasible: Status.PRIMAL_INFEASIBLE,
        S.AlmostPrimalInfeasible: Status.PRIMAL_INFEASIBLE,
        S.DualInfeasible: Status.DUAL_INFEASIBLE,
        S.AlmostDualInfeasible: Status.DUAL_INFEASIBLE,
        S.MaxIterations: Status.MAX_ITERATIONS,
        S.MaxTime: Status.MAX_ITERATIONS,
    }
    return table.get(native, Status.NUMERICAL_ERROR)


class ClarabelBackend:
    name = "clarabel"

    def solve(self, problem: ConicProblem, settings: SolverSettings, *, start: np.ndarray | None = None) -> Solution:
        # Clarabel's Python interface takes no starting point: ``start`` is ignored
        import clarabel

        scaled, scaling = equilibrate(problem)
        q, A, b, cones = scaled.to_standard()
        native_cones = []
        for kind, dim, count in cones:
            if kind == "zero":
                native_cones.append(clarabel.ZeroConeT(dim))
            elif kind == "nonneg":
                native_cones.append(clarabel.NonnegativeConeT(dim))
            else:
                native_cones.extend([clarabel.SecondOrderConeT(dim)] * count)
        opts = clarabel.DefaultSettings()
        opts.verbose = bool(settings.verbose)
        opts.max_iter = int(settings.max_iter)
        opts.tol_gap_abs = settings.tol_gap
        opts.tol_gap_rel = settings.tol_gap
        opts.tol_feas = settings.tol_feas
        n = q.size
        P = sp.csc_matrix((n, n))
        t0 = time.perf_counter()
        solver = clarabel.DefaultSolver(P, q, sp.csc_matrix(A), b, native_cones, opts)
        t_setup = time.perf_counter() - t0
        sol = solver.solve()
        elapsed = time.perf_counter() - t0
        status = _status(sol.status)
        x = np.asarray(sol.x, dtype=float)
        z = np.asarray(sol.z, dtype=float)
        nt = problem.n_theta
        theta, gamma = scaling.unscale_primal(x[:nt], x[nt:])
        # dual variables per block, in the row order of to_standard()
        off = sum(dim for kind, dim, _ in cones if kind != "soc")
        dual_soc = []
        for blk in scaled.soc:
            m = blk.count * blk.dim
            dual_soc.append(z[off : off + m].reshape(blk.count, blk.dim) if blk.count else np.zeros((0, blk.dim)))
            off += m
        dual_soc = scaling.unscale_dual_soc(tuple(dual_soc))
        obj = problem.objective(theta, gamma) if status.ok else float("nan")
        return Solution(
            status=status,
            theta=theta,
            gamma=gamma,
            objective=obj,
            iterations=int(sol.iterations),
            solve_time_s=elapsed,
            solver=self.name,
            dual_soc=dual_soc,
            info=SolverInfo(
                primal_residual=float(sol.r_prim),
                dual_residual=float(sol.r_dual),
                relative_gap=float(abs(sol.obj_val - sol.obj_val_dual)
                                   / max(1.0, abs(sol.obj_val), abs(sol.obj_val_dual))),
                native_status=str(sol.status),
                setup_time_s=t_setup,
                rows=int(A.shape[0]),
                cols=int(n),
                peak_rss_mb=process_peak_rss_mb(),
            ),
        )
