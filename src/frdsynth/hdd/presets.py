"""Design presets for the benchmark: the paper's specification and our best one.

Both use the benchmark's exact slow-rate FRD (``benchmark_frd``) and design spectra (METHOD section 7),
in nm. The weights below are our choices where the paper gives only plots:

* ``paper`` (METHOD section 4): |S| <= 6 dB (DSA) and 9.5 dB (VCM only), |U_vcm| bounded (DSA and VCM
  only, every case), objective d_p + d_f, PZT stroke 3 sigma(y_cp) <= 50 nm averaged over the cases,
  p = 12, 2 H2 steps, equally spaced points up to 25.2 kHz.
* ``best``: the same loop-shaping bounds without the U bound, RRO added to the objective (through T),
  order 30 and 5 H2 steps (order and steps both help: at N = 300 the worst 3 sigma(y_c) is 8.7 % Tp at
  p = 12 with 6 steps, 8.2 % at p = 20, 6.9 % at p = 30 with 8 steps).
* ``learning`` (the default of ``--rro-learning``): ``best`` at order 44 with the stroke bound
  3 sigma(y_cp) <= 35 nm on each case (with the 50 nm bound on the average, order 40 reaches max |y_cp|
  = 59 nm in the simulation; with 40 nm on the average, order 44 reaches 64 nm in case 4).

Both add 20 log-spaced points from 5 Hz up to the first equally spaced point: the equally spaced grid's
first point is 84 Hz at N = 300, and below it the rigid body and d_f (large at low frequency) are
otherwise invisible to the H2 terms (METHOD section 3's pitfall shows up there first).

Margin beyond the 9 corners (issue 17): ``best`` and ``learning`` also design on a few drives of a
population (:class:`RobustDrives`): the H2 terms stay on the 9 cases, and on each drive the loop must
keep |S| <= 8 dB with both actuators and <= 12 dB with the PZT failed, which holds every one of its
closed-loop poles inside the unit circle by the same winding-number argument as the cases' bounds. Designed
on the cases alone (``hdd design --cases-only``), ``best`` scores 6.842 % Tp and is unstable on 1 of 200
drives of the default population (seed 1) with both actuators and on 6 with the PZT failed; ``learning``'s
feedback on 0 and 23. The drives were chosen by rounds: design, check 500 drives of a population
wider than the default (3 % frequency and 20 % damping spread instead of 2 % and 15 %: the drives at
the tails of the default one are its bulk), add the 4 with the largest pole radius above 0.999, repeat.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..spec import H2Constraint, H2Term, HinfConstraint, Spec, Weight
from .lifting import design_grid
from .population import Drive, PopulationModel, generate_drive

STROKE_3SIGMA_NM = 50.0
LEARNING_STROKE_3SIGMA_NM = 35.0
LEARNING_ORDER = 44
LOW_POINTS = 20
LOW_START_HZ = 5.0


# the population the design drives are taken from: wider than the default model's (see the module doc)
TUNING_MODEL = PopulationModel(freq_sigma=0.03, damping_sigma=0.2)
TUNING_SEED = 1000
# the drives on which a learning table must converge besides the cases and the design drives: wider still
# (with 200 drives of TUNING_MODEL, the table diverged on 2 of 200 drives of seed 2 with the PZT failed,
# lifted radius 1.0007; with these, none of seeds 1-4)
LEARNING_MODEL = PopulationModel(freq_sigma=0.04, damping_sigma=0.25)
LEARNING_POPULATION = 300
LEARNING_SEED = 2000


@dataclass(frozen=True)
class RobustDrives:
    """Population drives a preset designs on besides the 9 cases, for margin on the drives it will meet.

    ``indices`` of the population ``seed`` of ``model`` (:func:`frdsynth.hdd.population.generate_drive`);
    on each, |S| <= ``s_dsa_db`` (both actuators) and <= ``s_vcm_db`` (PZT failed), looser than the cases'
    6 and 9.5 dB: the drives are there for stability, and their bounds cost the cases' score little.
    The H2 terms (objective and stroke) stay on the cases (:attr:`frdsynth.spec.Spec.h2_plants`).
    """

    indices: tuple[int, ...]
    seed: int = TUNING_SEED
    model: PopulationModel = TUNING_MODEL
    s_dsa_db: float = 8.0
    s_vcm_db: float = 12.0

    def drives(self) -> list[Drive]:
        return [generate_drive(k, self.seed, self.model) for k in self.indices]

    def learning_drives(self) -> list[Drive]:
        """The drives on which an RRO-learning table must converge besides the cases: the design drives and
        the first ``LEARNING_POPULATION`` of ``LEARNING_SEED`` of ``LEARNING_MODEL``."""
        return self.drives() + [generate_drive(k, LEARNING_SEED, LEARNING_MODEL) for k in range(LEARNING_POPULATION)]

    def constraints(self, plants: tuple[int, ...]) -> tuple[HinfConstraint, ...]:
        """The drives' |S| bounds, on the plants ``plants`` (the drives' indices in the design's FRD)."""
        return (
            HinfConstraint("S", Weight.bound(10 ** (self.s_dsa_db / 20)), plants=plants,
                           name=f"Hinf S (DSA) ≤ {self.s_dsa_db:g} dB on {len(plants)} population drives"),
            HinfConstraint("S", Weight.bound(10 ** (self.s_vcm_db / 20)), actuators=VCM_ONLY, plants=plants,
                           name=f"Hinf S (VCM only) ≤ {self.s_vcm_db:g} dB on {len(plants)} population drives"),
        )

    def as_dict(self) -> dict:
        from dataclasses import asdict

        return {"seed": self.seed, "indices": list(self.indices), "model": asdict(self.model),
                "s_dsa_db": self.s_dsa_db, "s_vcm_db": self.s_vcm_db,
                "learning_population": {"seed": LEARNING_SEED, "drives": LEARNING_POPULATION,
                                        "model": asdict(LEARNING_MODEL)}}


# chosen by the rounds of the module doc on 500 drives of TUNING_SEED (the feedback of each preset)
BEST_DRIVES = RobustDrives((129, 473, 485, 375, 340, 349, 248, 108, 45, 475))
LEARNING_DRIVES = RobustDrives((340, 349, 108, 248, 351, 425, 159, 479, 45, 475, 53, 378))


@dataclass(frozen=True)
class Preset:
    """A named benchmark design: specification, order, iterations, fixed integrator, the population
    drives it designs on besides the cases (``robust``; None: the cases alone), and the instants a period
    its objective weighs the position at (``intersample``, :func:`intersample_spec`)."""

    name: str
    spec: Spec
    order: int
    iterations: int
    integrator: bool
    description: str
    robust: RobustDrives | None = None
    intersample: int = 1


def preset_grid(n_points: int) -> np.ndarray:
    """``n_points`` equally spaced frequencies up to Nyquist plus ``LOW_POINTS`` log-spaced ones below
    the first, rad/s."""
    if n_points < 10:
        raise ValidationError(f"--points must be at least 10 (got {n_points})")
    om = design_grid(n_points)
    low = np.geomspace(2 * np.pi * LOW_START_HZ, om[0], LOW_POINTS, endpoint=False)
    return np.union1d(low[low < om[0]], om)


def _stroke(bound_nm: float = STROKE_3SIGMA_NM, mode: str = "average") -> H2Constraint:
    return H2Constraint(
        (H2Term("Y", "d_p", channel="pzt"), H2Term("Y", "d_f", channel="pzt")),
        (bound_nm / 3) ** 2,
        mode=mode,
        name=f"H2 PZT stroke 3σ(y_cp) ≤ {bound_nm:g} nm" + (" (each case)" if mode == "each" else ""),
    )


VCM_ONLY = ("vcm",)


def intersample_spec(spec: Spec, intersample: int) -> Spec:
    """``spec`` with its objective on the position between the samples: each H2 objective term of the
    position (maps S and T) becomes the average of the same term at the ``intersample`` instants of
    :func:`frdsynth.hdd.lifting.fast_offsets` (the sampled one and the outputs ``fast{m}`` of
    :func:`frdsynth.hdd.benchmark_frd` with the same ``intersample``), each with 1/``intersample`` of its
    scale. The benchmark scores 3 sigma(y_c) over every fast instant, the mean of the 20 offsets'
    variances: the sampled y_d alone leaves out the ripple between the samples, up to 2 % Tp on some drives
    (README, "The position between the samples"). The stroke constraint stays on the sampled PZT output.
    ``intersample`` 1: ``spec`` itself."""
    from dataclasses import replace

    from .lifting import fast_offsets, fast_output

    offsets = fast_offsets(intersample)
    if len(offsets) == 1:
        return spec
    terms = []
    for t in spec.objective:
        if t.map not in ("S", "T") or t.output is not None:
            terms.append(t)
            continue
        terms += [replace(t, scale=t.scale / len(offsets), output=fast_output(m) if m else None) for m in offsets]
    return replace(spec, objective=tuple(terms), name=f"{spec.name}, y_c at {len(offsets)} instants")


def paper_spec() -> Spec:
    u_bound = Weight.piecewise_db([1000, 4000, 6000, 25200], [30, 26, 20, 20], inverse=True)
    return Spec(
        hinf=(
            HinfConstraint("S", Weight.bound(2.0), name="Hinf S (DSA) ≤ 6 dB"),
            HinfConstraint("S", Weight.bound(3.0), actuators=VCM_ONLY, name="Hinf S (VCM only) ≤ 9.5 dB"),
            HinfConstraint("U", u_bound, channel="vcm", name="Hinf U_vcm (DSA)"),
            HinfConstraint("U", u_bound, channel="vcm", actuators=VCM_ONLY, name="Hinf U_vcm (VCM only)"),
        ),
        objective=(H2Term("S", "d_p"), H2Term("S", "d_f")),
        h2=(_stroke(),),
        poles_at_one=2,
        name="paper",
    )


def best_spec() -> Spec:
    return Spec(
        hinf=(
            HinfConstraint("S", Weight.bound(2.0), name="Hinf S (DSA) ≤ 6 dB"),
            HinfConstraint("S", Weight.bound(3.0), actuators=VCM_ONLY, name="Hinf S (VCM only) ≤ 9.5 dB"),
        ),
        objective=(H2Term("S", "d_p"), H2Term("S", "d_f"), H2Term("T", "rro")),
        h2=(_stroke(),),
        poles_at_one=2,
        name="best",
    )


def learning_spec() -> Spec:
    """``best``'s constraints and objective with the stroke bound on each case: the higher order that RRO
    learning pays off with moves more of the control to the PZT, and max |y_cp| must stay below 50 nm in
    every case (the average bound let case 4 reach 64 nm at order 44)."""
    spec = best_spec()
    return Spec(hinf=spec.hinf, objective=spec.objective, h2=(_stroke(LEARNING_STROKE_3SIGMA_NM, "each"),),
                poles_at_one=2, name="learning")


def get_preset(name: str) -> Preset:
    if name == "paper":
        return Preset("paper", paper_spec(), 12, 2, False,
                      "the paper's constraints and objective (S, U_vcm bounds; d_p + d_f; stroke)")
    if name == "best":
        return Preset("best", best_spec(), 30, 5, False,
                      "S bounds, objective d_p + d_f + RRO, stroke, order 30, 5 H2 steps, "
                      f"|S| bounds on {len(BEST_DRIVES.indices)} population drives, the position at 10 instants "
                      "a period", BEST_DRIVES, intersample=10)
    if name == "learning":
        return Preset("learning", learning_spec(), LEARNING_ORDER, 5, False,
                      f"best's S bounds and objective, stroke 3σ ≤ {LEARNING_STROKE_3SIGMA_NM:g} nm, order "
                      f"{LEARNING_ORDER}, 5 H2 steps, |S| bounds on {len(LEARNING_DRIVES.indices)} population drives: "
                      "the feedback for RRO learning (--rro-learning), the position at 10 instants a period",
                      LEARNING_DRIVES, intersample=10)
    raise ValidationError(f"unknown preset {name!r}; choose 'paper', 'best' or 'learning'")
