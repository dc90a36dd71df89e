"""Cutting planes over a dense grid: check a solution beyond the design grid, grow the design grid.

The design grid is a subset of what is known about the plants: every measured point (measured data), or a
model evaluated on any grid. After every solve the solution is checked on the dense grid (all measured
points; a model's grid ``refine_factor`` times denser, refined on the model where a narrow peak between
its points could cross a bound); where it breaks an H-infinity bound or the Re-condition, frequencies are
added to the design grid (one per run of violating points) and the step is solved again.

Measured data cannot be refined between their points, and the verification confirms a level there only
where max(|W M|_k, |W M|_k+1) / cos(dphi_k / 2) < 1 (:mod:`frdsynth.verify.bounds`: two samples whose
phases differ by dphi straddle a lightly damped peak at cos(dphi / 2) of its height) and where the
parabola through the three points around a sampled maximum stays below 1. So that a design on adequately
sampled data ends verified, the design keeps the level at every measured point below ``kappa`` times the
bound, kappa the smaller cos(dphi / 2) of the point's two intervals and the parabola's rise, divided by
the weight's rise inside those intervals (:func:`frdsynth.verify.bounds.weight_rise`)
(:meth:`Refinement.kappa`), the phase steps dphi those of the current controller's map (they change
little from one linearisation to the next), never below the current controller's own level there (which
keeps it feasible: the derating tightens step by step). Points extrapolated beyond the measured band
(:attr:`frdsynth.frd.FRD.extrapolated`) are not derated, nor are their neighbours for an interval to them:
the verification evaluates the extrapolation on the dense grid itself, and estimates nothing between a
measured and an extrapolated point.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

import numpy as np

from .frd import FRD, Spectrum
from .maps import Evaluator
from .parametrization import Parametrization
from .problem.assemble import DesignData
from .spec import Spec
from .verify.bounds import LEVEL_FLOOR, MAX_STEP_RAD, parabola_peaks, refine_on_model, weight_rise

Oracle = Callable[[np.ndarray], tuple[FRD, dict[str, Spectrum]]]
KAPPA_SAFETY = 0.01


class Refinement:
    """The dense grid of one synthesis and the cutting-plane rules on it.

    Parameters
    ----------
    oracle : the plants (and spectra) on any grid of known frequencies, rad/s.
    dense_frd : the plants on the dense grid.
    spec, param : the specification (its H-infinity groups are checked) and the parametrisation.
    zoom : the oracle is a model: refine the dense grid on it where the samples cannot exclude a peak.
    max_new : frequencies added to the design grid per round, at most.
    """

    def __init__(self, oracle: Oracle, dense_frd: FRD, spec: Spec, param: Parametrization, *, zoom: bool,
                 max_new: int) -> None:
        self.oracle, self.zoom, self.max_new = oracle, zoom, max_new
        self.dense = Evaluator(dense_frd, replace(spec, objective=(), h2=()), param, {})
        self.added = 0

    def violations(self, theta: np.ndarray, reference, param: Parametrization, relax=None, *,
                   may_zoom: bool = True, kappa=None) -> np.ndarray:
        """Dense-grid indices where ``theta`` breaks a bound (each relaxed by ``relax``, derated by ``kappa``)
        or the Re-condition with respect to ``reference``; with a model, first refined where a peak could
        hide between points."""
        bad = self.dense.violations(theta, reference, param, relax, kappa)
        if bad.size == 0 and self.zoom and may_zoom:
            zoomed = refine_on_model(theta, self.dense, lambda om: self.oracle(om)[0])
            if zoomed.frd.omega.size > self.dense.frd.omega.size:
                self.dense = zoomed
                bad = self.dense.violations(theta, reference, param, relax)
        return bad

    @property
    def derates(self) -> bool:
        """Whether the design is derated for the verification's between-points estimate (measured data)."""
        return not self.zoom

    def kappa(self, reference, margin: float) -> tuple[np.ndarray, ...] | None:
        """Per H-infinity constraint, the derating (dense-grid N,) in (0, 1] at the reference controller
        (module docstring); None for a model (its grid is refined instead) or without a reference."""
        if not self.derates or reference is None:
            return None
        ev = self.dense
        ext = ev.frd.is_extrapolated
        ext_interval = ext[1:] | ext[:-1]
        ext_triple = np.zeros(ev.N, bool)
        ext_triple[1:-1] = ext[:-2] | ext[1:-1] | ext[2:]
        out = []
        for c, level in zip(ev.spec.hinf, ev.hinf_values(reference.theta, reference.param)):
            M = ev.map_at(reference.theta, c.map, c.channel, c.actuators, reference.param)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.abs(np.angle(M[:, 1:] / M[:, :-1]))
            step = np.minimum(np.nan_to_num(step, nan=np.pi), MAX_STEP_RAD)
            cos = np.where(ext_interval, 1.0, np.cos(step / 2).min(axis=0))  # (N - 1,) the worst plant per interval
            k = np.ones(ev.N)
            k[:-1] = np.minimum(k[:-1], cos)
            k[1:] = np.minimum(k[1:], cos)
            # a smooth maximum between coarse points: keep its three points below by the parabola's rise
            with np.errstate(divide="ignore", invalid="ignore"):
                rise = np.nan_to_num(level / parabola_peaks(level, ev.frd.omega), nan=1.0).min(axis=0)
            rise = np.where(ext_triple, 1.0, rise)
            k = np.minimum(k, rise)
            k[1:] = np.minimum(k[1:], rise[:-1])
            k[:-1] = np.minimum(k[:-1], rise[1:])
            # the weight asks more between two points than its samples (a bound's breakpoint between them):
            # the check multiplies its estimate by that rise
            w = np.where(ext_interval, 1.0, 1.0 / weight_rise(c.weight, ev.frd.omega))
            wk = np.ones(ev.N)
            wk[:-1] = np.minimum(wk[:-1], w)
            wk[1:] = np.minimum(wk[1:], w)
            k = k * wk
            # intervals whose samples are far below the bound cannot hide a peak above it (as the check); where
            # the estimate derates, a little more, for the new solution's own phase steps (a few per cent
            # larger than the reference's at most, cos(dphi/2) moves by less than a per cent then)
            top = level.max(axis=0)
            k = np.where((top >= LEVEL_FLOOR) & (k < 1.0) & ~ext, k * (1 - KAPPA_SAFETY), 1.0)
            out.append(np.minimum(1.0, np.maximum(k, top / (1 - margin) * (1 + 1e-9))))
        return tuple(out)

    def at_design(self, kappa: tuple[np.ndarray, ...] | None, dd: DesignData) -> tuple[np.ndarray, ...] | None:
        """The dense-grid deratings at the design grid's points (measured data: a subset of them)."""
        if kappa is None:
            return None
        idx = np.searchsorted(self.dense.frd.omega, dd.frd.omega)
        return tuple(k[idx] for k in kappa)

    def extend(self, dd: DesignData, bad: np.ndarray, spec: Spec) -> tuple[DesignData, np.ndarray]:
        """The design data with one new frequency per run of consecutive violating dense points (its
        middle), at most ``max_new``; returns it and the new frequencies (rad/s)."""
        new = pick(self.dense.frd.omega, bad, dd.frd.omega, self.max_new)
        if new.size == 0:
            return dd, new
        self.added += new.size
        omega = np.union1d(dd.frd.omega, new)
        f2, s2 = self.oracle(omega)
        return DesignData(f2, spec, dd.param, s2), new


def pick(omega_dense: np.ndarray, bad: np.ndarray, omega_design: np.ndarray, max_new: int) -> np.ndarray:
    """One new design frequency per run of consecutive violating dense points (its middle), at most
    ``max_new``, skipping frequencies already in the design grid."""
    runs = np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1)
    picks = np.array([omega_dense[r[len(r) // 2]] for r in runs])
    picks = picks[~np.isin(picks, omega_design)]
    if picks.size > max_new:
        picks = picks[np.linspace(0, picks.size - 1, max_new).round().astype(int)]
    return picks


class WorkingSet:
    """The H-infinity cones one step solves with: most of a group's cones are far from their bound at the
    solution (at N = 10000, two thirds of the paper problem's 540 000 cones), and every point can be
    checked afterwards at little cost. A group's cones are kept where the reference controller's level is
    at least ``level`` (and at their ``width`` neighbours on either side), and at every ``stride``-th point
    (a sparse cover); after
    a solve, the design points where the solution breaks a bound or the Re-condition are activated and the
    step is solved again (:meth:`add`), as the refinement does on the dense grid. Points the refinement
    adds are active. The H2 terms keep every point (no re-quadrature)."""

    def __init__(self, dd: DesignData, reference, *, level: float, stride: int, width: int) -> None:
        self.omega = dd.frd.omega.copy()
        self.masks_ = []
        for M in dd.hinf_values(reference.theta, reference.param):
            hot = M >= level
            m = hot.copy()
            for d in range(1, width + 1):
                m[:, d:] |= hot[:, :-d]
                m[:, :-d] |= hot[:, d:]
            m[:, ::stride] = True
            self.masks_.append(m)

    def masks(self, dd: DesignData) -> tuple[np.ndarray, ...]:
        """The active cones (l, N) per H-infinity constraint on ``dd``'s grid (new points active)."""
        i = np.clip(np.searchsorted(self.omega, dd.frd.omega), 0, self.omega.size - 1)
        known = self.omega[i] == dd.frd.omega
        return tuple(np.where(known[None, :], m[:, i], True) for m in self.masks_)

    def add(self, dd: DesignData, index: np.ndarray) -> int:
        """Activate every group's cones at the design points ``index`` of ``dd`` (and their neighbours);
        returns how many cones were newly activated."""
        if index.size == 0:
            return 0
        pts = np.unique(np.clip(np.concatenate([index - 1, index, index + 1]), 0, dd.N - 1))
        om = dd.frd.omega[pts]
        j = np.searchsorted(self.omega, om)
        known = (j < self.omega.size) & (self.omega[np.minimum(j, self.omega.size - 1)] == om)
        added = 0
        for m in self.masks_:
            jj = j[known]
            added += int((~m[:, jj]).sum())
            m[:, jj] = True
        return added

    def count(self, dd: DesignData) -> int:
        return int(sum(m.sum() for m in self.masks(dd)))
