"""Cutting planes over a dense grid: check a solution beyond the design grid, grow the design grid.

The design grid is a subset of what is known about the plants: every measured point (measured data), or a
model evaluated on any grid. After every solve the solution is checked on the dense grid (all measured
points; a model's grid ``refine_factor`` times denser, refined on the model where a narrow peak between
its points could cross a bound); where it breaks an H-infinity bound or the Re-condition, frequencies are
added to the design grid (one per run of violating points) and the step is solved again.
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
from .verify.bounds import refine_on_model

Oracle = Callable[[np.ndarray], tuple[FRD, dict[str, Spectrum]]]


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
                   may_zoom: bool = True) -> np.ndarray:
        """Dense-grid indices where ``theta`` breaks a bound (each relaxed by ``relax``) or the Re-condition
        with respect to ``reference``; with a model, first refined where a peak could hide between points."""
        bad = self.dense.violations(theta, reference, param, relax)
        if bad.size == 0 and self.zoom and may_zoom:
            zoomed = refine_on_model(theta, self.dense, lambda om: self.oracle(om)[0])
            if zoomed.frd.omega.size > self.dense.frd.omega.size:
                self.dense = zoomed
                bad = self.dense.violations(theta, reference, param, relax)
        return bad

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

    def above(self, theta: np.ndarray, level: float) -> np.ndarray:
        """Dense-grid indices where some H-infinity constraint's |W M| exceeds ``level``."""
        bad = np.zeros(self.dense.N, bool)
        for M in self.dense.hinf_values(theta):
            bad |= np.any(M > level, axis=0)
        return np.flatnonzero(bad)


def pick(omega_dense: np.ndarray, bad: np.ndarray, omega_design: np.ndarray, max_new: int) -> np.ndarray:
    """One new design frequency per run of consecutive violating dense points (its middle), at most
    ``max_new``, skipping frequencies already in the design grid."""
    runs = np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1)
    picks = np.array([omega_dense[r[len(r) // 2]] for r in runs])
    picks = picks[~np.isin(picks, omega_design)]
    if picks.size > max_new:
        picks = picks[np.linspace(0, picks.size - 1, max_new).round().astype(int)]
    return picks
