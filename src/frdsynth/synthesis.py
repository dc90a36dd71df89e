"""The iterated convex program (METHOD section 8, the paper's Algorithm 1).

1. K_0 from the plain form (Pc = 1) of the H-infinity constraints (the paper's nominal controller), with
   the Re-condition of the H-infinity objectives' loops.
2. Linearise at K_k, solve the phase-aligned SOCP, K_{k+1} := its solution; stop after ``iterations``
   steps or when the true objective decreases by less than ``rel_tol``.

The true objective (H2 terms and H-infinity objectives) cannot increase from one step to the next: the
previous controller is feasible for the next problem with a convex objective equal to its true objective,
and the convex objective bounds the true one from above (METHOD section 5); a step whose solution would
raise it (the solver's inaccuracy) is not taken.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from .controller import Controller
from .errors import InfeasibleError, SolverError, ValidationError
from .formatting import hz, hz_band
from .frd import FRD, Spectrum
from .parametrization import Parametrization
from .maps import Evaluator, GroupValue, ObjectiveLevel, Reference
from .problem.assemble import DesignData, GroupForm
from .problem.cones import ConicProblem
from .refinement import Refinement, WorkingSet, pick
from .solvers.base import Solution, SolverSettings, Status, get_backend
from .spec import Spec
from .start import initial_solution
from .verify.poles import PoleEstimate, check_declared, estimate_poles_at_one


@dataclass(frozen=True)
class IterationRecord:
    """One solve: ``kind`` "initial" or "h2"; ``bound`` the convex objective; ``objective`` the true
    objective at the new controller; ``groups`` every constraint group's value there; ``levels`` every
    H-infinity objective's level there (the design grid's); ``previous_objective`` (H2 steps) the true
    objective of the step's reference controller on the same grid: the refinement may add design points
    during a step, and the objectives of two records are then on different grids (the quadrature of the
    H2 terms moves), while a step never raises the objective on its own grid."""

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
    levels: tuple[ObjectiveLevel, ...] = ()
    previous_objective: float | None = None


@dataclass(frozen=True)
class SynthesisResult:
    """A synthesis: the controller, its parameters, the iterations. ``design_omega``: the design grid's
    points that are data (measured points, or a model's), after refinement; ``extrapolated_omega``: those
    that are an extrapolation beyond the measured band (:attr:`frdsynth.frd.FRD.extrapolated`), rad/s."""

    controller: Controller
    theta: np.ndarray
    history: tuple[IterationRecord, ...]
    spec: Spec
    param: Parametrization
    timing_s: dict = field(default_factory=dict)
    design_omega: np.ndarray | None = None
    refined_points: int = 0
    dense_frd: FRD | None = None
    poles: PoleEstimate | None = None
    extrapolated_omega: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def objective(self) -> float:
        return self.history[-1].objective

    @property
    def objective_history(self) -> list[float]:
        return [r.objective for r in self.history]


DENSE_MAX = 60000
# K_0's plain form is tried on this many design points first (Run.plain_infeasible_on_subset)
SUBSET_POINTS = 1000
# on a design grid of more than PART_ABOVE points, K_0 (its plain form, phase 1, the re-centring) and every H2
# step but the last are solved on PART_POINTS of them (spread over the grid, with their own cutting planes
# from the dense grid and the whole grid) and kept when they are a reference for the whole grid (_Run._breaks);
# the last step is solved on the whole grid. At N = 10000 K_0's four solves over 450 000 cones took 12-17 s
# and the first step 20-25 s of the 46 s of solves; at N = 3000 the design took 21 s, 13.8 s with them
PART_ABOVE = 2000
PART_POINTS = 1000
MAX_NEW_PART = 60  # whole-grid frequencies added to the part per round, at most
# the working set of the H-infinity cones (refinement.WorkingSet), used when the reference sits on its bounds
# (largest level at least WS_ACTIVE of the bound, every H2 step after the first; on a grid of more than
# PART_ABOVE points a first step's comes from its solution on PART_POINTS points): cones kept where its level
# reaches WS_LEVEL (and a WS_WIDTH-th of the grid on either side), and at every WS_STRIDE-th point (at most
# WS_COVER points a plant: a sparse cover). Lower levels kept most of the grid: above crossover |S| stays
# within a factor 2 of its bound nearly everywhere
WS_ACTIVE = 0.98
WS_LEVEL = 0.9
WS_STRIDE = 8
WS_COVER = 256
WS_WIDTH = 300
# the solver's tolerances before the last H2 step (the next linearisation moves further than 1e-6)
LOOSE_TOL = 1e-6
# a problem the structured solver cannot finish goes to Clarabel up to this size (Clarabel's direct KKT
# factorisation took 4.3 GB at 150 000 cones, METHOD section 9)
FALLBACK_MAX_CONES = 100_000
RISE_TOL = 1e-5  # (the steps before the last solve to 1e-6) a step that raises the true objective by more than this fraction is not taken
REL_TOL = 1e-3  # the default stopping rule: a step that lowers the true objective by less than this fraction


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
        f"{hz_band(f.min(), f.max())} for {', '.join(plants[:5])}{'...' if len(plants) > 5 else ''}"
    )


def synthesize(
    frd: FRD,
    spec: Spec,
    param: Parametrization,
    *,
    spectra: dict[str, Spectrum] | None = None,
    iterations: int = 2,
    rel_tol: float = REL_TOL,
    solver: str = "ipm",
    settings: SolverSettings | None = None,
    progress: Callable[[str], None] | None = None,
    oracle: Callable[[np.ndarray], tuple[FRD, dict[str, Spectrum]]] | None = None,
    refine_factor: int = 20,
    dense_omega: np.ndarray | None = None,
    max_refine: int = 16,
    max_new: int = 60,
    center_rounds: int = 1,
    initial: Controller | None = None,
    poles: PoleEstimate | None = None,
    oracle_is_model: bool = True,
    working_set: bool = True,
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
        denser, at most ``DENSE_MAX`` points unless that is below 3x the design grid); frequencies where it
        breaks a bound or the Re-condition are added to the design grid and the step is solved again (at
        most ``max_refine`` times, ``max_new`` frequencies each).
    oracle_is_model : the oracle answers at any frequency (a model); then the dense grid is also refined
        where a narrow peak between its points could cross a bound. False for measured data (the oracle
        knows only the measured frequencies).
    working_set : solve every linearised step with the H-infinity cones near their bounds only, then check
        every point and re-solve with the ones the solution breaks (:class:`frdsynth.refinement.WorkingSet`);
        ``max_refine`` bounds these rounds and the refinement's together.
    initial : a stabilising controller to start from instead of the plain-form K_0 (order at most
        ``param.order``, the design's fixed factors included); phase 1 takes it within the bounds
        (:mod:`frdsynth.start`).
    poles : the plants' poles at z = 1 as read from the data (default: estimated from ``frd``); a spec
        whose ``poles_at_one`` disagrees with a determined count is refused.

    Raises
    ------
    ValidationError : ``spec.poles_at_one`` contradicts the data, or ``initial`` does not fit.
    InfeasibleError : no feasible start (the message names the constraint group and what to change), or
        an H2 bound that cannot be met.
    SolverError : a solver failed numerically.
    """
    poles = poles or estimate_poles_at_one(frd)
    check_declared(spec.poles_at_one, poles)
    run = _Run(frd, spec, param, spectra or {}, settings or SolverSettings(), solver, progress, oracle,
               refine_factor, dense_omega, max_refine, max_new, poles, oracle_is_model, working_set)
    theta = run.initial(center_rounds, initial)
    theta = run.h2_steps(theta, iterations, rel_tol)
    return run.result(theta)


class _Run:
    """The state of one synthesis: the design grid (refined as it goes), the dense grid of the model
    oracle, the solver and the iteration history. One method per phase."""

    def __init__(self, frd, spec, param, spectra, settings, solver, progress, oracle, refine_factor, dense_omega,
                 max_refine, max_new, poles, oracle_is_model, working_set):
        self.t_start = time.perf_counter()
        self.spec, self.param, self.settings, self.oracle = spec, param, settings, oracle
        self.plant_names = frd.plant_names
        self.say = progress or (lambda _line: None)
        self.backend = get_backend(solver)
        self.dd = DesignData(frd, spec, param, dict(spectra))
        self.max_refine = max_refine
        self.working_set = working_set
        self.loose = replace(settings, tol_gap=max(settings.tol_gap, LOOSE_TOL), tol_feas=max(settings.tol_feas, LOOSE_TOL))
        self.poles = poles
        self.history: list[IterationRecord] = []
        self.solver_time = 0.0  # every solve: the recorded steps, and the starts and refinement rounds
        self.solves = 0
        self.fallbacks = 0
        self.assemble_time = 0.0  # problem assembly and refinement checks of every solve
        self.refinement: Refinement | None = None
        self.part: DesignData | None = None  # PART_POINTS of a large design grid, with its own cutting planes
        self.part_size = 0
        self.in_part = False
        if oracle is not None:
            if dense_omega is None:
                # 1.5x: still refine_factor x the design grid after the refinement has added points, capped
                # at DENSE_MAX points (but >= 3x the design grid): at N = 10000 the design grid is already
                # far finer than the narrowest resonance, and 300k oracle points cost ~10 s
                n_dense = min(int(1.5 * refine_factor * frd.omega.size), max(DENSE_MAX, 3 * frd.omega.size))
                dense_omega = np.linspace(frd.omega[0], frd.omega[-1], n_dense)
            dfrd, _ = oracle(np.union1d(dense_omega, frd.omega))
            self.refinement = Refinement(oracle, dfrd, spec, param, zoom=oracle_is_model, max_new=max_new)

    @property
    def dense(self) -> Evaluator | None:
        """The dense grid's evaluator (every measured point, or the model's dense grid), or None."""
        return None if self.refinement is None else self.refinement.dense

    # ------------------------------------------------------------ one convex problem
    def solve_step(self, reference: Reference | None, *, with_objective=True, with_h2_constraints=True,
                   hinf_relax=None, refine=True, spec: Spec | None = None, phase1=None, objective_weight=1.0,
                   settings: SolverSettings | None = None, basis: Reference | None = None):
        """Solve one convex problem; with a model oracle (and ``refine``), add the dense-grid frequencies
        where the solution breaks a bound or the Re-condition and solve again (cutting planes).
        ``hinf_relax``: one factor per H-infinity constraint (its bound times it); ``phase1``: constraint
        index -> epigraph variable (:mod:`frdsynth.start`; ``hinf_relax`` holds their current levels);
        ``spec``: another specification on the same grid (diagnostic problems); ``settings``: the solver's
        for this step (default the run's); ``basis``: the controller whose active points make the working set
        (default: the reference when it sits on its bounds, else on a large grid the step's solution on a
        part of it). The solution's theta is the controller's (the epigraph variables dropped)."""
        ta_total = ts_total = 0.0
        its = 0
        own = spec is None and reference is not None and reference.param is self.param
        kappa = self.refinement.kappa(reference, self.spec.margin) if own and self.refinement is not None else None
        # (not for feasibility problems: their interior-point solution is a centre, of whichever cones are in)
        if not (own and self.working_set and with_objective):
            basis = None
        elif basis is None:
            if self._on_its_bounds(reference):
                basis = reference
            elif self._large() and phase1 is None:
                basis = self._predict(reference, settings)
        ws = (WorkingSet(self.dd, basis, level=WS_LEVEL, stride=max(WS_STRIDE, self.dd.N // WS_COVER),
                         width=max(1, self.dd.N // WS_WIDTH)) if basis is not None else None)
        n = len(self.spec.hinf)
        relax = hinf_relax or (1.0,) * n
        full = None
        for rnd in range(self.max_refine + 1):
            t0 = time.perf_counter()
            dd = self.dd if spec is None else DesignData(self.dd.frd, spec, self.dd.param, self.dd.spectra)
            forms = None
            if kappa is not None or ws is not None:
                kap = self.refinement.at_design(kappa, dd) if kappa is not None else (None,) * n
                act = ws.masks(dd) if ws is not None else (None,) * n
                # (no derating of phase 1's epigraph groups: their levels are above the bound anyway)
                forms = tuple(GroupForm(relax=r, kappa=None if phase1 and i in phase1 else k, active=a)
                              for i, (r, k, a) in enumerate(zip(relax, kap, act)))
            prob = dd.problem(reference, with_objective=with_objective, with_h2_constraints=with_h2_constraints,
                              hinf_relax=None if phase1 or forms else hinf_relax, forms=forms, phase1=phase1,
                              objective_weight=objective_weight)
            ta_total += time.perf_counter() - t0
            # a warm start where the solution is near a known point: the previous round's (the same problem with a
            # few cones more), or the reference (the H2 steps' solutions move little once they converge: the
            # paper preset's second step took 25 IPM iterations from it, 58 cold). Not for a feasibility
            # problem, whose interior-point solution is the centre the start would bias.
            start = None
            if with_objective and rnd > 0 and full is not None and full.size == prob.n_theta:
                start = full
            elif with_objective and rnd == 0 and own and prob.n_theta == reference.theta.size:
                start = reference.theta
            sol = self._solve(prob, settings or self.settings, start)
            full = sol.theta
            sol = replace(sol, theta=sol.theta[: dd.nt])
            ts_total += sol.solve_time_s
            self.solver_time += sol.solve_time_s
            self.solves += 1
            its += sol.iterations
            if not sol.status.ok or rnd == self.max_refine:
                break
            if ws is not None:
                # the working set first: design points whose cones were left out and that the solution breaks
                t0 = time.perf_counter()
                k_dd = self.refinement.at_design(kappa, dd) if kappa is not None else None
                missed = ws.add(dd, dd.violations(sol.theta, reference, dd.param, hinf_relax, k_dd))
                ta_total += time.perf_counter() - t0
                if missed:
                    self.say(f"    working set: +{missed} cones the solution breaks, now {ws.count(dd)} H-infinity "
                             f"cones of {dd.l * dd.N * n}")
                    continue
            if self.refinement is None or not refine:
                break
            t0 = time.perf_counter()
            bad = self.refinement.violations(sol.theta, reference, self.dd.param, hinf_relax,
                                             may_zoom=hinf_relax is None and self.dd.param is self.param, kappa=kappa)
            ta_total += time.perf_counter() - t0
            if bad.size == 0:
                break
            self.dd, new = self.refinement.extend(self.dd, bad, self.spec)
            if new.size == 0:  # only design points: nothing a cutting plane can add
                break
            self.say(f"    refine: {bad.size} dense-grid violations, +{new.size} design frequencies "
                     f"({hz_band(new.min() / (2 * np.pi), new.max() / (2 * np.pi))}), now {self.dd.N} points")
        self.assemble_time += ta_total
        # solve time and iterations of every refinement round of this step
        return replace(sol, solve_time_s=ts_total, iterations=its), prob, ta_total

    def record(self, kind: str, sol: Solution, prob: ConicProblem, ta: float, note: str = "",
               previous: float | None = None) -> IterationRecord:
        dd = self.dd
        obj = dd.objective_at(sol.theta)
        groups = tuple(dd.group_values(sol.theta))
        levels = tuple(dd.objective_levels(sol.theta))
        res_ = sol.info.residuals()
        rec = IterationRecord(len(self.history), kind, sol.status.value, sol.objective, obj, groups,
                              sol.iterations, sol.solve_time_s, ta, sol.solver, prob.n_cones, sol.theta, note, res_,
                              levels, previous)
        self.history.append(rec)
        worst = ", ".join([f"{g.name} {g.worst:.3g}/{g.limit:.3g}" for g in groups]
                          + [f"{v.name} {v.level:.4g} at {hz(v.where_hz)} Hz" for v in levels])
        resid = " (residuals " + ", ".join(f"{v:.1e}" for v in res_.values()) + ")" if res_ else ""
        self.say(f"[{rec.index}] {kind:7s} objective {obj:.5g} (bound {sol.objective:.5g})  "
                 f"{sol.iterations} IPM iterations{resid}, {sol.solve_time_s:.2f} s solve + {ta:.2f} s assembly, "
                 f"{prob.n_cones} cones  | {worst}")
        return rec

    def _on_its_bounds(self, reference: Reference) -> bool:
        """Whether the reference sits on its H-infinity bounds (an H2 step's solution): then the next
        solution's active points are near its own, and the working set predicts them; K_0, inside its
        bounds, moves too far in the first step."""
        return max(self.dd.group_values(reference.theta)[i].worst for i in range(len(self.spec.hinf))) \
            >= WS_ACTIVE * (1 - self.spec.margin) if self.spec.hinf else False

    def _solve(self, prob: ConicProblem, settings: SolverSettings, start) -> Solution:
        """One solve by the run's backend; where the structured solver stalls or runs out of iterations on a
        problem Clarabel can hold (``FALLBACK_MAX_CONES``), Clarabel solves it (and the record says so)."""
        sol = self.backend.solve(prob, settings, start=start)
        if (self.backend.name == "ipm" and sol.status in (Status.NUMERICAL_ERROR, Status.MAX_ITERATIONS)
                and prob.n_cones <= FALLBACK_MAX_CONES):
            why = "stalled" if sol.info.extra.get("stalled") else sol.status.value
            other = get_backend("clarabel").solve(prob, settings)
            self.say(f"    note: solver 'ipm' {why} after {sol.iterations} iterations; Clarabel: {other.status.value} "
                     f"in {other.iterations} iterations")
            self.fallbacks += 1
            # (both solves' time in the one returned: the caller counts it in solver_time)
            return replace(other, iterations=other.iterations + sol.iterations,
                           solve_time_s=other.solve_time_s + sol.solve_time_s)
        return sol

    def fail(self, sol: Solution, prob: ConicProblem, what: str):
        if sol.status.infeasible:
            raise InfeasibleError(
                f"{what} is infeasible: " + diagnose_infeasibility(prob, sol, self.dd.frd.freq_hz, self.plant_names))
        hint = " (try --solver clarabel)" if sol.solver == "ipm" else ""
        stall = " (its residuals stopped falling)" if sol.info.extra.get("stalled") else ""
        raise SolverError(f"{what}: solver '{sol.solver}' stopped with status '{sol.status.value}'{stall} "
                          f"after {sol.iterations} iterations{hint}")

    # ------------------------------------------------------------ 1. K_0
    def initial(self, center_rounds: int, initial: Controller | None) -> np.ndarray:
        """K_0 (:func:`frdsynth.start.initial_solution`: the given controller, the plain form, or a lead
        start, through phase 1 where needed), re-centred (with the H2 constraints) in the phase-aligned
        form. On a large design grid it is first sought on a part of it (:meth:`_initial_on_part`)."""
        found = self._initial_on_part(center_rounds) if initial is None and self._large() else None
        sol, prob, ta, note = found or self._initial(center_rounds, initial)
        self.record("initial", sol, prob, ta, note)
        return sol.theta

    def _large(self) -> bool:
        """Whether the design grid is large enough to solve on a part of it (never inside the part, which
        its cutting planes may grow beyond ``PART_ABOVE``)."""
        return self.dd.N > PART_ABOVE and not self.in_part

    @contextlib.contextmanager
    def _on_part(self):
        """Solve on the part of a large design grid: ``PART_POINTS`` design points spread over it, with the
        cutting planes every part solve adds (from the dense grid, and from the whole grid: kept for the
        next part solve; not counted as the design's refined points). Inside, ``self.dd`` is the part;
        yields the whole grid's data."""
        whole = self.dd
        if self.part is None:
            idx = self._part_index()
            self.part = self._data_at(whole, whole.frd.omega[idx])
            self.part_size = idx.size
        added = self.refinement.added if self.refinement is not None else 0
        self.dd, self.in_part = self.part, True
        try:
            yield whole
        finally:
            self.part, self.dd, self.in_part = self.dd, whole, False
            if self.refinement is not None:
                self.refinement.added = added

    def _part_index(self) -> np.ndarray:
        """The part's design points: ``PART_POINTS`` spread over the grid."""
        return np.unique(np.linspace(0, self.dd.N - 1, PART_POINTS).round().astype(int))

    def _data_at(self, whole: DesignData, omega: np.ndarray) -> DesignData:
        """The design data at the frequencies ``omega`` (the oracle's; without one, a subset of ``whole``'s:
        then nothing but design frequencies is added to the part)."""
        if self.oracle is not None:
            frd, spectra = self.oracle(omega)
        else:
            idx = np.searchsorted(whole.frd.omega, omega)
            frd = whole.frd.at(idx)
            spectra = {k: Spectrum(v.omega[idx], v.magnitude[:, idx], v.name) for k, v in whole.spectra.items()}
        return DesignData(frd, self.spec, self.param, spectra)

    def _where(self, whole: DesignData) -> str:
        """Inside :meth:`_on_part`: the part in words."""
        extra = self.dd.N - self.part_size
        return f"on {self.part_size} of the {whole.N} design points" + (f" (+{extra} cutting planes)" if extra else "")

    def _breaks(self, dd: DesignData, theta: np.ndarray) -> tuple[np.ndarray, str]:
        """Where ``theta`` is no reference for a linearisation on ``dd``: the design points where an
        H-infinity level exceeds 1 - margin/2 (the problem's bound at its reference is 1 - margin, met to the
        solver's tolerance), and, in words, those constraints and the H2 constraints above their bounds."""
        eps = self.spec.margin
        bad = np.zeros(dd.N, bool)
        words = []
        for c, M in zip(self.spec.hinf, dd.hinf_values(theta)):
            over = np.any(M > 1 - eps / 2, axis=0)
            if over.any():
                bad |= over
                words.append(f"{c.name} ({M.max():.5g} > {1 - eps / 2:.5g} at {int(over.sum())} points)")
        words += [f"{g.name} ({g.worst:.4g}/{g.limit:.4g})" for g in dd.h2_group_values(theta) if g.worst > g.limit]
        return np.flatnonzero(bad), ", ".join(words)

    def _initial_on_part(self, center_rounds: int):
        """K_0 found on the part of the grid (:meth:`_on_part`; phase 1's levels over every known point, as
        on the whole grid), kept when it is a reference for the whole grid (:meth:`_breaks`); None (K_0
        then sought on the whole grid) when it is not, or when the part gives no K_0 (a part proves
        nothing about the whole)."""
        with self._on_part() as whole:
            try:
                sol, prob, ta, note = self._initial(center_rounds, None)
            except (InfeasibleError, SolverError) as exc:
                sol, why = None, str(exc)
            where = self._where(whole)
        if sol is not None:
            _, broken = self._breaks(self.dd, sol.theta)
            if not broken:
                self.say(f"    K_0 {where}: every constraint met on all of them")
                return sol, prob, ta, (note + "; " if note else "") + f"found {where}"
            why = f"it breaks {broken} on the whole grid"
        self.say(f"note: K_0 {where}: {why}; seeking it on all of them")
        return None

    def _step_on_part(self, reference: Reference):
        """An H2 step before the last, solved on the part of a large grid (:meth:`_on_part`, the loose
        tolerance) with cutting planes from the whole grid: its design points where the solution's level
        exceeds 1 - margin/2 join the part and the step is solved again (at most ``max_refine`` rounds).
        Returns ((solution, problem, assembly time, note), None) when the solution is a reference for the
        whole grid (:meth:`_breaks`) and does not raise its objective: the last step, on the whole grid,
        then starts from a controller it holds; else (None, the solution as the working set's basis for
        the step on the whole grid, or None)."""
        its, ts, ta = 0, 0.0, 0.0
        with self._on_part() as whole:
            for _ in range(self.max_refine + 1):
                sol, prob, ta_r = self.solve_step(reference, settings=self.loose)
                its, ts, ta = its + sol.iterations, ts + sol.solve_time_s, ta + ta_r
                if not sol.status.ok:
                    break
                t0 = time.perf_counter()
                bad, broken = self._breaks(whole, sol.theta)
                new = pick(whole.frd.omega, bad, self.dd.frd.omega, MAX_NEW_PART) if bad.size else bad
                if new.size:
                    self.dd = self._data_at(whole, np.union1d(self.dd.frd.omega, new))
                ta += time.perf_counter() - t0
                self.assemble_time += time.perf_counter() - t0
                if not new.size:
                    break
                self.say(f"    part: {bad.size} whole-grid points above 1 - margin/2, +{new.size} design frequencies, "
                         f"now {self.dd.N} points")
            where = self._where(whole)
        sol = replace(sol, iterations=its, solve_time_s=ts)
        if not sol.status.ok:
            self.say(f"note: step {len(self.history)} {where}: '{sol.status.value}'; solving it on all of them")
            return None, None
        before, after = self.dd.objective_at(reference.theta), self.dd.objective_at(sol.theta)
        if not broken and (len(self.history) < 2 or after <= before * (1 + RISE_TOL)):
            return (sol, prob, ta, f"solved {where}"), None
        why = f"it breaks {broken}" if broken else f"it raises the objective from {before:.5g} to {after:.5g}"
        self.say(f"note: step {len(self.history)} {where}: {why} on the whole grid; solving it on all of them")
        return None, Reference(self.param, sol.theta)

    def _predict(self, reference: Reference, settings: SolverSettings | None) -> Reference | None:
        """The step from ``reference`` solved on the part of the grid without refinement: where its solution
        sits on its bounds predicts where the whole grid's will (the working set of a step whose reference
        is inside its bounds: on a large grid, a first H2 step that is also the last). None if it fails."""
        with self._on_part() as whole:
            sol, _prob, _ta = self.solve_step(reference, settings=settings or self.loose, refine=False)
            where = self._where(whole)
        self.say(f"    working set predicted by the step {where}: {sol.iterations} IPM iterations, "
                 f"{sol.solve_time_s:.2f} s")
        return Reference(self.param, sol.theta) if sol.status.ok else None

    def _initial(self, center_rounds: int, initial: Controller | None):
        """K_0 on the current design grid: (solution, problem, assembly time, note)."""
        spec, param = self.spec, self.param
        sol, prob, ta, note = initial_solution(self, initial)
        # Re-centre: the plain form's feasible set is a conservative inner part of the true one; the
        # phase-aligned feasibility problem around K_0 is larger and its interior-point solution more
        # central (lower levels, a better linearisation point for the first H2 step).
        # It also brings in the H2 constraints: a K_0 that meets them (conservatively, so truly) makes the
        # first H2 step feasible.
        for _ in range(max(center_rounds, 1 if spec.h2 else 0)):
            sol_c, prob_c, ta_c = self.solve_step(Reference(param, sol.theta), with_objective=False,
                                                  with_h2_constraints=bool(spec.h2))
            if not sol_c.status.ok:
                if spec.h2:
                    self._diagnose_h2(sol.theta)
                self.say(f"note: re-centring K_0 with the H2 constraints: {sol_c.status.value}; keeping K_0")
                break
            sol, prob, ta = sol_c, prob_c, ta + ta_c
        return sol, prob, ta, note

    def plain_infeasible_on_subset(self, reference: Reference | None) -> tuple[bool, int]:
        """Whether the plain form of the H-infinity constraints (K_0's feasibility problem) is infeasible on
        ``SUBSET_POINTS`` design points spread over the grid, and on how many: its constraints are a subset
        of the whole grid's, so then the whole problem is infeasible too, and its solve (at N = 10000 a
        certificate over 450 000 cones, 4.9 s) is not needed. (False, 0) on a grid not larger than that."""
        dd = self.dd
        if dd.N <= 2 * SUBSET_POINTS:
            return False, 0
        idx = np.unique(np.linspace(0, dd.N - 1, SUBSET_POINTS).round().astype(int))
        sub = DesignData(dd.frd.at(idx), replace(self.spec, objective=(), h2=()), dd.param, {})
        prob = sub.problem(reference, with_objective=False, with_h2_constraints=False)
        sol = self._solve(prob, self.settings, None)
        self.solver_time += sol.solve_time_s
        self.solves += 1
        return bool(sol.status.infeasible), int(idx.size)

    def levels(self, theta: np.ndarray, param: Parametrization | None = None) -> tuple[float, ...]:
        """The H-infinity constraints' levels max |W M| over every point known (the dense grid: every
        measured point, or the model's dense grid; else the design grid): no point the refinement can add
        holds a higher one, so a relaxation set from them keeps the controller feasible."""
        ev = self.dense if self.dense is not None else self.dd
        return tuple(float(M.max()) for M in ev.hinf_values(theta, param))

    def pole_count(self, A) -> int:
        """The loop's poles at z = 1 for the subset A: the data's count when determined, else the spec's."""
        r = self.poles.count([self.dd.frd.channel_names[j] for j in A])
        return self.spec.poles_at_one if r is None else r

    def _diagnose_h2(self, theta: np.ndarray) -> None:
        """Name an H2 constraint that cannot be met: minimise its own value from K_0 (two linearised
        steps, the other H2 constraints and the H-infinity objectives dropped, their loops kept stable); if
        even that stays above its bound, raise."""
        for hc in self.spec.h2:
            trial = replace(self.spec, objective=tuple(hc.terms), h2=(),
                            hinf=self.spec.hinf + self.spec.objective_loops, hinf_objective=())
            ref = theta
            best = np.inf
            for _ in range(2):
                sol, _prob, _ = self.solve_step(Reference(self.param, ref), with_h2_constraints=False, spec=trial,
                                                refine=False)
                if not sol.status.ok:
                    break
                ref = sol.theta
                dd = DesignData(self.dd.frd, trial, self.param, self.dd.spectra)
                vals = sum(dd.term_values(ref, t) for t in hc.terms)
                best = min(best, float(vals.mean() if hc.mode == "average" else vals.max()))
            if best > hc.bound:
                raise InfeasibleError(
                    f"H2 constraint '{hc.name}' cannot be met: the smallest value the design reaches is {best:.4g} "
                    f"(3σ = {3 * np.sqrt(best):.4g}), the bound {hc.bound:.4g} (3σ = {3 * np.sqrt(hc.bound):.4g}); "
                    "relax the bound, or the H-infinity bounds that limit it")

    # ------------------------------------------------------------ 2. linearised H2 steps
    def h2_steps(self, theta: np.ndarray, iterations: int, rel_tol: float) -> np.ndarray:
        for step in range(iterations):
            # the outer iteration needs no 1e-9 before its last step: the next linearisation moves further
            last = step == iterations - 1
            ref, done, basis, note = Reference(self.param, theta), None, None, ""
            if not last and self._large():
                done, basis = self._step_on_part(ref)
            if done is not None:
                sol, prob, ta, note = done
            else:
                sol, prob, ta = self.solve_step(ref, settings=None if last else self.loose, basis=basis)
            if not sol.status.ok:
                if self.spec.h2:
                    self._diagnose_h2(theta)
                if len(self.history) < 2:
                    self.fail(sol, prob, f"H2 step {len(self.history)}")
                # the previous controller is feasible here (below): a step that fails to find a point is the
                # solvers' failure on a problem whose reference sits on its bounds, not the specification's
                self.say(f"step {len(self.history)}: the solvers report '{sol.status.value}' on a problem the "
                         "previous controller meets: keeping the previous one; stop")
                break
            prev = self.history[-1].objective
            # From the second step on the previous controller is feasible with its own objective, so only the
            # solver's inaccuracy can raise the true objective (seen where a level falls far below the solver's
            # tolerances, near 1e-5): keep the better controller (both on the grid as refined so far).
            after, before = self.dd.objective_at(sol.theta), self.dd.objective_at(theta)
            if len(self.history) >= 2 and after > before * (1 + RISE_TOL):
                self.say(f"step {len(self.history)}: the solver's controller raises the objective from {before:.5g} "
                         f"to {after:.5g}: keeping the previous one; stop")
                break
            rec = self.record("h2", sol, prob, ta, note=note, previous=before)
            theta = sol.theta
            # K_0 ignores the objective and the H2 constraints, so the first step may go up; from then on
            # the true objective is monotone and a small decrease means convergence
            if rec.index >= 2 and (prev - rec.objective) < rel_tol * prev:
                self.say(f"relative decrease {(prev - rec.objective) / prev:.2e} below {rel_tol:g}: stop")
                break
        return theta

    def result(self, theta: np.ndarray) -> SynthesisResult:
        h = self.history
        timing = {"total": time.perf_counter() - self.t_start, "solve": self.solver_time, "solves": self.solves,
                  "fallbacks": self.fallbacks, "assemble": self.assemble_time}
        ext = self.dd.frd.is_extrapolated
        return SynthesisResult(self.param.controller(theta), theta, tuple(h), self.spec, self.param, timing,
                               design_omega=self.dd.frd.omega[~ext], extrapolated_omega=self.dd.frd.omega[ext],
                               refined_points=0 if self.refinement is None else self.refinement.added,
                               dense_frd=None if self.dense is None else self.dense.frd, poles=self.poles)
