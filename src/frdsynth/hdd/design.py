"""The benchmark as one plant source of the design pipeline, plus its presets and time-domain score:
preset -> :func:`frdsynth.pipeline.design` (synthesis, verification, record) -> simulation -> the record's
``benchmark`` extension.

Used by ``frdsynth hdd design`` and by Python users; prints nothing (progress goes to a callback).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Callable

import numpy as np

from .._threads import one_blas_thread
from ..controller import Controller
from ..errors import ValidationError
from ..io.spec_toml import load_spec
from ..parametrization import INTEGRATOR, Parametrization
from ..pipeline import Design, PlantSource
from ..pipeline import design as pipeline_design
from ..record import DesignRecord
from ..solvers.base import SolverSettings
from ..spec import Spec
from ..synthesis import REL_TOL, SynthesisResult
from ..verify import Check, CheckKind, Verification
from . import params as P
from .analyze import analyze
from .disturbances import disturbance_spectra
from .examples import example_controller
from .lifting import CHANNELS, benchmark_frd
from .plants import CASES
from .presets import Preset, RobustDrives, get_preset, intersample_spec, preset_grid
from .rro_learning import DEFAULT_RHO_MAX, LearningDesign, design_learning, learning_checks
from .simulate import SimResult, result_to_json, simulate
from .stability import DSA, VCM_ONLY
from .stability import state_space_checks as stability_checks

EXTENSION_KEY = "benchmark"  # the record's extensions key of the benchmark's block (benchmark_extension)


@dataclass(frozen=True)
class BenchmarkDesign:
    """Everything a benchmark design produced: the pipeline's :class:`frdsynth.pipeline.Design` and the
    benchmark's extension (eigenvalue stability per case, the time-domain simulation, the analysis); with
    RRO learning, its design (the controller then carries the law, and the verification its convergence
    checks) and the simulation of the feedback alone."""

    preset: Preset
    design: Design
    stable_dsa: list[bool]
    stable_vcm_only: list[bool]
    sim: SimResult | None
    analysis: list
    timing_s: dict
    learning: LearningDesign | None = None
    sim_without_learning: SimResult | None = None

    @property
    def controller(self) -> Controller:
        return self.design.controller

    @property
    def synthesis(self) -> SynthesisResult:
        return self.design.synthesis

    @property
    def verification(self) -> Verification:
        return self.design.verification

    @property
    def settings(self) -> dict:
        return self.design.settings


def oracle(omega: np.ndarray):
    """The benchmark as a plant model: exact FRD and design spectra on any grid."""
    return benchmark_frd(omega), disturbance_spectra(omega)


def state_space_checks(controller: Controller, drives=()) -> list[Check]:
    """Closed-loop eigenvalues of the slow-rate loop, every case (and every design drive), DSA and VCM
    only."""
    checks = stability_checks(controller, CASES, names=[f"case {c.number}" for c in CASES], what="9 cases",
                              models="the benchmark's state-space models", evidence={"units": "cases"})
    if drives:
        checks += stability_checks(controller, drives, names=[d.id for d in drives],
                                   what=f"{len(drives)} population drives", models="the drives' state-space models",
                                   evidence={"units": "drives"})
    return checks


def benchmark_source(omega: np.ndarray, drives=(), intersample: int = 1) -> PlantSource:
    """The 9 cases (then the population ``drives``, if any) as a plant model: the exact slow-rate FRD on any
    grid (``omega``, rad/s, is the source's own grid), with the positions between the samples of
    ``intersample`` instants a period as outputs (:func:`frdsynth.hdd.benchmark_frd`), and the closed-loop
    eigenvalues of the state-space models."""
    units = list(CASES) + list(drives)
    label = "IEEJ dual-stage HDD benchmark, 9 cases" + (f" and {len(drives)} population drives" if drives else "")
    return PlantSource("hdd-benchmark", f"{label} (model)", benchmark_frd(omega, units, intersample=intersample),
                       model=lambda w: benchmark_frd(w, units, intersample=intersample),
                       state_space_check=lambda K: state_space_checks(K, drives))


def recorded_plants(omega: np.ndarray, record: dict):
    """The plants a benchmark design's record names (``source.plants``: the cases, then the population
    drives of ``settings.population_drives``), rebuilt on ``omega`` (rad/s), for its report."""
    from .population import PopulationModel, generate_drive

    names = (record.get("source") or {}).get("plants")
    inter = int((record.get("settings") or {}).get("intersample") or 1)
    if not isinstance(names, list):
        return benchmark_frd(omega, intersample=inter)
    pop = (record.get("settings") or {}).get("population_drives") or {}
    model = (PopulationModel(**{k: tuple(v) if isinstance(v, list) else v for k, v in pop["model"].items()})
             if pop else None)
    by_name = {f"case{c.number}": c for c in CASES}
    units = []
    for name in names:
        if name in by_name:
            units.append(by_name[name])
        elif isinstance(name, str) and name.startswith("drive-") and model is not None:
            units.append(generate_drive(int(name.split("-", 1)[1]), int(pop["seed"]), model))
        else:
            raise ValidationError(f"the record names a plant {name!r} the benchmark cannot rebuild (a case1..case9, "
                                  "or a population drive of settings.population_drives)")
    return benchmark_frd(omega, units, intersample=inter)


def with_drives(spec: Spec, robust: RobustDrives) -> Spec:
    """``spec`` on the 9 cases (its H-infinity groups without a plant list and its H2 terms) plus the
    drives' |S| bounds on plants 9, 10, ... (:class:`frdsynth.hdd.presets.RobustDrives`)."""
    cases = tuple(range(len(CASES)))
    drives = tuple(range(len(CASES), len(CASES) + len(robust.indices)))
    on_cases = lambda groups: tuple(g if g.plants is not None else replace(g, plants=cases) for g in groups)  # noqa: E731
    return replace(spec, hinf=on_cases(spec.hinf) + robust.constraints(drives),
                   hinf_objective=on_cases(spec.hinf_objective),
                   h2_plants=spec.h2_plants if spec.h2_plants is not None else cases)


@one_blas_thread
def design(
    *,
    preset: str = "best",
    order: int | None = None,
    points: int = 300,
    iterations: int | None = None,
    integrator: bool | None = None,
    spec_file=None,
    solver: str = "ipm",
    simulate_result: bool = True,
    progress: Callable[[str], None] | None = None,
    settings: SolverSettings | None = None,
    rro_learning: bool = False,
    rho_max: float = DEFAULT_RHO_MAX,
    cases_only: bool = False,
    intersample: int | None = None,
) -> BenchmarkDesign:
    """Design a controller for the 9 benchmark cases, verify it and score it.

    Parameters
    ----------
    preset : ``"paper"`` or ``"best"`` (see :mod:`frdsynth.hdd.presets`).
    order, iterations, integrator : override the preset's controller order, number of H2 steps and
        fixed integrator.
    points : equally spaced design frequencies up to 25.2 kHz (plus the preset's low-frequency points).
    spec_file : a TOML specification replacing the preset's constraints and objective (channels
        ``vcm``, ``pzt``; spectra ``d_p``, ``d_f``, ``rro``).
    solver : ``"clarabel"`` or ``"ipm"``.
    rro_learning : design RRO-learning gains for the verified feedback (:mod:`frdsynth.hdd.rro_learning`),
        verify their convergence on every case and mode, and simulate with the learning running.
    rho_max : the largest per-revolution convergence factor accepted for the learning.
    cases_only : design on the 9 cases alone, without the preset's population drives
        (:class:`frdsynth.hdd.presets.RobustDrives`).
    intersample : the objective's position at this many instants a period (1, 2, 4, 5, 10 or 20;
        :func:`frdsynth.hdd.presets.intersample_spec`; 1: the sampled position y_d alone); default the
        preset's.
    """
    say = progress or (lambda _line: None)
    t0 = time.perf_counter()
    pre, rel_tol, order, iterations, integrator = _settings(preset, spec_file, order, iterations, integrator)
    spec = pre.spec
    omega = preset_grid(points)
    param = Parametrization(order, CHANNELS, P.TS, fixed_den=INTEGRATOR if integrator else np.ones(1))
    say(f"benchmark: preset {pre.name}, {points} points (+{omega.size - points} below "
        f"{omega[omega.size - points] / (2 * np.pi):.0f} Hz), integrator {'yes' if integrator else 'no'}")
    robust = None if cases_only else pre.robust
    drives = robust.drives() if robust is not None else []
    if robust is not None:
        spec = with_drives(spec, robust)
        say(f"population drives: {len(drives)} of seed {robust.seed} (|S| <= {robust.s_dsa_db:g} dB, VCM only "
            f"<= {robust.s_vcm_db:g} dB on each; the H2 terms on the 9 cases)")
    intersample = pre.intersample if intersample is None else int(intersample)
    spec = intersample_spec(spec, intersample)
    if intersample != 1:
        say(f"objective: the position at {intersample} instants a period (the ripple between the samples)")
    units = list(CASES) + drives
    extra = {"preset": pre.name, "points": points, "population_drives": robust.as_dict() if robust else None}
    if intersample != 1:
        extra["intersample"] = intersample
    d = pipeline_design(benchmark_source(omega, drives, intersample), spec, param,
                        spectra=lambda w: disturbance_spectra(w, units), design_omega=omega, iterations=iterations,
                        rel_tol=rel_tol, solver=solver, settings=settings, progress=say, settings_extra=extra)
    # the eigenvalue checks of the verification hold the pole radii per case of each loop
    radii = {c.actuators: c.evidence["pole_radius"] for c in d.verification.of_kind(CheckKind.STABILITY_EIGENVALUES)
             if c.evidence.get("units") == "cases"}
    dsa, vcm = ([r < 1.0 for r in radii[acts]] for acts in (DSA, VCM_ONLY))
    learning = None
    if rro_learning and d.verification.passed:
        t1 = time.perf_counter()
        learning = design_learning(d.controller, rho_max=rho_max,
                                   population=robust.learning_drives() if robust is not None else ())
        d = _with_learning(d, learning)
        say(f"RRO learning: {learning.law.harmonics.size} of {len(learning.choices)} harmonics learned, largest "
            f"factor per revolution {max(learning.factors_dsa.max(initial=0), learning.factors_vcm.max(initial=0)):.3f} "
            f"({time.perf_counter() - t1:.1f} s)")
    t2 = time.perf_counter()
    sim, sim_without, analysis = (_score(d.controller, learning is not None, say)
                                  if d.verification.passed and simulate_result else (None, None, []))
    timing = {**d.timing_s, "simulate": time.perf_counter() - t2 if sim is not None else 0.0,
              "total": time.perf_counter() - t0}
    return BenchmarkDesign(pre, d, dsa, vcm, sim, analysis, timing, learning, sim_without)


def _settings(preset: str, spec_file, order, iterations, integrator):
    """The preset (its specification replaced by ``spec_file``'s, if given), the stopping rule, and the
    order, H2 steps and integrator: given, else the spec file's, else the preset's."""
    pre = get_preset(preset)
    rel_tol = REL_TOL
    if spec_file is not None:
        sf = load_spec(spec_file)
        rel_tol = sf.options.get("rel_tol", rel_tol)
        spec = sf.spec if sf.spec.poles_at_one else replace(sf.spec, poles_at_one=2)
        order = order or sf.options.get("order")
        iterations = iterations if iterations is not None else sf.options.get("iterations")
        if integrator is None:
            integrator = sf.options.get("integrator")
        pre = replace(pre, name=f"{pre.name}+{spec_file}", spec=spec)
    iterations = pre.iterations if iterations is None else iterations
    if iterations < 0:
        raise ValidationError("--iterations must be non-negative")
    return (pre, rel_tol, order or pre.order, iterations, pre.integrator if integrator is None else integrator)


def _score(controller: Controller, learning: bool, say) -> tuple[SimResult, SimResult | None, list]:
    """The 9-case simulation (and, with a learning table, the feedback alone's) and the analysis."""
    sim = simulate(controller)
    sim_without = simulate(controller, learning=False) if learning else None
    for c in sim.cases:
        say(f"simulate: case {c.case.number} ({c.case.temperature}, PZT gain {c.case.pzt_gain:g}): "
            f"3σ(y_c) {c.three_sigma_pct:.2f} % Tp, max|y_cp| {c.max_abs_ycp_nm:.2f} nm")
    return sim, sim_without, analyze(controller)


def _with_learning(d: Design, learning: LearningDesign) -> Design:
    """The design with the learning law in its controller and the convergence checks in its verification."""
    ctrl = learning.controller(d.controller)
    return d.amended(ctrl, learning_checks(ctrl))


def _predicted(controller: Controller) -> list:
    """Predicted 3 sigma(y_d) per case (% Tp) of :func:`frdsynth.hdd.analyze.analyze`."""
    return [a.predicted_three_sigma.total if a.predicted_three_sigma is not None else None
            for a in analyze(controller)]


def learning_extension(d: BenchmarkDesign) -> dict:
    """The record's ``extensions.benchmark.rro_learning``: the law, per-case convergence factors (per
    harmonic on the FRD: the largest; lifted map: the spectral radius), the per-harmonic decisions, the
    predicted 3 sigma of the sampled position y_d and the simulated 3 sigma of y_d and of the score's y_c,
    with and without learning."""
    ld = d.learning
    ctrl = d.controller
    radii = {c.actuators: c.evidence.get("radius") for c in d.verification.of_kind(CheckKind.LEARNING_CONVERGENCE)}
    out = {
        "law": ld.law.to_dict(),
        "rho_max": ld.rho_max,
        "harmonics_learned": int(ld.law.harmonics.size),
        "harmonics_candidates": len(ld.choices),
        "max_factor_per_case": {"dsa": ld.factors_dsa.max(axis=1, initial=0).tolist(),
                                "vcm_only": ld.factors_vcm.max(axis=1, initial=0).tolist()},
        "lifted_radius_per_case": {"dsa": radii.get(DSA), "vcm_only": radii.get(VCM_ONLY)},
        "predicted_three_sigma_pct": {"without": _predicted(replace(ctrl, rro_learning=None)),
                                      "with": _predicted(ctrl)},
        "choices": [c.as_dict() for c in ld.choices],
    }
    if d.sim is not None and d.sim_without_learning is not None:
        out["simulated_three_sigma_pct"] = {"without": [c.three_sigma_pct for c in d.sim_without_learning.cases],
                                            "with": [c.three_sigma_pct for c in d.sim.cases]}
        # the sampled position y_d(k) = y_c(k TS), the quantity the prediction is of
        yd = lambda sim: [c.three_sigma_yd_nm / (P.TRACK_PITCH * 1e9) * 100 for c in sim.cases]  # noqa: E731
        out["simulated_three_sigma_yd_pct"] = {"without": yd(d.sim_without_learning), "with": yd(d.sim)}
        out["without_learning"] = result_to_json(d.sim_without_learning)
    return out


def benchmark_extension(d: BenchmarkDesign, *, example: SimResult | None = None) -> dict:
    """The benchmark's block of the design record: per-case eigenvalue stability, the time-domain scores
    (``cases``/``worst`` exactly as ``hdd simulate --json``), the analysis, the example controllers'."""
    out: dict = {"stable_dsa": [bool(x) for x in d.stable_dsa], "stable_vcm_only": [bool(x) for x in d.stable_vcm_only]}
    if d.sim is not None:
        out.update(result_to_json(d.sim))
    out["analysis"] = [a.as_dict() for a in d.analysis]
    if d.learning is not None:
        out["rro_learning"] = learning_extension(d)
    if example is not None:
        out["example"] = result_to_json(example)
    return out


def metrics_dict(d: BenchmarkDesign, *, example: SimResult | None = None, population: dict | None = None) -> dict:
    """The metrics.json content: the design record with the benchmark extension (and ``population``, the
    controller checked on a population of drives, e.g. :meth:`frdsynth.fleet.check.PopulationCheck.as_dict`)."""
    ext = {EXTENSION_KEY: benchmark_extension(d, example=example)}
    if population is not None:
        ext["population"] = population
    recorded = replace(d.design, timing_s={k: float(v) for k, v in d.timing_s.items()}, extensions=ext)
    return DesignRecord.of(recorded).as_dict()


@lru_cache(maxsize=1)
def simulate_example() -> SimResult:
    """The example controllers' 9 cases (the comparison every benchmark design prints): constants of the
    benchmark, so simulated once a process."""
    return simulate(example_controller())
