"""Design from measured FRD files: files -> FRD -> spec -> synthesis -> verification -> metrics.

No benchmark involved. The design may use a subset of the measured frequencies (``design_points``);
the full measured grid then serves for the cutting-plane refinement and the verification (H-infinity
bounds and the winding-number stability check), so nothing is ever interpolated.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .analysis import closed_loop, loop_margins
from .controller import Controller
from .errors import ValidationError
from .frd import FRD
from .io.frd_files import read_frd
from .io.jsonutil import json_safe
from .io.spec_toml import load_spec
from .parametrization import INTEGRATOR, Parametrization
from .problem.assemble import Evaluator
from .solvers.base import SolverSettings
from .synthesis import SynthesisResult, synthesize
from .verify import Verification, verify_design


@dataclass(frozen=True)
class MeasuredDesign:
    synthesis: SynthesisResult
    verification: Verification
    metrics: dict

    @property
    def controller(self) -> Controller:
        return self.synthesis.controller


def subsample(frd: FRD, n: int) -> FRD:
    """``n`` of the frequencies of ``frd``, uniformly spread over the index range (first and last kept)."""
    if n >= frd.omega.size:
        return frd
    if n < 10:
        raise ValidationError(f"design_points must be at least 10 (got {n})")
    idx = np.unique(np.linspace(0, frd.omega.size - 1, n).round().astype(int))
    return FRD(frd.omega[idx], frd.response[:, :, idx], frd.Ts, frd.plant_names, frd.channel_names)


def design_from_files(
    frd_files: list,
    spec_file,
    *,
    Ts: float | None = None,
    order: int | None = None,
    iterations: int | None = None,
    design_points: int | None = None,
    solver: str | None = None,
    progress: Callable[[str], None] | None = None,
    settings: SolverSettings | None = None,
) -> MeasuredDesign:
    """Read FRD files and a TOML spec, design, verify on the full measured grid."""
    say = progress or (lambda _line: None)
    t0 = time.perf_counter()
    full = read_frd(frd_files if len(frd_files) > 1 else frd_files[0], Ts=Ts)
    sf = load_spec(spec_file)
    spec = sf.spec
    order = order or sf.options.get("order", 8)
    iterations = sf.options.get("iterations", 2) if iterations is None else iterations
    design_points = design_points or sf.options.get("design_points")
    integrator = sf.options.get("integrator", False)
    solver = solver or sf.options.get("solver", "ipm")
    param = Parametrization(order, full.channel_names, full.Ts, fixed_den=INTEGRATOR if integrator else np.ones(1))
    frd = subsample(full, design_points) if design_points else full
    spectra = sf.spectra(frd.omega, frd.n_plants)
    spec.check_against(frd, spectra)
    say(f"design: {frd.n_plants} plants x {frd.n_channels} channels ({', '.join(frd.channel_names)}), "
        f"{frd.omega.size} of {full.omega.size} measured frequencies, order {order}, {iterations} H2 steps, "
        f"solver {solver}")

    def oracle(omega):
        idx = np.flatnonzero(np.isin(full.omega, omega))
        sub = FRD(full.omega[idx], full.response[:, :, idx], full.Ts, full.plant_names, full.channel_names)
        return sub, sf.spectra(sub.omega, sub.n_plants)

    res = synthesize(frd, spec, param, spectra=spectra, iterations=iterations, solver=solver, progress=say,
                     settings=settings, oracle=oracle if full.omega.size > frd.omega.size else None,
                     dense_omega=full.omega)
    ver = verify_design(res.theta, spec, param, dense_frd=full, design_points=res.design_omega.size)
    ev = Evaluator(full, spec, param, sf.spectra(full.omega, full.n_plants))
    plants = []
    cl = closed_loop(full, res.controller)
    for i, name in enumerate(full.plant_names):
        m = loop_margins(cl.L[i], full.omega)
        plants.append({
            "plant": name,
            "crossover_hz": m.crossover_hz, "phase_margin_deg": m.phase_margin_deg,
            "gain_margin_db": m.gain_margin_db, "peak_sensitivity_db": m.peak_sensitivity_db,
            "peak_sensitivity_hz": m.peak_sensitivity_hz,
            "objective_terms": {t.label: float(ev.term_values(res.theta, t)[i]) for t in spec.objective},
        })
    metrics = {
        "plants": plants,
        "objective_history": res.objective_history,
        "timing_s": {**res.timing_s, "total": time.perf_counter() - t0},
        "settings": {"order": order, "iterations": iterations, "design_points": int(res.design_omega.size),
                     "measured_points": int(full.omega.size), "refined_points": int(res.refined_points),
                     "solver": solver, "fixed_integrator": bool(integrator), "files": [str(f) for f in frd_files]},
        "iterations": [
            {"index": r.index, "kind": r.kind, "objective": r.objective, "bound": r.bound,
             "ipm_iterations": r.ipm_iterations, "solve_time_s": r.solve_time_s, "cones": r.cones,
             "residuals": r.residuals,
             "groups": [{"name": g.name, "worst": g.worst, "limit": g.limit} for g in r.groups]}
            for r in res.history
        ],
        "verification": {"passed": ver.passed,
                         "checks": [{"name": c.name, "passed": c.passed, "detail": c.detail} for c in ver.checks]},
    }
    return MeasuredDesign(res, ver, json_safe(metrics))
