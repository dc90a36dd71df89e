"""Design from measured FRD files: files and a TOML spec -> a measured plant source -> the pipeline.

No benchmark involved, nothing interpolated: :mod:`frdsynth.pipeline` designs on a strict subset of the
measured points (a quarter by default) and verifies on all of them.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .controller import Controller
from .errors import ValidationError
from .formatting import hz
from .io.frd_files import read_frd
from .io.spec_toml import load_spec
from .parametrization import INTEGRATOR, Parametrization
from .pipeline import Design, PlantSource, default_design_points, design, subsample
from .solvers.base import SolverSettings
from .synthesis import REL_TOL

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
    map_channels: dict[str, str] | None = None,
    allow_pickle: bool = False,
    periodic: int | None = None,
    harmonics=None,
    rho: float = 0.7,
) -> Design:
    """Read FRD files (stacked as plants) and a TOML spec, design, verify on the full measured grid.

    Command-line options override the spec file's ``[design]`` table. ``initial``: a stabilising controller
    to start from (order at most the design order), its channels the data's or mapped by ``map_channels``
    (controller channel -> data channel, :func:`frdsynth.verify.controller.match_channels`).
    ``allow_pickle``: read pickle files (:func:`frdsynth.io.frd_files.read_frd`). ``periodic``: also design
    a learning table for a disturbance of this period (samples; ``harmonics``, ``rho``:
    :func:`with_periodic_learning`) once the design is verified; the period and harmonics are checked
    against the data before any design work. Raises ``ValidationError`` for bad input, including a
    ``poles_at_one`` that the data contradict.
    """
    say = progress or (lambda _line: None)
    full = read_frd(frd_files if len(frd_files) > 1 else frd_files[0], Ts=Ts, allow_pickle=allow_pickle)
    sf = load_spec(spec_file)
    if initial is not None:
        from .verify.controller import match_channels

        initial, note = match_channels(initial, full, map_channels)
        if note:
            say(note)
    if periodic is not None:
        from .periodic.measured import periodic_harmonics

        plan = periodic_harmonics(full, periodic, harmonics)
        if plan.off_grid:
            say(f"note: {plan.off_grid_words()}; their learning check will be unverified")
    order = order if order is not None else sf.options.get("order", 8)
    iterations = sf.options.get("iterations", 2) if iterations is None else iterations
    if design_points is not None and design_points < 1:
        raise ValidationError(f"design_points must be a positive integer (got {design_points})")
    integrator = sf.options.get("integrator", False)
    param = Parametrization(order, full.channel_names, full.Ts, fixed_den=INTEGRATOR if integrator else np.ones(1))
    source = PlantSource.measured(full, files=frd_files)
    d = design(source, sf.spec, param, spectra=lambda om: sf.spectra(om, full.n_plants),
               design_points=design_points or sf.options.get("design_points"), iterations=iterations,
               rel_tol=sf.options.get("rel_tol", REL_TOL),
               solver=solver or sf.options.get("solver", "ipm"), settings=settings, progress=progress,
               initial=initial, settings_extra={"spec_file": str(spec_file)},
               phase_resolution=sf.options.get("phase_resolution", True))
    if periodic is None or not d.verification.passed:
        return d
    d = with_periodic_learning(d, periodic, harmonics=harmonics, rho=rho)
    law = d.controller.rro_learning
    say(f"periodic learning: {law.harmonics.size} harmonic(s) of {hz(1 / (periodic * d.controller.Ts), 5)} Hz learned "
        f"(period {periodic} samples)")
    return d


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
