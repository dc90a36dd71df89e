"""Design from measured FRD files: files -> FRD -> spec -> synthesis -> verification -> metrics.

No benchmark involved. The design uses a strict subset of the measured frequencies, so that verification
always has points of its own: by default a quarter of them (:func:`default_design_points`), spread evenly
over the measured index range (log-spaced data stay log-spaced); ``design_points`` overrides it. The full
measured grid serves for the cutting-plane refinement and the verification (H-infinity bounds and the
winding-number stability check with the pole count at z = 1 read from the data), so nothing is ever
interpolated.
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
from .verify import Verification, check_declared, estimate_poles_at_one, verify_design


@dataclass(frozen=True)
class MeasuredDesign:
    synthesis: SynthesisResult
    verification: Verification
    metrics: dict

    @property
    def controller(self) -> Controller:
        return self.synthesis.controller


DESIGN_FRACTION = 4


def default_design_points(n_measured: int) -> int:
    """The default design grid: a quarter of the measured points (at least 10, at most all), which leaves
    3x as many independent verification points before the refinement adds any (verification asks for 2x,
    :mod:`frdsynth.verify.bounds`)."""
    return min(n_measured, max(10, n_measured // DESIGN_FRACTION))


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
    initial: Controller | None = None,
) -> MeasuredDesign:
    """Read FRD files and a TOML spec, design, verify on the full measured grid.

    ``initial``: a stabilising controller to start from (order at most the design order). Raises
    ``ValidationError`` for bad input, including a ``poles_at_one`` that the data contradict.
    """
    say = progress or (lambda _line: None)
    t0 = time.perf_counter()
    full = read_frd(frd_files if len(frd_files) > 1 else frd_files[0], Ts=Ts)
    sf = load_spec(spec_file)
    spec = sf.spec
    order = order if order is not None else sf.options.get("order", 8)
    iterations = sf.options.get("iterations", 2) if iterations is None else iterations
    if iterations < 0:
        raise ValidationError(f"iterations must be a non-negative integer (got {iterations})")
    if design_points is not None and design_points < 1:
        raise ValidationError(f"design_points must be a positive integer (got {design_points})")
    design_points = design_points or sf.options.get("design_points") or default_design_points(full.omega.size)
    integrator = sf.options.get("integrator", False)
    solver = solver or sf.options.get("solver", "ipm")
    param = Parametrization(order, full.channel_names, full.Ts, fixed_den=INTEGRATOR if integrator else np.ones(1))
    # the pole count at z = 1 from all measured points (the design subset may hold few low frequencies)
    poles = estimate_poles_at_one(full)
    check_declared(spec.poles_at_one, poles)
    if poles.count() is None:
        say(f"note: the data cannot tell the number of poles at z = 1 ({poles.reason()}); designing with the "
            f"declared poles_at_one = {spec.poles_at_one}, and the stability check will say unverified")
    frd = subsample(full, design_points)
    spectra = sf.spectra(frd.omega, frd.n_plants)
    spec.check_against(frd, spectra)
    say(f"design: {frd.n_plants} plants x {frd.n_channels} channels ({', '.join(frd.channel_names)}), "
        f"{frd.omega.size} of {full.omega.size} measured frequencies, order {order}, {iterations} H2 steps, "
        f"solver {solver}, {spec.poles_at_one} pole(s) at z = 1 (data: "
        f"{'cannot tell' if poles.count() is None else poles.count()})")

    def oracle(omega):
        idx = np.flatnonzero(np.isin(full.omega, omega))
        sub = FRD(full.omega[idx], full.response[:, :, idx], full.Ts, full.plant_names, full.channel_names)
        return sub, sf.spectra(sub.omega, sub.n_plants)

    res = synthesize(frd, spec, param, spectra=spectra, iterations=iterations, solver=solver, progress=say,
                     settings=settings, oracle=oracle if full.omega.size > frd.omega.size else None,
                     dense_omega=full.omega, initial=initial, poles=poles, oracle_is_model=False)
    ver = verify_design(res.theta, spec, param, frd=full, design_omega=res.design_omega, poles=poles)
    ev = Evaluator(full, spec, param, sf.spectra(full.omega, full.n_plants))
    plants = []
    cl = closed_loop(full, res.controller)
    for i, name in enumerate(full.plant_names):
        m = loop_margins(cl.L[i], full.omega)
        plants.append({
            "plant": name, **m.as_dict(),
            "objective_terms": {t.label: float(ev.term_values(res.theta, t)[i]) for t in spec.objective},
        })
    metrics = {
        "plants": plants,
        "objective_history": res.objective_history,
        "timing_s": {**res.timing_s, "total": time.perf_counter() - t0},
        "settings": {"order": order, "iterations": iterations, "design_points": int(res.design_omega.size),
                     "measured_points": int(full.omega.size), "refined_points": int(res.refined_points),
                     "solver": solver, "fixed_integrator": bool(integrator), "files": [str(f) for f in frd_files],
                     "poles_at_one": spec.poles_at_one, "initial": "given" if initial is not None else "derived"},
        "poles_at_one": poles.as_dict(),
        "iterations": [
            {"index": r.index, "kind": r.kind, "objective": r.objective, "bound": r.bound,
             "ipm_iterations": r.ipm_iterations, "solve_time_s": r.solve_time_s, "cones": r.cones,
             "residuals": r.residuals,
             "groups": [{"name": g.name, "worst": g.worst, "limit": g.limit} for g in r.groups]}
            for r in res.history
        ],
        "verification": ver.as_dict(),
    }
    return MeasuredDesign(res, ver, json_safe(metrics))
