"""Starting controllers for the synthesis, and phase 1: from any stabilising start to one that meets every
H-infinity bound.

The paper's K_0 comes from the plain form of the H-infinity constraints (Pc = 1), which is conservative:
with a double integrator it often has no solution at low order although simple controllers meet the
bounds easily. Any stabilising controller can start the phase-aligned iterations instead (METHOD section 3:
Re(P~ conj Pc) > 0 keeps the winding number of Pc). The strategies, in order (:func:`initial_solution`):

* a given controller (:func:`frdsynth.parametrization.theta_of` puts it into the design's parametrisation),
  whose stability is checked on every point the data hold (:func:`confirm_initial`);
* the plain form of every H-infinity constraint (the paper's K_0), else of the S constraints alone;
* :func:`lead_starts` searches a family of textbook loop shapes on the data: for a loop with r_eff poles at
  z = 1 (the plants' r plus fixed integrators of the controller), r_eff - 1 lead stages
  k ((1 + s/(w_c/a)) / (1 + s/(a w_c)))^m with an optional roll-off pole at b w_c (r_eff = 1: a gain with
  roll-off; r_eff = 0: a small gain), discretised by Tustin prewarped at the crossover w_c, with k putting
  the median loop gain over the plants at 1 at w_c. The crossover runs over the data's grid (from twice
  its lowest frequency to a quarter of its highest). A candidate must stabilise every plant and actuator
  subset of the spec (winding number of P~ on the data with the data's pole count); of those that meet
  every H-infinity bound the one with the highest crossover is kept (the best start for disturbance
  rejection), else the one with the smallest worst level max_g ||W M||_g.

Phase 1 (:func:`phase1`, REAL-DATA section 3) takes a stabilising start whose levels break some bounds
to one that meets them all by the convex-concave procedure: every violated group's squared level is an
epigraph variable t_g >= |W M|^2 (``problem.assemble``, epigraph form: t_g b >= |W N/Pc|^2 with b the
first-order lower bound of |P~/Pc|^2), the other groups keep their bounds, and the problem minimises
sum_g t_g / t_g(current); the current controller is feasible, so the true levels never increase. It
stops when every level is within the bound (then phase 2, the objective) or when the levels stall,
and then names the smallest levels reached, where and for which plant.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Protocol

import numpy as np

from .controller import Controller
from .errors import InfeasibleError, ValidationError
from .formatting import hz
from .frd import FRD
from .maps import Evaluator, Reference
from .parametrization import Parametrization, theta_of
from .problem.assemble import DesignData, Epigraph
from .spec import Spec
from .verify.checks import CheckStatus
from .verify.poles import PoleEstimate
from .verify.winding import stability_check, winding_numbers

LEAD_RATIOS = (2.0, 3.0, 4.0, 6.0)
ROLL_OFF = (4.0, 10.0, None)
CROSSOVERS = 40
LEAD_POINTS_MAX = 20_000
SMALL_GAINS = (0.1, 0.3, 0.5, 0.8)
PHASE1_ROUNDS = 60
PHASE1_STALL = 2  # convex-concave rounds in a row ...
PHASE1_PROGRESS = 0.02  # ... that remove less than this fraction of the remaining excess: stalled
# a centring round that removes less than this fraction of the excess hands over to the convex-concave
# rounds (centring creeps where the bounds are tight: 0.3 % a round on a lab plant)
PHASE1_CENTRE_PROGRESS = 0.25
# Phase 1's objective is the levels; where they reach their floors the optimal set is large and an interior
# point would return its centre, arbitrary for the objective: a small share of the spec's objective
# (relative to its value at the start) picks the point of that set that is best for phase 2.
PHASE1_OBJECTIVE_SHARE = 1e-2


class Phase1Stalled(InfeasibleError):
    """Phase 1 stopped above the bounds; ``excess``: how far its best controller stayed above them (the sum
    of log(level / target) over the groups above the target), to pick the best of several starts."""

    def __init__(self, message: str, excess: float):
        super().__init__(message)
        self.excess = excess


@dataclass(frozen=True)
class Start:
    """A starting controller in the design parametrisation: ``theta``, its H-infinity ``levels`` (one per
    constraint, ||W M|| on the design grid) and a description."""

    theta: np.ndarray
    levels: tuple[float, ...]
    description: str


def _first_order(c: float, w: float) -> np.ndarray:
    """(1 + s/w) under Tustin s = c (1 - z^-1)/(1 + z^-1), times (1 + z^-1): coefficients in z^-1."""
    return np.array([1 + c / w, 1 - c / w])


def _shape(leads: int, wc: float, a: float, b: float | None, Ts: float, max_order: int):
    """(den, num) in z^-1 of the shape with ``leads`` lead stages and unit gain, or None when it exceeds
    ``max_order``."""
    c = wc / np.tan(wc * Ts / 2)
    den, num = np.ones(1), np.ones(1)
    for _ in range(leads):
        num = np.convolve(num, _first_order(c, wc / a))
        den = np.convolve(den, _first_order(c, wc * a))
    if b is not None:
        num = np.convolve(num, [1.0, 1.0])
        den = np.convolve(den, _first_order(c, wc * b))
    if den.size - 1 > max_order:
        return None
    return den / den[0], num / den[0]


class StartCheck:
    """Levels and stability (winding number of P~ on the grid, with the given pole counts per actuator
    subset) of candidate starting controllers on a design grid."""

    def __init__(self, frd: FRD, spec: Spec, param: Parametrization, poles_count: dict):
        self.frd, self.param = frd, param
        self.ev = Evaluator(frd, replace(spec, objective=(), h2=()), param, {})
        self.subsets = self.ev.hinf_subsets()
        self.evs = {}
        for A in self.subsets:
            self.evs[A] = Evaluator(frd, replace(spec, objective=(), h2=(), poles_at_one=poles_count[A]), param, {})
        nyq = np.pi / frd.Ts
        self.at_nyq = abs(frd.omega[-1] - nyq) < 1e-9 * nyq

    def stable(self, theta: np.ndarray) -> bool:
        for A in self.subsets:
            ev = self.evs[A]
            P = np.concatenate([ev.P_low_at(theta, A), ev.P_at(theta, A)], axis=1)
            if np.min(np.abs(P)) <= 1e-12 * np.max(np.abs(P)):
                return False
            P0, Pt = ev.P_dc_affine(A)
            w = winding_numbers(P, p_dc=P0 + Pt @ theta, at_nyquist=self.at_nyq)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.abs(np.angle(P[:, 1:] / P[:, :-1]))
            if np.any(np.abs(w) >= 0.5) or np.nanmax(step) > np.radians(90):
                return False
        return True


def _crossover_picks(frd: FRD) -> np.ndarray:
    """Candidate crossover indices: ``CROSSOVERS`` points spread over the measured band (not over points
    extrapolated beyond it), an octave above its bottom to two below its top."""
    om = frd.omega
    data = ~frd.is_extrapolated
    lo, hi = om[data][0], om[data][-1]
    inside = np.flatnonzero(data & (om >= 2 * lo) & (om <= hi / 4))
    if inside.size == 0:
        inside = np.arange(om.size)
    return np.unique(inside[np.linspace(0, inside.size - 1, min(CROSSOVERS, inside.size)).round().astype(int)])


def _shapes(frd: FRD, picks: np.ndarray, r_eff: int, room: int) -> list[tuple]:
    """The candidate shapes: small gains where the loop has no pole at z = 1 (``(gain, None, family)``);
    else at every picked crossover the integrators' ``r_eff - 1`` lead stages and up to two more for the
    phase a plant's own roll-off takes (a corner below the crossover): ``(k, (den, num), family)``."""
    if r_eff == 0:
        return [(g, None, (0, None)) for g in SMALL_GAINS]
    shapes = []
    for k in picks:
        for leads in range(max(r_eff - 1, 0), r_eff + 2):
            for a in LEAD_RATIOS if leads else (1.0,):
                for b in ROLL_OFF:
                    s = _shape(leads, frd.omega[k], a, b, frd.Ts, room)
                    if s is not None:
                        shapes.append((k, s, (leads, b)))
    return shapes


def lead_starts(frd: FRD, spec: Spec, param: Parametrization, poles_count: dict, *, count: int = 4) -> list[Start]:
    """The best ``count`` stabilising lead/roll-off starts on the data (module docstring), best first, each
    of another shape (channel, number of lead stages, roll-off).

    ``poles_count``: the loop's poles at z = 1 per actuator subset (tuple of channel indices) of the spec.
    Raises ``InfeasibleError`` when no candidate stabilises every plant and subset.
    """
    cand = StartCheck(frd, spec, param, poles_count)
    common = set(range(frd.n_channels))
    for A in cand.subsets:
        common &= set(A)
    if not common:
        raise InfeasibleError("no actuator acts in every loop of the specification, so no single-channel start exists; "
                              "give one with --initial")
    fixed_int = int(np.sum(np.abs(np.roots(param.fixed_den) - 1) < 1e-9)) if param.fixed_den.size > 1 else 0
    om = frd.omega
    picks = _crossover_picks(frd)
    zi = np.exp(-1j * om * frd.Ts)
    fd = np.polyval(param.fixed_den[::-1], zi)
    eps = spec.margin
    r_eff = max(poles_count[A] for A in cand.subsets) + fixed_int
    dens, nums, info = [], [], []  # the candidates' polynomials; (label, (channel, family), crossover)
    for j in sorted(common, key=lambda j: -max(poles_count[A] for A in cand.subsets)):
        ch = frd.channel_names[j]
        fn = param.fixed_num.get(ch, np.ones(1))
        Gj = frd.response[:, j]
        room = min(param.order - (param.fixed_den.size - 1), param.order - (fn.size - 1))
        items = _shapes(frd, picks, r_eff, room)
        fnz = np.polyval(fn[::-1], zi)  # (Horner elementwise: at each point the value polyval gives there)
        # every candidate's gain at once: unit loop gain at its crossover, the median over the plants
        # (column by column, the same values as one candidate at a time)
        if r_eff == 0:
            base = np.abs(Gj * fnz / fd).max()
            gains = [g / base for g, _, _ in items]
        elif items:
            ks = np.array([it[0] for it in items])
            pn = np.array([np.polyval(num_c[::-1], zi[k]) for k, (_, num_c), _ in items])
            pd = np.array([np.polyval(den_c[::-1], zi[k]) for k, (den_c, _), _ in items])
            Kc = pn * fnz[ks] / (pd * fd[ks])
            gains = 1.0 / np.median(np.abs(Gj[:, ks] * Kc), axis=0)
        else:
            gains = []
        for item, gain in zip(items, gains):
            if r_eff == 0:
                g, _, family = item
                den_c, num_c = np.ones(1), np.ones(1)
                label = f"gain with max loop gain {g:g}"
            else:
                k, (den_c, num_c), family = item
                label = f"lead shape at {hz(frd.freq_hz[k])} Hz crossover, order {den_c.size - 1}"
            den = np.zeros(param.order + 1)
            d = np.convolve(param.fixed_den, den_c)
            den[: d.size] = d
            num = np.zeros((frd.n_channels, param.order + 1))
            nj = np.convolve(fn, gain * num_c)
            num[j, : nj.size] = nj
            dens.append(den)
            nums.append(num)
            info.append((f"{label} on channel {ch}", (j, family), 0.0 if r_eff == 0 else om[item[0]]))
    # every candidate's levels at once (the fleet's order-6 designs spent 1 of 2.6 s on them one by one),
    # in blocks of a few million values
    dens, nums = np.array(dens), np.array(nums)
    block = max(1, int(4e6 // max(1, frd.n_plants * om.size)))
    with np.errstate(all="ignore"):
        lv_all = np.concatenate([cand.ev.levels_of(dens[i:i + block], nums[i:i + block])
                                 for i in range(0, len(dens), block)]) if len(dens) else np.zeros((0, 0))
    found: list[tuple] = []  # (key, family, candidate index)
    for i, (_, family, wc) in enumerate(info):
        # (no constraint, H-infinity objectives only: every start meets them)
        top = float(np.max(lv_all[i], initial=0.0))
        if not np.isfinite(top):  # (P~ through 0 on the grid: not stable, checked below)
            top = np.inf
        key = (0.0, -wc, top) if top < 1 - 2 * eps else (top, 0.0, 0.0)
        found.append((key, family, i))
    # the best stabilising start of each family (channel, lead stages, roll-off), best first: phase 1 is local,
    # and starts of other shapes lead it into other basins. Stability (the costlier check: winding numbers
    # per actuator subset) is checked in that order, only until ``count`` families have a start: the same
    # starts as checking every candidate (the fleet's order-6 designs spent 2.2 of 4.5 s checking 1440)
    out, seen = [], set()
    for _, family, i in sorted(found, key=lambda f: f[0]):
        if family in seen:
            continue
        theta = param.theta_from_polynomials(dens[i], nums[i])
        if not np.all(np.isfinite(theta)) or not cand.stable(theta):
            continue
        seen.add(family)
        out.append(Start(theta, tuple(float(v) for v in lv_all[i]), info[i][0]))
        if len(out) == count:
            break
    if not out:
        raise InfeasibleError("no stabilising start was found: neither the plain form of the H-infinity constraints "
                              "nor a lead/roll-off search on the data stabilises every plant; give a stabilising "
                              "controller with --initial")
    return out


# ---------------------------------------------------------------- the strategies and phase 1
class Stepper(Protocol):
    """What the strategies need of a synthesis run (:class:`frdsynth.synthesis._Run`)."""

    spec: Spec
    param: Parametrization
    dd: DesignData  # the design grid as refined so far; replaced by the refinement
    dense: Evaluator | None  # every point the data hold (measured) or the model's dense grid
    refinement: object | None  # frdsynth.refinement.Refinement: the cutting planes on that grid
    poles: PoleEstimate
    say: Callable[[str], None]

    def solve_step(self, reference, **kw): ...

    def levels(self, theta: np.ndarray, param: Parametrization | None = None) -> tuple[float, ...]: ...

    def fail(self, sol, prob, what: str): ...

    def pole_count(self, A) -> int: ...

    def plain_infeasible_on_subset(self, reference) -> tuple[bool, int]: ...


def confirm_initial(run: Stepper, theta: np.ndarray) -> None:
    """Check that a given initial controller stabilises every plant and actuator subset of the spec on
    every point the data hold (the winding number of P~ with the data's pole count, the verification's
    own check): refuse it (``ValidationError``) when the data show it does not; say so, and go on, when
    the points cannot confirm it (the final verification decides)."""
    ev = run.dense if run.dense is not None else run.dd
    frd = ev.frd.without_extrapolated()
    for A in run.dd.hinf_subsets():
        chk = stability_check(theta, run.spec, run.param, frd, A, run.poles)
        names = "+".join(frd.channel_names[j] for j in A)
        if chk.status is CheckStatus.FAILED:
            raise ValidationError(f"the initial controller does not stabilise every plant with [{names}] acting, on "
                                  f"all {frd.omega.size} points of the data: {chk.detail}")
        if chk.status is CheckStatus.UNVERIFIED:
            run.say(f"note: the data cannot confirm that the initial controller stabilises every plant with [{names}] "
                    f"acting ({chk.detail}); starting from it anyway: the verification of the design decides")


def _excess(levels, target: float) -> float:
    """How far the levels are above the target: sum of log(level / target) over the violated groups."""
    return float(sum(np.log(w / target) for w in levels if w > target))


def phase1(run: Stepper, start: Start, *, reference_param: Parametrization | None = None, first=None):
    """From a stabilising ``start`` to a controller within every H-infinity bound (module docstring).

    Two kinds of rounds, both linearised at the current controller. While they make progress, centring
    rounds: every violated group relaxed to ||W M|| < its level / (1 - 2 eps), the feasibility problem's
    interior-point solution (central: a good linearisation point for phase 2; the levels fall by at least
    the margin's share each round, but never rise by more than it). When they stall, convex-concave rounds
    (:class:`frdsynth.problem.assemble.Epigraph`): the violated groups' squared levels minimised, their
    sum relative to the current ones, with a small share of the objective; the true levels never rise.
    ``reference_param``: the parametrisation of ``start.theta`` (default the design's); ``first``: the
    (solution, problem) that produced the start, returned when it already meets every bound. Returns
    (solution, problem, assembly time, note); raises ``InfeasibleError`` naming the smallest levels
    reached when the convex-concave rounds stall too."""
    spec = run.spec
    eps = spec.margin
    target = 1.0 - 2 * eps
    param = reference_param or run.param
    theta = start.theta
    levels = run.levels(theta, param)  # over every known point, not only the design grid
    sol, prob = first if first is not None else (None, None)
    ta = 0.0
    run.say(f"    start: {start.description}; levels " + ", ".join(f"{w:.4g}" for w in levels))
    best = (_excess(levels, target), levels, theta)
    mode, stalled, rounds, ccp_started, best_before = "centre", 0, [], False, np.inf
    for rnd in range(PHASE1_ROUNDS):
        if all(w <= target for w in levels):
            if sol is None:  # a start that meets every bound: centre it in the phase-aligned form
                sol, prob, ta_r = run.solve_step(Reference(param, theta), with_objective=False,
                                                 with_h2_constraints=False)
                ta += ta_r
                if not sol.status.ok:
                    run.fail(sol, prob, "the phase-aligned problem at the start")
            kinds = ", ".join(f"{rounds.count(k)} {k}" for k in ("centring", "convex-concave") if k in rounds)
            return sol, prob, ta, f"K_0 by phase 1 from {start.description} ({kinds or 'no'} rounds)"
        ref = Reference(param, theta)
        if mode == "centre":
            gam = tuple(max(1.0, w / target) for w in levels)
            sol, prob, ta_r = run.solve_step(ref, with_objective=False, with_h2_constraints=False, hinf_relax=gam)
        else:
            # cap t at its current value: the objective's share must not buy a higher level
            viol = {i: Epigraph(f"t:{c.name}", 1.0 / w**2, w**2, floor=target**2, cap=w**2)
                    for i, (c, w) in enumerate(zip(spec.hinf, levels)) if w > target}
            j0 = run.dd.objective_at(theta) if param is run.param else np.nan
            weight = PHASE1_OBJECTIVE_SHARE / j0 if np.isfinite(j0) and j0 > 0 else 0.0
            sol, prob, ta_r = run.solve_step(ref, with_objective=weight > 0, with_h2_constraints=False, phase1=viol,
                                             hinf_relax=tuple(w if i in viol else 1.0 for i, w in enumerate(levels)),
                                             objective_weight=weight)
        ta += ta_r
        rounds.append("centring" if mode == "centre" else "convex-concave")
        if not sol.status.ok:
            # the round's relaxations hold the current controller (its own levels): a failure is the solvers'
            # on a problem at the limit of what they resolve, and phase 1 ends with the best levels reached
            run.say(f"    phase 1 round {rnd}: the solvers report '{sol.status.value}' from a controller the "
                    "problem holds; phase 1 stops here")
            break
        theta, param = sol.theta, run.param
        before = _excess(levels, target)
        levels = run.levels(theta)
        now = _excess(levels, target)
        run.say(f"    phase 1 round {rnd} ({rounds[-1]}): levels " + ", ".join(f"{w:.4g}" for w in levels))
        if now < best[0]:
            best = (now, levels, theta)
        if mode == "centre":
            # after the convex-concave rounds have started, one centring round follows each of them
            if ccp_started or now > (1 - PHASE1_CENTRE_PROGRESS) * before:
                mode = "ccp"
            continue
        ccp_started = True
        stalled = stalled + 1 if now > (1 - PHASE1_PROGRESS) * best_before else 0
        best_before = min(best_before, now)
        if stalled >= PHASE1_STALL:
            break
        mode = "centre"
    raise Phase1Stalled(_stall_message(run, best[2], start, len(rounds)), best[0])


def _stall_message(run: Stepper, theta: np.ndarray, start: Start, rounds: int) -> str:
    """The smallest levels phase 1 reached, where and for which plant, and what to change."""
    ev = run.dense if run.dense is not None else run.dd
    f = ev.frd.freq_hz
    target = 1.0 - 2 * run.spec.margin
    bad, held = [], []
    ext = ev.frd.is_extrapolated
    for c, M in zip(run.spec.hinf, ev.hinf_values(theta)):
        i, k = np.unravel_index(np.argmax(M), M.shape)
        where = f"at {hz(f[k])} Hz for {ev.frd.plant_names[i]}" + (
            " (beyond the measured band, on the extrapolated plant)" if ext[k] else "")
        if M[i, k] > target:
            bad.append(f"'{c.name}' (smallest level reached {M[i, k]:.4g} where {target:.4g} is needed, {where})")
        elif M[i, k] > 0.99 * target:
            held.append(f"'{c.name}' ({where})")
    at_bound = f", held back by {', '.join(held)} at its bound" if held else ""
    return (f"phase 1 could not meet {', '.join(bad)} from {start.description} at order {run.param.order}{at_bound}: "
            f"the levels stopped falling after {rounds} rounds (phase 1 takes every level to {target:.4g}, the bound "
            f"less twice the margin {run.spec.margin:g}); raise the order, relax the bounds near those frequencies, "
            "or narrow the bands where they apply")


def initial_solution(run: Stepper, initial: Controller | None):
    """K_0 by the strategies of the module docstring, through phase 1 where a start breaks a bound.
    Returns (solution, problem, assembly time, note)."""
    if initial is not None:
        theta0 = theta_of(initial, run.param)
        confirm_initial(run, theta0)
        return phase1(run, Start(theta0, run.levels(theta0), "the given initial controller"))
    try:
        return _plain(run)
    except InfeasibleError as plain_error:
        run.say(f"note: {plain_error}; searching a stabilising lead start on the data")
        counts = {A: run.pole_count(A) for A in run.dd.hinf_subsets()}
        # every measured point (stability and crossovers on the design grid alone miss what lies between its
        # points), unless that is a model's large dense grid
        data = run.dense.frd if run.dense is not None and run.dense.N <= LEAD_POINTS_MAX else run.dd.frd
        errors = []
        try:
            for start in lead_starts(data, run.spec, run.param, counts):
                try:
                    return phase1(run, start)
                except InfeasibleError as exc:
                    errors.append(exc)
                    run.say(f"note: {exc}")
        except InfeasibleError as exc:  # no stabilising candidate at all
            errors.append(exc)
        # the start whose phase 1 came closest (an error without levels, none stabilising, only if alone)
        best = min(errors, key=lambda e: getattr(e, "excess", np.inf))
        starts = sum(isinstance(e, Phase1Stalled) for e in errors)
        of = f" (the closest of {starts} starts)" if starts > 1 else ""
        raise InfeasibleError(f"{best}{of} (the plain form, the paper's K_0, is infeasible too: {plain_error})") from None


def _plain(run: Stepper):
    """The paper's K_0: the plain form (Pc = 1) of the H-infinity constraints, a feasibility problem.
    Fixed factors on the unit circle (an integrator) make the plain form infeasible
    (Re(Delta (1 - z^-1) Y') > 0 near Nyquist): then it is solved without them, and K_0 is a feasible
    controller with them, phase-aligned to it (same winding number, METHOD section 3). When the
    plain form of all groups is infeasible, K_0 by phase 1 from the S constraints alone."""
    spec, param = run.spec, run.param
    note = ""
    reference = None
    unit_roots = param.fixed_den.size > 1 and bool(np.any(np.abs(np.abs(np.roots(param.fixed_den)) - 1) < 1e-9))
    if unit_roots:
        boot = Parametrization(param.order, param.channel_names, param.Ts, fixed_num=param.fixed_num)
        run.dd = DesignData(run.dd.frd, spec, boot, run.dd.spectra)
        sol, prob, _ = run.solve_step(None, with_objective=False, with_h2_constraints=False)
        run.dd = DesignData(run.dd.frd, spec, param, run.dd.spectra)
        if not sol.status.ok:
            run.fail(sol, prob, "the initial (plain-form H-infinity) problem without the fixed factors")
        note = "K_0 phase-aligned to a plain-form design without the fixed unit-circle factors"
        run.say(f"[-] feasibility without the fixed factors: {sol.iterations} IPM iterations, "
                f"{sol.solve_time_s:.2f} s")
        reference = Reference(boot, sol.theta)
    # K_0 from the H-infinity constraints; the H2 constraints join in the re-centring step (their plain
    # form is so conservative that the solver mostly fails on it)
    relaxable = len(spec.hinf) > 1 and any(c.map == "S" for c in spec.hinf) and not all(c.map == "S" for c in spec.hinf)
    # (infeasible on a subset of the points: infeasible on all of them, no need to solve it there)
    on_subset, n_subset = run.plain_infeasible_on_subset(reference) if relaxable else (False, 0)
    if on_subset:
        run.say(f"note: the plain form is primal infeasible (on {n_subset} of the {run.dd.N} design points, so on "
                "all); starting from the S constraints alone")
    else:
        sol, prob, ta = run.solve_step(reference, with_objective=False, with_h2_constraints=False)
        if not sol.status.ok and relaxable:
            run.say(f"note: the plain form is {sol.status.value}; starting from the S constraints alone")
    if on_subset or (relaxable and not sol.status.ok):
        sol, prob, ta, extra = _relax_from_s(run, reference)
        note = (note + "; " if note else "") + extra
    if not sol.status.ok:
        run.fail(sol, prob, "the initial (plain-form H-infinity) problem")
    return sol, prob, ta, note


def _relax_from_s(run: Stepper, reference, loose: float = 1e6):
    """K_0 when the plain form of all H-infinity constraints is infeasible (it is conservative: a U
    bound, for instance, then asks Re P~ > |W Delta X| for a phase-unaligned P~): start from the
    constraints on S alone (plain form; the other groups relaxed by ``loose``, which leaves only their
    Re-condition, the stability of their loop), then phase 1."""
    is_s = [c.map == "S" for c in run.spec.hinf]
    # a starting point only (phase 1 refines): no grid refinement
    sol, prob, _ = run.solve_step(reference, with_objective=False, with_h2_constraints=False,
                                  hinf_relax=tuple(1.0 if s_ else loose for s_ in is_s), refine=False)
    if not sol.status.ok:
        run.fail(sol, prob, "the initial (plain-form) problem with the S constraints alone")
    start = Start(sol.theta, run.levels(sol.theta), "the S constraints alone")
    return phase1(run, start, reference_param=run.dd.param, first=(sol, prob))
