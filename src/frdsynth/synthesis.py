"""The iterated convex program (METHOD section 8, the paper's Algorithm 1).

1. K_0 from the plain form (Pc = R) of the H-infinity constraints, with the plain-form H2 objective
   (the paper's nominal controller has no objective; a bounded objective helps the interior-point solver).
2. Linearise at K_k, solve the phase-aligned SOCP, K_{k+1} := its solution; stop after ``iterations``
   steps or when the true objective decreases by less than ``rel_tol``.

The true objective cannot increase from one step to the next: the previous controller is feasible for
the next problem with a convex objective equal to its true objective, and the convex objective bounds the
true one from above (METHOD section 5).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .controller import Controller
from .errors import InfeasibleError, SolverError
from .frd import FRD, Spectrum
from .parametrization import Parametrization
from .problem.assemble import DesignData, GroupValue
from .problem.cones import ConicProblem
from .solvers.base import Solution, SolverSettings, Status, get_backend
from .spec import Spec


@dataclass(frozen=True)
class IterationRecord:
    """One solve: ``kind`` "initial" or "h2"; ``bound`` the convex objective; ``objective`` the true
    objective at the new controller; ``groups`` every constraint group's value there."""

    index: int
    kind: str
    status: str
    bound: float
    objective: float
    groups: tuple[GroupValue, ...]
    ipm_iterations: int
    solve_time_s: float
    assemble_time_s: float
    solver: str
    cones: int
    theta: np.ndarray
    note: str = ""


@dataclass(frozen=True)
class SynthesisResult:
    controller: Controller
    theta: np.ndarray
    history: tuple[IterationRecord, ...]
    spec: Spec
    param: Parametrization
    timing_s: dict = field(default_factory=dict)

    @property
    def objective(self) -> float:
        return self.history[-1].objective

    @property
    def objective_history(self) -> list[float]:
        return [r.objective for r in self.history]


def diagnose_infeasibility(problem: ConicProblem, sol: Solution, freq_hz: np.ndarray, plant_names) -> str:
    """Name the constraint group (and frequencies, plants) that carry the infeasibility certificate."""
    if not sol.dual_soc:
        return "no certificate available"
    mass = []
    for blk, z in zip(problem.soc, sol.dual_soc):
        zn = np.linalg.norm(z, axis=1) if z.size else np.zeros(0)
        scale = np.linalg.norm(blk.G, axis=(1, 2)) if blk.count else np.zeros(0)
        mass.append(zn * np.maximum(scale, 1e-300))
    totals = np.array([m.sum() for m in mass])
    if not np.any(totals > 0):
        return "the certificate is zero on every cone group"
    b = int(np.argmax(totals))
    blk, m = problem.soc[b], mass[b]
    top = np.argsort(m)[::-1][: max(3, int(0.02 * m.size))]
    top = top[m[top] > 0.05 * m[top[0]]]
    f = freq_hz[blk.freq_index[top]]
    plants = sorted({plant_names[i] for i in blk.plant[top]})
    share = totals[b] / totals.sum()
    return (
        f"constraint group '{blk.name}' ({share:.0%} of the certificate), tightest at "
        f"{f.min():.0f}-{f.max():.0f} Hz for {', '.join(plants[:5])}{'...' if len(plants) > 5 else ''}"
    )


def synthesize(
    frd: FRD,
    spec: Spec,
    param: Parametrization,
    *,
    spectra: dict[str, Spectrum] | None = None,
    iterations: int = 2,
    rel_tol: float = 1e-3,
    solver: str = "clarabel",
    settings: SolverSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> SynthesisResult:
    """Design K = X/Y for all plants of ``frd`` (see the module docstring).

    Parameters
    ----------
    frd : the design grid's frequency responses (plants x channels x N).
    spec : constraints and objective.
    param : order, channels and fixed factors of the controller.
    spectra : disturbance spectra on the grid, by name (design units).
    iterations : maximum number of linearised H2 steps after K_0.
    rel_tol : stop when the true objective decreases by less than this fraction.
    solver : backend name (``"clarabel"`` or ``"ipm"``).
    progress : called with one line per step.

    Raises
    ------
    InfeasibleError : the initial problem is infeasible (the message names the constraint group).
    SolverError : a solver failed numerically.
    """
    say = progress or (lambda _line: None)
    settings = settings or SolverSettings()
    backend = get_backend(solver)
    t_start = time.perf_counter()
    dd = DesignData(frd, spec, param, spectra)
    history: list[IterationRecord] = []
    freq_hz = frd.freq_hz

    def run(kind: str, theta_c, **opts) -> tuple[Solution, ConicProblem, float]:
        t0 = time.perf_counter()
        prob = dd.problem(theta_c, **opts)
        ta = time.perf_counter() - t0
        return backend.solve(prob, settings, warm_start=None), prob, ta

    def record(kind: str, sol: Solution, prob: ConicProblem, ta: float, note: str = "") -> IterationRecord:
        obj = dd.objective_at(sol.theta)
        groups = tuple(dd.group_values(sol.theta))
        rec = IterationRecord(len(history), kind, sol.status.value, sol.objective, obj, groups,
                              sol.iterations, sol.solve_time_s, ta, sol.solver, prob.n_cones, sol.theta, note)
        history.append(rec)
        worst = ", ".join(f"{g.name} {g.worst:.3g}/{g.limit:.3g}" for g in groups)
        say(f"[{rec.index}] {kind:7s} objective {obj:.5g} (bound {sol.objective:.5g})  "
            f"{sol.iterations} IPM iterations, {sol.solve_time_s:.2f} s solve + {ta:.2f} s assembly, "
            f"{prob.n_cones} cones  | {worst}")
        return rec

    def fail(sol: Solution, prob: ConicProblem, what: str):
        if sol.status.infeasible:
            raise InfeasibleError(
                f"{what} is infeasible: " + diagnose_infeasibility(prob, sol, freq_hz, frd.plant_names)
            )
        raise SolverError(f"{what}: solver '{sol.solver}' stopped with status '{sol.status.value}' "
                          f"after {sol.iterations} iterations")

    # 1. K_0: plain-form H-infinity constraints with the plain-form H2 objective (a conservative bound
    # that keeps the problem bounded); if the solver fails on it, H-infinity constraints alone.
    sol, prob, ta = run("initial", None, with_h2_constraints=False)
    note = ""
    if not sol.status.ok:
        first = sol.status.value
        sol, prob, ta = run("initial", None, with_objective=False, with_h2_constraints=False)
        if not sol.status.ok:
            fail(sol, prob, "the initial (plain-form H-infinity) problem")
        note = f"plain form with the H2 objective: {first}; K_0 from the H-infinity constraints alone"
        say(f"note: {note}")
    record("initial", sol, prob, ta, note)
    theta = sol.theta

    # 2. linearised H2 steps
    for _ in range(iterations):
        sol, prob, ta = run("h2", theta)
        if not sol.status.ok:
            fail(sol, prob, f"H2 step {len(history)}")
        prev = history[-1].objective
        rec = record("h2", sol, prob, ta)
        theta = sol.theta
        if prev > 0 and np.isfinite(prev) and (prev - rec.objective) < rel_tol * prev:
            say(f"relative decrease {(prev - rec.objective) / prev:.2e} below {rel_tol:g}: stop")
            break
    total = time.perf_counter() - t_start
    timing = {
        "total": total,
        "solve": sum(r.solve_time_s for r in history),
        "assemble": sum(r.assemble_time_s for r in history),
    }
    return SynthesisResult(param.controller(theta), theta, tuple(history), spec, param, timing)
