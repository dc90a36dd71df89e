"""A given controller on drives of a population: closed-loop stability with both actuators and with the PZT
failed, the RRO learning's convergence when the controller carries a table, and the benchmark's score.

Per drive (:func:`check_drive`):

* stability: the largest closed-loop eigenvalue radius of the drive's slow-rate lifted loop
  (:func:`frdsynth.hdd.stability.slow_closed_loop`), both actuators (DSA) and VCM only (PZT failed);
* learning (a controller with an ``rro_learning`` table): the spectral radius of the exact per-revolution
  map of loop state and table (:func:`frdsynth.hdd.rro_learning.lifted_radius`) in each mode whose loop is
  stable (an unstable loop has no converging table: its radius is left empty and the learning counts as
  diverging);
* score: the benchmark's time-domain simulation on the drive's own model, learning running (3 sigma(y_c)
  in % Tp, max |y_cp| in nm), only when the DSA loop is stable and its table converges: a drive that is
  unstable or whose table diverges is never scored.

:func:`check_population` runs it on the first drives of a seeded population (the default check of every
benchmark design's report: stability on all of them, the learning and the score, each a few hundred times
the cost of the eigenvalues, on the first :data:`DEFAULT_SCORED`); its record is
:meth:`PopulationCheck.as_dict`. Everything here computes in the calling process and prints nothing.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..controller import Controller
from ..errors import ValidationError

DEFAULT_DRIVES = 100
DEFAULT_SEED = 1
# measured on the shared 2-core machine: a drive's eigenvalues (both loops) 0.025 s, its score 0.33 s, the
# `learning` preset's 192-harmonic table's lifted radius (both loops) 0.6 s. Everything on 100 drives would
# add ~35 s to the ~100 s `best` design and ~95 s to the ~70 s `learning` one; stability on 100 with the
# score and the learning on the first 20 adds 8 s and ~20 s.
DEFAULT_SCORED = 20
WORST_SHOWN = 5
FORMAT = "frdsynth.population-check/1"


@dataclass(frozen=True)
class DriveCheck:
    """One drive with one controller (module docstring).

    ``pole_radius_dsa``, ``pole_radius_vcm_only``: largest closed-loop eigenvalue radius (stable: < 1);
    ``learning_radius_dsa``, ``learning_radius_vcm_only``: the table's lifted radius (converges: < 1), None
    without a table, when the learning was not checked or when that mode's loop is unstable;
    ``learning_checked``: the controller has a table and it was checked; ``three_sigma_pct`` (% Tp),
    ``max_abs_ycp_nm`` (nm): the score, None when not scored.
    """

    drive: str
    pole_radius_dsa: float
    pole_radius_vcm_only: float
    learning_checked: bool
    learning_radius_dsa: float | None = None
    learning_radius_vcm_only: float | None = None
    three_sigma_pct: float | None = None
    max_abs_ycp_nm: float | None = None

    @property
    def stable_dsa(self) -> bool:
        return self.pole_radius_dsa < 1.0

    @property
    def stable_vcm_only(self) -> bool:
        return self.pole_radius_vcm_only < 1.0

    @property
    def learning_converges(self) -> bool | None:
        """True when the table converges in both modes, False when it diverges in one (or a loop is
        unstable), None without a table or when it was not checked."""
        if not self.learning_checked:
            return None
        radii = (self.learning_radius_dsa, self.learning_radius_vcm_only)
        return all(r is not None and r < 1.0 for r in radii)

    def row(self) -> dict:
        """The columns of ``results.csv`` this check fills (:mod:`.results`)."""
        return {"three_sigma_pct": self.three_sigma_pct, "max_abs_ycp_nm": self.max_abs_ycp_nm,
                "stable_dsa": self.stable_dsa, "stable_vcm_only": self.stable_vcm_only,
                "learning_converges": self.learning_converges, "learning_radius_dsa": self.learning_radius_dsa,
                "learning_radius_vcm_only": self.learning_radius_vcm_only}

    def as_dict(self) -> dict:
        return {"drive": self.drive, "pole_radius_dsa": self.pole_radius_dsa,
                "pole_radius_vcm_only": self.pole_radius_vcm_only, **self.row()}


def check_drive(controller: Controller, drive, *, full: bool = True) -> DriveCheck:
    """Stability and (``full``) the learning's convergence and the benchmark score of ``controller`` on
    ``drive`` (a :class:`frdsynth.hdd.population.Drive` or a benchmark case); module docstring."""
    from ..hdd.rro_learning import lifted_radius
    from ..hdd.simulate import simulate
    from ..hdd.stability import slow_closed_loop

    poles = {v: slow_closed_loop(controller, drive, vcm_only=v).pole_radius() for v in (False, True)}
    learns = full and controller.rro_learning is not None
    learn = {v: lifted_radius(controller, drive, vcm_only=v) if learns and poles[v] < 1.0 else None
             for v in (False, True)}
    c = DriveCheck(drive.name, poles[False], poles[True], learns, learn[False], learn[True])
    dsa_learns = not learns or (learn[False] is not None and learn[False] < 1.0)
    if full and c.stable_dsa and dsa_learns:
        r = simulate(controller, cases=[drive]).cases[0]
        c = replace(c, three_sigma_pct=r.three_sigma_pct, max_abs_ycp_nm=r.max_abs_ycp_nm)
    return c


@dataclass(frozen=True)
class PopulationCheck:
    """A controller on the first ``len(checks)`` drives of population ``seed``; the learning and the score
    checked on the first ``scored`` of them; ``elapsed_s`` the wall time of the check (s)."""

    seed: int
    checks: tuple[DriveCheck, ...]
    scored: int
    elapsed_s: float

    def fraction(self, attr: str) -> float | None:
        """The fraction of drives for which the boolean ``attr`` is true (None when it is None for all)."""
        values = [getattr(c, attr) for c in self.checks]
        values = [v for v in values if v is not None]
        return float(np.mean(values)) if values else None

    def as_dict(self) -> dict:
        """The record's ``population`` extension: the check's settings and time, the fractions stable
        (DSA, VCM only, both) and converging, the score distribution of the scored drives, the worst
        drives (by score, and the least stable by pole radius), and every drive's check."""
        scores = np.array([c.three_sigma_pct for c in self.checks if c.three_sigma_pct is not None])
        by_score = sorted((c for c in self.checks if c.three_sigma_pct is not None),
                          key=lambda c: -c.three_sigma_pct)
        by_radius = sorted(self.checks, key=lambda c: -max(c.pole_radius_dsa, c.pole_radius_vcm_only))
        both = [c.stable_dsa and c.stable_vcm_only for c in self.checks]
        return {
            "format": FORMAT, "seed": self.seed, "drives": len(self.checks), "scored_drives": self.scored,
            "elapsed_s": self.elapsed_s, "population_model": _model(),
            "fraction_stable_dsa": self.fraction("stable_dsa"),
            "fraction_stable_vcm_only": self.fraction("stable_vcm_only"),
            "fraction_stable": float(np.mean(both)) if both else None,
            "fraction_learning_converges": self.fraction("learning_converges"),
            "three_sigma_pct": {"mean": float(scores.mean()) if scores.size else None,
                                "p95": float(np.percentile(scores, 95)) if scores.size else None,
                                "worst": float(scores.max()) if scores.size else None,
                                "values": scores.tolist()},
            "worst_by_score": [c.drive for c in by_score[:WORST_SHOWN]],
            "least_stable": [c.drive for c in by_radius[:WORST_SHOWN]],
            "checks": [c.as_dict() for c in self.checks],
        }


def _model() -> dict:
    """The population model's parameters (the default model: what :func:`check_population` draws from)."""
    from ..hdd.population import PopulationModel

    return {"name": "frdsynth.hdd.population.PopulationModel", **asdict(PopulationModel())}


def check_population(controller: Controller, *, drives: int = DEFAULT_DRIVES, seed: int = DEFAULT_SEED,
                     scored: int = DEFAULT_SCORED, progress=None) -> PopulationCheck:
    """:func:`check_drive` on drives ``drive-0000`` .. of population ``seed``
    (:func:`frdsynth.hdd.population.generate`): stability on all, the learning and the score on the
    first ``scored``.

    Parameters
    ----------
    drives : the number of drives (>= 1).
    scored : how many of them (the first) get the learning check and the time-domain score (0 .. drives).
    progress : optional callback for one line when done.
    """
    from .._threads import blas_threads
    from ..hdd.population import generate

    if isinstance(drives, bool) or not isinstance(drives, (int, np.integer)) or drives < 1:
        raise ValidationError(f"the population check needs a positive number of drives (got {drives!r})")
    if isinstance(scored, bool) or not isinstance(scored, (int, np.integer)) or not 0 <= scored <= drives:
        raise ValidationError(f"scored drives must be an integer in 0..{drives} (got {scored!r})")
    t0 = time.perf_counter()
    # thousands of small eigenvalue problems and matrix exponentials: BLAS threads only spin against each other
    with blas_threads():
        checks = tuple(check_drive(controller, d, full=k < scored) for k, d in enumerate(generate(drives, seed)))
    out = PopulationCheck(int(seed), checks, int(scored), time.perf_counter() - t0)
    if progress is not None:
        progress(f"population: {drives} drives of seed {seed} in {out.elapsed_s:.1f} s: "
                 f"{100 * out.fraction('stable_dsa'):.0f} % stable DSA, "
                 f"{100 * out.fraction('stable_vcm_only'):.0f} % VCM only"
                 + ("" if out.fraction("learning_converges") is None else
                    f", learning converges on {100 * out.fraction('learning_converges'):.0f} %"))
    return out
