"""The iterated convex program (METHOD section 8, the paper's Algorithm 1).

1. K_0 from the plain form (Pc = 1) of the H-infinity constraints (the paper's nominal controller).
2. Linearise at K_k, solve the phase-aligned SOCP, K_{k+1} := its solution; stop after ``iterations``
   steps or when the true objective decreases by less than ``rel_tol``.

The true objective cannot increase from one step to the next: the previous controller is feasible for
the next problem with a convex objective equal to its true objective, and the convex objective bounds the
true one from above (METHOD section 5).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from .controller import Controller
from .errors import InfeasibleError, SolverError
from .frd import FRD, Spectrum
from .parametrization import Parametrization
from .problem.assemble import DesignData, Evaluator, GroupValue, Reference
from .problem.cones import ConicProblem
from .solvers.base import Solution, SolverSettings, get_backend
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
    residuals: dict = field(default_factory=dict)


@dataclass(frozen=True)
class SynthesisResult:
    controller: Controller
    theta: np.ndarray
    history: tuple[IterationRecord, ...]
    spec: Spec
    param: Parametrization
    timing_s: dict = field(default_factory=dict)
    design_omega: np.ndarray | None = None
    refined_points: int = 0
    dense_frd: FRD | None = None

    @property
    def objective(self) -> float:
        return self.history[-1].objective

    @property
    def objective_history(self) -> list[float]:
        return [r.objective for r in self.history]


DENSE_MAX = 60000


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
    solver: str = "ipm",
    settings: SolverSettings | None = None,
    progress: Callable[[str], None] | None = None,
    oracle: Callable[[np.ndarray], tuple[FRD, dict[str, Spectrum]]] | None = None,
    refine_factor: int = 20,
    dense_omega: np.ndarray | None = None,
    max_refine: int = 8,
    max_new: int = 60,
    center_rounds: int = 1,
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
    solver : backend name: ``"ipm"`` (the structured interior-point method, default) or ``"clarabel"``.
    progress : called with one line per step.
    center_rounds : phase-aligned feasibility solves that re-centre K_0 before the H2 steps.
    oracle : optional model of the plants: ``oracle(omega) -> (FRD, spectra)`` on any grid. With it,
        every solution is checked on ``dense_omega`` (default: a grid 1.5 ``refine_factor`` times
        denser, at most ``DENSE_MAX`` points unless that is below 3x the design grid); frequencies where it breaks a bound or the Re-condition are added to the design grid
        and the step is solved again (at most ``max_refine`` times, ``max_new`` frequencies each).

    Raises
    ------
    InfeasibleError : the initial problem is infeasible (the message names the constraint group).
    SolverError : a solver failed numerically.
    """
    say = progress or (lambda _line: None)
    settings = settings or SolverSettings()
    backend = get_backend(solver)
    t_start = time.perf_counter()
    spectra = dict(spectra or {})
    dd = DesignData(frd, spec, param, spectra)
    history: list[IterationRecord] = []
    dense = None
    if oracle is not None:
        if dense_omega is None:
            # 1.5x: still refine_factor x the design grid after the refinement has added points
            # capped at DENSE_MAX points (but >= 3x the design grid): at N = 10000 the design grid is
            # already far finer than the narrowest resonance, and 300k oracle points cost ~10 s
            n_dense = min(int(1.5 * refine_factor * frd.omega.size), max(DENSE_MAX, 3 * frd.omega.size))
            dense_omega = np.linspace(frd.omega[0], frd.omega[-1], n_dense)
        omega_d = np.union1d(dense_omega, frd.omega)
        dfrd, _ = oracle(omega_d)
        dense = Evaluator(dfrd, replace(spec, objective=(), h2=()), param, {})
    added = 0

    def solve_step(kind: str, reference: Reference | None, *, with_objective=True, with_h2_constraints=True,
                   hinf_relax=None, refine=True):
        """Solve one convex problem; with a model oracle (and ``refine``), add the dense-grid frequencies
        where the solution breaks a bound or the Re-condition and solve again (cutting planes)."""
        nonlocal dd, added
        ta_total = ts_total = 0.0
        its = 0

        def done(sol, prob):
            # solve time and iterations of every refinement round of this step
            return replace(sol, solve_time_s=ts_total, iterations=its), prob, ta_total, dd.param

        for rnd in range(max_refine + 1):
            t0 = time.perf_counter()
            prob = dd.problem(reference, with_objective=with_objective, with_h2_constraints=with_h2_constraints,
                              hinf_relax=hinf_relax)
            ta_total += time.perf_counter() - t0
            sol = backend.solve(prob, settings, warm_start=None)
            ts_total += sol.solve_time_s
            its += sol.iterations
            if not sol.status.ok or dense is None or not refine or rnd == max_refine:
                return done(sol, prob)
            t0 = time.perf_counter()
            bad = dense.violations(sol.theta, reference, dd.param, hinf_relax)
            ta_total += time.perf_counter() - t0
            if bad.size == 0:
                return done(sol, prob)
            new = _pick(dense.frd.omega, bad, dd.frd.omega, max_new)
            added += new.size
            omega = np.union1d(dd.frd.omega, new)
            f2, s2 = oracle(omega)
            dd = DesignData(f2, spec, dd.param, s2)
            say(f"    refine: {bad.size} dense-grid violations, +{new.size} design frequencies "
                f"({new.min() / (2 * np.pi):.0f}-{new.max() / (2 * np.pi):.0f} Hz), now {omega.size} points")
        raise AssertionError("unreachable")

    def record(kind: str, sol: Solution, prob: ConicProblem, ta: float, note: str = "") -> IterationRecord:
        obj = dd.objective_at(sol.theta)
        groups = tuple(dd.group_values(sol.theta))
        res_ = {k: float(sol.info[k]) for k in ("primal_residual", "dual_residual", "relative_gap")
                if isinstance(sol.info.get(k), (int, float))}
        rec = IterationRecord(len(history), kind, sol.status.value, sol.objective, obj, groups,
                              sol.iterations, sol.solve_time_s, ta, sol.solver, prob.n_cones, sol.theta, note,
                              res_)
        history.append(rec)
        worst = ", ".join(f"{g.name} {g.worst:.3g}/{g.limit:.3g}" for g in groups)
        resid = ""
        if res_:
            resid = " (residuals " + ", ".join(f"{v:.1e}" for v in res_.values()) + ")"
        say(f"[{rec.index}] {kind:7s} objective {obj:.5g} (bound {sol.objective:.5g})  "
            f"{sol.iterations} IPM iterations{resid}, {sol.solve_time_s:.2f} s solve + {ta:.2f} s assembly, "
            f"{prob.n_cones} cones  | {worst}")
        return rec

    def fail(sol: Solution, prob: ConicProblem, what: str):
        if sol.status.infeasible:
            raise InfeasibleError(
                f"{what} is infeasible: " + diagnose_infeasibility(prob, sol, dd.frd.freq_hz, frd.plant_names)
            )
        raise SolverError(f"{what}: solver '{sol.solver}' stopped with status '{sol.status.value}' "
                          f"after {sol.iterations} iterations")

    # 1. K_0: the plain form (Pc = 1) of the H-infinity constraints, a feasibility problem as in the
    # paper. Fixed factors on the unit circle (an integrator) make the plain form infeasible
    # (Re(Delta (1 - z^-1) Y') > 0 near Nyquist): then the feasibility problem is solved without them,
    # and K_0 is a feasible controller with them, phase-aligned to it (same winding number,
    # METHOD section 3).
    note = ""
    reference = None
    unit_roots = param.fixed_den.size > 1 and bool(np.any(np.abs(np.abs(np.roots(param.fixed_den)) - 1) < 1e-9))
    if unit_roots:
        boot = Parametrization(param.order, param.channel_names, param.Ts, fixed_num=param.fixed_num)
        dd = DesignData(dd.frd, spec, boot, dd.spectra)
        sol, prob, ta, _ = solve_step("initial", None, with_objective=False, with_h2_constraints=False)
        if not sol.status.ok:
            fail(sol, prob, "the initial (plain-form H-infinity) problem without the fixed factors")
        note = "K_0 phase-aligned to a plain-form design without the fixed unit-circle factors"
        say(f"[-] feasibility without the fixed factors: {sol.iterations} IPM iterations, {sol.solve_time_s:.2f} s")
        dd = DesignData(dd.frd, spec, param, dd.spectra)
        reference = Reference(boot, sol.theta)
    # K_0 from the H-infinity constraints; the H2 constraints join in the re-centring step below, in the
    # phase-aligned form (their plain form is so conservative that the solver mostly fails on it)
    sol, prob, ta, _ = solve_step("initial", reference, with_objective=False, with_h2_constraints=False)
    if not sol.status.ok and len(spec.hinf) > 1:
        sol, prob, ta, reference, extra = _initial_by_relaxation(
            spec, lambda: dd, solve_step, reference, say, fail, first=sol)
        note = (note + "; " if note else "") + extra
    if not sol.status.ok:
        fail(sol, prob, "the initial (plain-form H-infinity) problem")
    # Re-centre: the plain form's feasible set is a conservative inner part of the true one; the
    # phase-aligned feasibility problem around K_0 is larger and its interior-point solution more
    # central (lower levels, a better linearisation point for the first H2 step).
    # It also brings in the H2 constraints: a K_0 that meets them (conservatively, so truly) makes the
    # first H2 step feasible.
    for _ in range(max(center_rounds, 1 if spec.h2 else 0)):
        sol_c, prob_c, ta_c, _ = solve_step("initial", Reference(param, sol.theta), with_objective=False,
                                            with_h2_constraints=bool(spec.h2))
        if not sol_c.status.ok:
            say(f"note: re-centring K_0 with the H2 constraints: {sol_c.status.value}; keeping K_0")
            break
        sol, prob, ta = sol_c, prob_c, ta + ta_c
    record("initial", sol, prob, ta, note)
    theta = sol.theta

    # 2. linearised H2 steps
    for _ in range(iterations):
        sol, prob, ta, _ = solve_step("h2", Reference(param, theta))
        if not sol.status.ok:
            fail(sol, prob, f"H2 step {len(history)}")
        prev = history[-1].objective
        rec = record("h2", sol, prob, ta)
        theta = sol.theta
        # K_0 ignores the objective and the H2 constraints, so the first step may go up; from then on
        # the true objective is monotone and a small decrease means convergence
        if rec.index >= 2 and (prev - rec.objective) < rel_tol * prev:
            say(f"relative decrease {(prev - rec.objective) / prev:.2e} below {rel_tol:g}: stop")
            break
    total = time.perf_counter() - t_start
    timing = {
        "total": total,
        "solve": sum(r.solve_time_s for r in history),
        "assemble": sum(r.assemble_time_s for r in history),
    }
    return SynthesisResult(param.controller(theta), theta, tuple(history), spec, param, timing,
                           design_omega=dd.frd.omega, refined_points=added,
                           dense_frd=None if dense is None else dense.frd)


def _initial_by_relaxation(spec, current_dd, solve_step, reference, say, fail, *, first, rounds: int = 12,
                           loose: float = 1e6):
    """K_0 when the plain form of all H-infinity constraints is infeasible (it is conservative: a
    U bound, for instance, then asks Re P~ > |W Delta X| for a phase-unaligned P~).

    Start from the constraints on S alone (plain form; the other groups relaxed by ``loose``, which
    leaves only their Re-condition, the stability of their loop), then tighten: every round solves the
    phase-aligned feasibility problem with each group relaxed to ||W M|| < gamma_g, gamma_g the group's
    current level; the interior-point solution lies inside the relaxed set, so the levels fall round
    by round until every gamma_g = 1. A group that stops falling is reported as infeasible. Every solve
    goes through ``solve_step`` (the caller's solver settings; the rounds with grid refinement), and the
    levels are evaluated on the design grid as refined so far (``current_dd()``).
    """
    eps = spec.margin
    is_s = [c.map == "S" for c in spec.hinf]
    if not any(is_s) or all(is_s):
        return first, None, 0.0, reference, ""
    say(f"note: the plain form is {first.status.value}; starting from the S constraints alone")
    # a starting point only (the rounds below are refined): no grid refinement
    sol, prob, ta, _ = solve_step("initial", reference, with_objective=False, with_h2_constraints=False,
                                  hinf_relax=tuple(1.0 if s_ else loose for s_ in is_s), refine=False)
    if not sol.status.ok:
        fail(sol, prob, "the initial (plain-form) problem with the S constraints alone")
    theta = sol.theta
    levels_prev = None
    for rnd in range(rounds):
        dd = current_dd()
        levels = [g.worst for g in dd.group_values(theta)[: len(spec.hinf)]]
        gam = tuple(max(1.0, w / (1 - 2 * eps)) for w in levels)
        say(f"    relax round {rnd}: levels " + ", ".join(f"{w:.3g}" for w in levels))
        if all(g_ == 1.0 for g_ in gam):
            return sol, prob, ta, reference, f"K_0 by relaxation from the S constraints ({rnd} rounds)"
        if levels_prev is not None and all(w >= 0.999 * wp for w, wp in zip(levels, levels_prev) if wp > 1):
            break
        levels_prev = levels
        ref = Reference(dd.param, theta)
        sol, prob, ta, _ = solve_step("initial", ref, with_objective=False, with_h2_constraints=False,
                                      hinf_relax=gam)
        if not sol.status.ok:
            fail(sol, prob, "the initial relaxation step")
        theta = sol.theta
    bad = [(c.name, w) for c, w in zip(spec.hinf, levels) if w > 1]
    raise InfeasibleError(
        "the initial problem could not meet " + ", ".join(f"'{n}' (best ||W M|| = {w:.3g})" for n, w in bad)
        + " by relaxation from the S constraints")


def _pick(omega_dense: np.ndarray, bad: np.ndarray, omega_design: np.ndarray, max_new: int) -> np.ndarray:
    """One new design frequency per run of consecutive violating dense points (its middle), at most
    ``max_new``, skipping frequencies already in the design grid."""
    runs = np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1)
    picks = np.array([omega_dense[r[len(r) // 2]] for r in runs])
    picks = picks[~np.isin(picks, omega_design)]
    if picks.size > max_new:
        picks = picks[np.linspace(0, picks.size - 1, max_new).round().astype(int)]
    return picks
