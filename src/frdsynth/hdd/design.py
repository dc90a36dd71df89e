"""The benchmark design workflow: preset -> FRD -> synthesis -> verification -> simulation -> metrics.

Used by ``frdsynth hdd design`` and by Python users; prints nothing (progress goes to a callback).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..controller import Controller
from ..errors import ValidationError
from ..io.spec_toml import load_spec
from ..parametrization import INTEGRATOR, Parametrization
from ..solvers.base import SolverSettings
from ..synthesis import SynthesisResult, synthesize
from ..verify import Check, Verification, verify_design
from . import params as P
from .analyze import analyze
from .disturbances import disturbance_spectra
from .examples import example_controller
from .lifting import CHANNELS, benchmark_frd, design_grid
from .presets import Preset, get_preset, preset_grid
from .simulate import SimResult, result_to_json, simulate
from .stability import closed_loop_poles

VERIFY_FACTOR = 20


@dataclass(frozen=True)
class BenchmarkDesign:
    """Everything a benchmark design produced."""

    preset: Preset
    settings: dict
    synthesis: SynthesisResult
    verification: Verification
    stable_dsa: list[bool]
    stable_vcm_only: list[bool]
    sim: SimResult | None
    analysis: list
    timing_s: dict

    @property
    def controller(self) -> Controller:
        return self.synthesis.controller


def oracle(omega: np.ndarray):
    """The benchmark as a plant model: exact FRD and design spectra on any grid."""
    return benchmark_frd(omega), disturbance_spectra(omega)


def state_space_checks(controller: Controller) -> tuple[list[Check], list[bool], list[bool]]:
    """Closed-loop eigenvalues of the slow-rate loop, every case, DSA and VCM only."""
    checks, dsa, vcm = [], [], []
    for vcm_only, store in ((False, dsa), (True, vcm)):
        radii = [float(np.max(np.abs(closed_loop_poles(controller, c, vcm_only=vcm_only)))) for c in P.CASES]
        store.extend(r < 1.0 for r in radii)
        worst = int(np.argmax(radii))
        label = "VCM only" if vcm_only else "DSA"
        checks.append(Check(
            f"stability {label} (state-space eigenvalues, 9 cases)",
            all(r < 1.0 for r in radii),
            f"largest closed-loop pole radius {radii[worst]:.6f} (case {P.CASES[worst].number}) of the "
            "benchmark's state-space models",
            {"evidence": "state-space model", "pole_radius": radii},
        ))
    return checks, dsa, vcm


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
    """
    say = progress or (lambda _line: None)
    t0 = time.perf_counter()
    pre = get_preset(preset)
    spec = pre.spec
    if spec_file is not None:
        sf = load_spec(spec_file)
        spec = sf.spec if sf.spec.poles_at_one else replace(sf.spec, poles_at_one=2)
        order = order or sf.options.get("order")
        iterations = iterations if iterations is not None else sf.options.get("iterations")
        if integrator is None:
            integrator = sf.options.get("integrator")
        pre = replace(pre, name=f"{pre.name}+{spec_file}", spec=spec)
    order = order or pre.order
    iterations = pre.iterations if iterations is None else iterations
    integrator = pre.integrator if integrator is None else integrator
    if iterations < 0:
        raise ValidationError("--iterations must be non-negative")
    omega = preset_grid(points)
    frd, spectra = oracle(omega)
    param = Parametrization(order, CHANNELS, P.TS, fixed_den=INTEGRATOR if integrator else np.ones(1))
    say(f"design: preset {pre.name}, order {order}, {points} points (+{omega.size - points} below "
        f"{omega[omega.size - points] / (2 * np.pi):.0f} Hz), {iterations} H2 steps, solver {solver}, "
        f"integrator {'yes' if integrator else 'no'}")
    res = synthesize(frd, spec, param, spectra=spectra, iterations=iterations, solver=solver,
                     progress=say, oracle=oracle, settings=settings)
    t_syn = time.perf_counter() - t0
    say("verify: H-infinity bounds on a dense grid, closed-loop eigenvalues")
    t1 = time.perf_counter()
    # the refinement's dense grid (it holds the design grid), unless it is too coarse
    dense = res.dense_frd
    if dense is None or dense.omega.size < VERIFY_FACTOR * res.design_omega.size:
        dense = benchmark_frd(np.union1d(design_grid(VERIFY_FACTOR * res.design_omega.size), res.design_omega))
    ss_checks, dsa, vcm = state_space_checks(res.controller)
    ver = verify_design(res.theta, spec, param, frd=dense, design_omega=res.design_omega,
                        state_space_check=lambda _k: ss_checks, oracle=benchmark_frd)
    t_ver = time.perf_counter() - t1
    sim = None
    analysis = []
    t_sim = 0.0
    if ver.passed and simulate_result:
        t2 = time.perf_counter()
        sim = simulate(res.controller)
        for c in sim.cases:
            say(f"simulate: case {c.case.number} ({c.case.temperature}, PZT gain {c.case.pzt_gain:g}): "
                f"3σ(y_c) {c.three_sigma_pct:.2f} % Tp, max|y_cp| {c.max_abs_ycp_nm:.2f} nm")
        t_sim = time.perf_counter() - t2
        analysis = analyze(res.controller)
    timing = dict(res.timing_s)
    timing.update(synthesis=t_syn, verify=t_ver, simulate=t_sim, total=time.perf_counter() - t0)
    settings_d = {
        "preset": pre.name, "order": order, "points": points, "design_points": int(res.design_omega.size),
        "refined_points": int(res.refined_points), "iterations": iterations, "solver": solver,
        "fixed_integrator": bool(integrator), "margin": spec.margin, "poles_at_one": spec.poles_at_one,
        "verify_points": int(dense.omega.size),
    }
    return BenchmarkDesign(pre, settings_d, res, ver, dsa, vcm, sim, analysis, timing)


def _bounds_json(spec, n: int = 400) -> list[dict]:
    f = np.geomspace(10.0, 1 / (2 * P.TS), n)
    out = []
    for c in spec.hinf:
        w = c.weight.magnitude(2 * np.pi * f)
        with np.errstate(divide="ignore"):
            bound_db = np.where(w > 0, -20 * np.log10(np.maximum(w, 1e-300)), np.inf)
        out.append({
            "name": c.name, "map": c.map, "channel": c.channel,
            "actuators": list(c.actuators) if c.actuators else None,
            "freq_hz": [float(x) for x in f], "bound_db": [float(x) if np.isfinite(x) else None for x in bound_db],
        })
    return out


def metrics_dict(d: BenchmarkDesign, *, example: SimResult | None = None) -> dict:
    """The metrics.json content (``cases``/``worst`` exactly as ``hdd simulate --json``)."""
    out: dict = {}
    if d.sim is not None:
        out.update(result_to_json(d.sim))
    out["stable_dsa"] = [bool(x) for x in d.stable_dsa]
    out["stable_vcm_only"] = [bool(x) for x in d.stable_vcm_only]
    out["objective_history"] = [float(r.objective) for r in d.synthesis.history]
    out["timing_s"] = {k: float(v) for k, v in d.timing_s.items()}
    out["settings"] = d.settings
    out["iterations"] = [
        {
            "index": r.index, "kind": r.kind, "status": r.status, "objective": float(r.objective),
            "bound": float(r.bound), "ipm_iterations": int(r.ipm_iterations),
            "solve_time_s": float(r.solve_time_s), "assemble_time_s": float(r.assemble_time_s),
            "cones": int(r.cones), "solver": r.solver, "note": r.note, "residuals": r.residuals,
            "groups": [{"name": g.name, "kind": g.kind, "worst": float(g.worst), "limit": float(g.limit)}
                       for g in r.groups],
        }
        for r in d.synthesis.history
    ]
    out["hinf_bounds"] = _bounds_json(d.synthesis.spec)
    out["analysis"] = [a.as_dict() for a in d.analysis]
    out["verification"] = d.verification.as_dict()
    if example is not None:
        out["example"] = result_to_json(example)
    return out


def simulate_example() -> SimResult:
    return simulate(example_controller())
