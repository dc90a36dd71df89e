"""Design from measured FRD files: files and a TOML spec -> a measured plant source -> the pipeline.

No benchmark involved, nothing interpolated: :mod:`frdsynth.pipeline` designs on a strict subset of the
measured points (a quarter by default) and verifies on all of them.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .controller import Controller
from .errors import ValidationError
from .io.frd_files import read_frd
from .io.spec_toml import load_spec
from .parametrization import INTEGRATOR, Parametrization
from .pipeline import Design, PlantSource, default_design_points, design, subsample
from .solvers.base import SolverSettings

__all__ = ["design_from_files", "default_design_points", "subsample", "with_periodic_learning"]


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
) -> Design:
    """Read FRD files (stacked as plants) and a TOML spec, design, verify on the full measured grid.

    Command-line options override the spec file's ``[design]`` table. ``initial``: a stabilising controller
    to start from (order at most the design order). Raises ``ValidationError`` for bad input, including a
    ``poles_at_one`` that the data contradict.
    """
    full = read_frd(frd_files if len(frd_files) > 1 else frd_files[0], Ts=Ts)
    sf = load_spec(spec_file)
    order = order if order is not None else sf.options.get("order", 8)
    iterations = sf.options.get("iterations", 2) if iterations is None else iterations
    if design_points is not None and design_points < 1:
        raise ValidationError(f"design_points must be a positive integer (got {design_points})")
    integrator = sf.options.get("integrator", False)
    param = Parametrization(order, full.channel_names, full.Ts, fixed_den=INTEGRATOR if integrator else np.ones(1))
    source = PlantSource.measured(full, files=frd_files)
    return design(source, sf.spec, param, spectra=lambda om: sf.spectra(om, full.n_plants),
                  design_points=design_points or sf.options.get("design_points"), iterations=iterations,
                  solver=solver or sf.options.get("solver", "ipm"), settings=settings, progress=progress,
                  initial=initial, settings_extra={"spec_file": str(spec_file)},
                  phase_resolution=sf.options.get("phase_resolution", True))


def with_periodic_learning(d: Design, period: int, *, harmonics=None, rho: float = 0.7,
                           rho_max: float = 0.95) -> Design:
    """The verified design ``d`` with learning gains for a periodic disturbance of ``period`` samples
    (:mod:`frdsynth.periodic.measured`): the controller carries the law, the verification its convergence
    check, the record the ``periodic`` extension."""
    from dataclasses import replace

    from .periodic.measured import design_periodic

    pl = design_periodic(d.source.frd, d.controller, d.synthesis.spec, period, harmonics=harmonics, rho=rho,
                         rho_max=rho_max)
    return d.amended(replace(d.controller, rro_learning=pl.law), [pl.check], extension=("periodic", pl.extension))
