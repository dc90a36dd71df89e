"""One design pipeline for every plant source:

    plant source -> design grid -> synthesis -> verification -> per-plant analysis -> :class:`Design`,

of which :mod:`frdsynth.record` makes the design record and writes the design directory.

A :class:`PlantSource` says what is known about the plants: their FRD on some grid (measured points, or a
model evaluated on a grid), optionally an exact response on any grid (a model) and state-space
eigenvalue checks. Measured data are designed on a strict subset of the points and verified on all of
them (nothing interpolated); a model is designed on the given grid, refined and verified on dense model
grids, and checked by eigenvalues when the source can. The benchmark (:mod:`frdsynth.hdd`) is one such
source; it adds its time-domain score to the record as an extension.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from ._threads import one_blas_thread
from .analysis import closed_loop, loop_margins
from .controller import Controller
from .errors import ValidationError
from .frd import FRD, Spectrum
from .parametrization import Parametrization
from .maps import Evaluator
from .solvers.base import SolverSettings
from .spec import Spec
from .synthesis import REL_TOL, SynthesisResult, synthesize
from .formatting import hz
from .verify import Check, PoleEstimate, Verification, check_declared, estimate_poles_at_one, verify_design
from .verify.extrapolation import BELOW_DESIGN_STRIDE, Extrapolation, extrapolate
from .verify.statespace import closed_loop_radius, eigenvalue_check
from .verify.winding import resolution_constraints

VERIFY_FACTOR = 20
DESIGN_FRACTION = 4

Spectra = Callable[[np.ndarray], dict[str, Spectrum]]


def _no_spectra(omega: np.ndarray) -> dict[str, Spectrum]:
    return {}


@dataclass(frozen=True)
class PlantSource:
    """What is known about the plants.

    Parameters
    ----------
    kind : ``"measured"``, ``"hdd-benchmark"``, ``"python-control"``, ...
    description : one line for people.
    frd : the plants' responses on the source's own grid: the measured points, or a model's grid.
    model : optional exact response on any grid (rad/s) -> FRD: a model. Without it the source knows only
        the points of ``frd``.
    state_space_check : optional; closed-loop eigenvalue checks of a controller (a model's evidence).
    files : the files the data came from.
    """

    kind: str
    description: str
    frd: FRD
    model: Callable[[np.ndarray], FRD] | None = None
    state_space_check: Callable[[Controller], list[Check]] | None = None
    files: tuple[str, ...] = ()

    @property
    def is_model(self) -> bool:
        return self.model is not None

    def response(self, omega: np.ndarray) -> FRD:
        """The plants on ``omega``: the model's response, or the measured points among ``omega`` (every
        frequency must be one of them: measured data are never interpolated)."""
        if self.model is not None:
            return self.model(omega)
        idx = np.flatnonzero(np.isin(self.frd.omega, omega))
        if idx.size != np.asarray(omega).size:
            raise ValidationError("measured data are known at the measured frequencies only")
        return self.frd.at(idx)

    def as_dict(self, *, data_file: str | None) -> dict:
        f = self.frd
        return {"kind": self.kind, "description": self.description, "plants": list(f.plant_names),
                "channels": list(f.channel_names), "Ts": f.Ts, "points": int(f.omega.size),
                "f_min_hz": float(f.freq_hz[0]), "f_max_hz": float(f.freq_hz[-1]), "files": list(self.files),
                "data_file": data_file}

    @classmethod
    def measured(cls, frd: FRD, *, files=(), description: str = "") -> "PlantSource":
        return cls("measured", description or f"{frd.n_plants} measured plant(s), {frd.omega.size} frequencies",
                   frd, files=tuple(str(f) for f in files))

    @classmethod
    def from_control(cls, systems, omega: np.ndarray, *, plant_names=(), channel_names=()) -> "PlantSource":
        """Discrete-time python-control models (``StateSpace`` or ``TransferFunction``, one output, one input
        per channel), one per plant: a model source with eigenvalue checks. ``omega`` (rad/s) is the
        source's own grid (e.g. where the plants would be measured)."""
        import control

        systems = list(systems) if isinstance(systems, (list, tuple)) else [systems]
        if not systems:
            raise ValidationError("no python-control system given")
        ss = [control.ss(s) for s in systems]
        Ts = ss[0].dt
        if Ts in (None, True, 0) or any(s.dt != Ts for s in ss):
            raise ValidationError("the python-control systems must be discrete-time with one common sampling time")
        if any(s.noutputs != 1 or s.ninputs != ss[0].ninputs for s in ss):
            raise ValidationError("every python-control system needs one output and the same inputs")
        names = tuple(channel_names) or tuple(f"u{j + 1}" for j in range(ss[0].ninputs))
        pnames = tuple(plant_names) or tuple(getattr(s, "name", "") or f"plant{i + 1}" for i, s in enumerate(ss))

        def model(om: np.ndarray) -> FRD:
            z = np.exp(1j * np.asarray(om, dtype=float) * Ts)
            resp = np.stack([np.stack([s(z)[0, j] if s.ninputs > 1 else s(z).reshape(-1)
                                       for j in range(s.ninputs)]) for s in ss])
            return FRD(om, resp.reshape(len(ss), len(names), -1), float(Ts), pnames, names)

        def eig_check(K: Controller) -> list[Check]:
            Ak, Bk, Ck, Dk = K.ss()
            order = [K.channel_names.index(c) for c in names] if set(K.channel_names) == set(names) else None
            if order is not None:
                Ck, Dk = Ck[order], Dk[order]
            radii = [closed_loop_radius((s.A, s.B, s.C, s.D), (Ak, Bk, Ck, Dk)) for s in ss]
            return [eigenvalue_check(radii, pnames, models="the python-control models", actuators=names)]

        return cls("python-control", f"{len(ss)} python-control model(s)", model(omega), model, eig_check)


@dataclass(frozen=True)
class Design:
    """A design and everything known about it: the synthesis, the verification, the FRD it was verified on,
    the per-plant analysis (:func:`plant_summaries`), the settings and the timings; :mod:`frdsynth.record`
    makes the design record of it.

    ``spec``: the specification designed to (measured data: with the loop-gain bounds of
    ``phase_resolution``); ``band_hz``: the design grid's first and last frequency (Hz);
    ``extensions``: the record's blocks of a plant source or of a further check (``benchmark``,
    ``periodic``, ``population``, ...).
    """

    source: PlantSource
    spec: Spec
    synthesis: SynthesisResult
    verification: Verification
    verify_frd: FRD
    poles: PoleEstimate
    band_hz: tuple[float, float]
    plants: list
    settings: dict
    timing_s: dict
    extensions: dict = field(default_factory=dict)

    @property
    def controller(self) -> Controller:
        return self.synthesis.controller

    def amended(self, controller: Controller, checks, *, extension: tuple[str, dict] | None = None) -> "Design":
        """This design with ``controller`` in its place (e.g. the same feedback with a learning table), the
        ``checks`` added to its verification, and ``extension`` = (name, block) added to its extensions."""
        ext = dict(self.extensions)
        if extension is not None:
            ext[extension[0]] = extension[1]
        return replace(self, synthesis=replace(self.synthesis, controller=controller),
                       verification=Verification(self.verification.checks + tuple(checks)), extensions=ext)


def default_design_points(n_measured: int) -> int:
    """The default design grid of measured data: a quarter of the points (at least 10, at most all), which
    leaves 3x as many independent verification points before the refinement adds any (verification asks
    for 2x, :mod:`frdsynth.verify.bounds`)."""
    return min(n_measured, max(10, n_measured // DESIGN_FRACTION))


def subsample(frd: FRD, n: int) -> FRD:
    """``n`` of the frequencies of ``frd``, uniformly spread over the index range (first and last kept):
    log-spaced data stay log-spaced."""
    if n >= frd.omega.size:
        return frd
    if n < 10:
        raise ValidationError(f"design_points must be at least 10 (got {n})")
    return frd.at(np.unique(np.linspace(0, frd.omega.size - 1, n).round().astype(int)))


@one_blas_thread
def design(
    source: PlantSource,
    spec: Spec,
    param: Parametrization,
    *,
    spectra: Spectra = _no_spectra,
    design_omega: np.ndarray | None = None,
    design_points: int | None = None,
    iterations: int = 2,
    rel_tol: float = REL_TOL,
    solver: str = "ipm",
    settings: SolverSettings | None = None,
    progress: Callable[[str], None] | None = None,
    initial: Controller | None = None,
    settings_extra: dict | None = None,
    phase_resolution: bool = True,
    beyond_data: bool = True,
) -> Design:
    """Design, verify and record one controller for the plants of ``source``.

    Parameters
    ----------
    spectra : disturbance spectra on any grid (rad/s) by name, in design units.
    design_omega : (model sources) the design grid, rad/s; default the source's own grid.
    design_points : (measured sources) design on this many of the measured points; default
        :func:`default_design_points`. The rest are the verification's independent evidence.
    rel_tol : stop the H2 steps when one lowers the true objective by less than this fraction (0: take
        every step; an H-infinity objective's level can fall slowly for tens of steps before it falls fast).
    initial : a stabilising controller to start from.
    settings_extra : more entries for the record's ``settings`` (e.g. the preset's name).
    phase_resolution : (measured sources) add the loop-gain bounds that let the verification confirm
        stability where the data's phase turns too much between neighbouring points
        (:func:`frdsynth.verify.winding.resolution_constraints`).
    beyond_data : (measured sources) also constrain the H-infinity bounds (and the H2 terms) at points
        beyond the measured band, on the plants extrapolated there (:mod:`frdsynth.verify.extrapolation`:
        below the lowest measured frequency the low-order fit of the pole-count estimate, between the
        highest and Nyquist the plant negligible), so that the design cannot exploit what the data do not
        show; the verification looks there in any case.

    Raises
    ------
    ValidationError : bad input, including a ``poles_at_one`` the data contradict.
    InfeasibleError, SolverError : from the synthesis.
    """
    say = progress or (lambda _line: None)
    t0 = time.perf_counter()
    if iterations < 0:
        raise ValidationError(f"iterations must be a non-negative integer (got {iterations})")
    full = source.frd
    poles = estimate_poles_at_one(full)
    check_declared(spec.poles_at_one, poles)
    if poles.count() is None:
        say(f"note: the data cannot tell the number of poles at z = 1 ({poles.reason()}); designing with the "
            f"declared poles_at_one = {spec.poles_at_one}, and the stability check will say unverified")
    spec, grid = _design_grid(source, spec, spectra, poles, design_omega=design_omega, design_points=design_points,
                              phase_resolution=phase_resolution, beyond_data=beyond_data, say=say)
    frd = grid.frd
    design_spectra = spectra(frd.omega)
    spec.check_against(frd, design_spectra)
    say(_design_line(source, frd, param, spec, poles, iterations, solver))
    res = synthesize(frd, spec, param, spectra=design_spectra, iterations=iterations, rel_tol=rel_tol,
                     solver=solver, progress=say, settings=settings, oracle=grid.oracle, dense_omega=grid.dense_omega,
                     initial=initial, poles=poles, oracle_is_model=source.is_model)
    t_syn = time.perf_counter() - t0
    t1 = time.perf_counter()
    ver, vfrd = _verify(source, spec, param, res, poles, frd, say)
    t_ver = time.perf_counter() - t1
    t2 = time.perf_counter()
    plants = plant_summaries(res, vfrd, spec, param, spectra)
    t_an = time.perf_counter() - t2
    timing = dict(res.timing_s)
    timing.update(synthesis=t_syn, verify=t_ver, analysis=t_an, total=time.perf_counter() - t0)
    settings_d = {
        **(settings_extra or {}), "order": param.order, "iterations": iterations, "rel_tol": rel_tol,
        "solver": solver, **_grid_settings(res, full, vfrd), "fixed_integrator": bool(param.fixed_den.size > 1),
        "margin": spec.margin, "poles_at_one": spec.poles_at_one,
        "initial": "given" if initial is not None else "derived",
        "phase_resolution": bool(phase_resolution) and not source.is_model,
    }
    return Design(source, spec, res, ver, vfrd, poles, (float(frd.freq_hz[0]), float(frd.freq_hz[-1])), plants,
                  settings_d, timing)


def _design_line(source: PlantSource, frd: FRD, param: Parametrization, spec: Spec, poles: PoleEstimate,
                 iterations: int, solver: str) -> str:
    """The ``design:`` line: plants, channels, the grid (measured, model, beyond the data), the settings."""
    full, n_ext = source.frd, frd.n_extrapolated
    return (f"design: {frd.n_plants} plants x {frd.n_channels} channels ({', '.join(frd.channel_names)}), "
            f"{frd.omega.size - n_ext} {'model' if source.is_model else f'of {full.omega.size} measured'} frequencies"
            + (f" and {n_ext} beyond them ({_beyond_words(frd, full)})" if n_ext else "")
            + f", order {param.order}, {iterations} H2 steps, solver {solver}, {spec.poles_at_one} pole(s) at z = 1 "
            f"(data: {'cannot tell' if poles.count() is None else poles.count()})")


def _grid_settings(res: SynthesisResult, full: FRD, vfrd: FRD) -> dict:
    """The record's counts of points: designed on, added by the refinement, beyond the data, measured or
    modelled, verified on."""
    return {"design_points": int(res.design_omega.size), "refined_points": int(res.refined_points),
            "extrapolated_points": int(res.extrapolated_omega.size), "source_points": int(full.omega.size),
            "verify_points": int(vfrd.omega.size)}


@dataclass(frozen=True)
class _Grid:
    """Where a design is computed: the plants on the design grid, the oracle that gives the plants and the
    spectra on any grid the refinement asks for (None: nothing beyond the design grid), and the dense grid
    the refinement picks points from (measured data: every measured point; a model: its own)."""

    frd: FRD
    oracle: Callable[[np.ndarray], tuple[FRD, dict[str, Spectrum]]] | None
    dense_omega: np.ndarray | None


def _beyond_words(frd: FRD, full: FRD) -> str:
    """Where the design's extrapolated points lie and what the plant is there."""
    ext = frd.omega[frd.is_extrapolated]
    out = []
    if np.any(ext < full.omega[0]):
        out.append(f"down to {hz(ext[0] / (2 * np.pi))} Hz on the low-order fit of the lowest points")
    if np.any(ext > full.omega[-1]):
        out.append("up to Nyquist with the plant negligible")
    return ", ".join(out)


def _known(source: PlantSource, ext: Extrapolation | None, omega: np.ndarray) -> FRD:
    """The plants at ``omega``: the measured points among them, and the extrapolation at those beyond the
    measured band."""
    omega = np.asarray(omega, dtype=float)
    full = source.frd
    beyond = (omega < full.omega[0]) | (omega > full.omega[-1])
    if ext is None or not beyond.any():
        return source.response(omega)
    if beyond.all():
        return ext.frd(omega)
    return source.response(omega[~beyond]).merged(ext.frd(omega[beyond]))


def _design_grid(source: PlantSource, spec: Spec, spectra: Spectra, poles: PoleEstimate, *, design_omega,
                 design_points, phase_resolution: bool, beyond_data: bool, say) -> tuple[Spec, _Grid]:
    """The specification to design to and its grid: a model on ``design_omega`` (default its own grid);
    measured data on a subset of their points, with the loop-gain bounds of ``phase_resolution``, and
    (``beyond_data``) points beyond the measured band on the plants' extrapolation there (a sampled weight,
    known on its own grid only, keeps the design on the measured points)."""
    full = source.frd
    if source.is_model:
        oracle = (lambda om: (source.response(om), spectra(om)))
        omega = full.omega if design_omega is None else np.asarray(design_omega, dtype=float)
        return spec, _Grid(full if np.array_equal(omega, full.omega) else source.response(omega), oracle, None)
    if design_points is not None and design_points < 1:
        raise ValidationError(f"design_points must be a positive integer (got {design_points})")
    extra = resolution_constraints(full) if phase_resolution else ()
    if extra:
        spec = replace(spec, hinf=spec.hinf + extra)
        say("note: " + "; ".join(c.name for c in extra) + ": the loop gain is kept low there, so that the data "
            "can confirm stability (measure more densely there to relax this; phase_resolution = false turns "
            "it off)")
    frd = subsample(full, design_points or default_design_points(full.omega.size))
    dense = full.omega
    ext = None
    if beyond_data and not any(c.weight.kind == "frd" for c in spec.hinf + spec.hinf_objective):
        ext = extrapolate(full, poles)
        design_ext = np.union1d(ext.below_omega(stride=BELOW_DESIGN_STRIDE), ext.above_omega())
        if design_ext.size:
            frd = frd.merged(ext.frd(design_ext))
            dense = np.union1d(dense, np.union1d(ext.below_omega(), ext.above_omega()))
    oracle = (lambda om: (_known(source, ext, om), spectra(om)))
    return spec, _Grid(frd, oracle if dense.size > frd.omega.size else None, dense)


def _verify(source: PlantSource, spec: Spec, param: Parametrization, res: SynthesisResult, poles: PoleEstimate,
            frd: FRD, say) -> tuple[Verification, FRD]:
    """The verification of the design ``res`` (computed on ``frd``) and the FRD it was made on: a model's
    dense grid, or every measured point."""
    if not source.is_model:
        full = source.frd
        say(f"verify: H-infinity bounds and winding number on all {full.omega.size} measured points")
        return verify_design(res.theta, spec, param, frd=full, design_omega=res.design_omega, poles=poles), full
    # the refinement's dense grid (at least 3x the design grid, refined on the model where it could not
    # resolve a bound); the verification refines it further on the model where it must
    vfrd = res.dense_frd
    if vfrd is None:
        n = VERIFY_FACTOR * res.design_omega.size
        vfrd = source.response(np.union1d(np.linspace(frd.omega[0], frd.omega[-1], n), res.design_omega))
    say("verify: H-infinity bounds on a dense model grid" +
        (", closed-loop eigenvalues" if source.state_space_check else ", winding number"))
    ver = verify_design(res.theta, spec, param, frd=vfrd, design_omega=res.design_omega,
                        state_space_check=source.state_space_check, poles=poles, oracle=source.model)
    return ver, vfrd


def plant_summaries(res: SynthesisResult, vfrd: FRD, spec: Spec, param: Parametrization, spectra: Spectra) -> list:
    """Per plant: margins (on the verification grid), the H-infinity constraints' and objectives' levels
    there, the H2 terms on the design grid."""
    cl = closed_loop(vfrd, res.controller)
    ev = Evaluator(vfrd, replace(spec, objective=(), h2=()), param, {})
    levels = ev.hinf_values(res.theta)
    objective_levels = [ev.level(res.theta, c) for c in spec.hinf_objective]
    terms = list(spec.objective) + [t for h in spec.h2 for t in h.terms]
    values = {}
    if terms:
        # the H2 terms on the design grid (where the objective was minimised; its points are points of the
        # verification grid)
        idx = np.flatnonzero(np.isin(vfrd.omega, res.design_omega))
        dfrd = vfrd.at(idx)
        ev2 = Evaluator(dfrd, spec, param, spectra(dfrd.omega))
        values = {t.label: ev2.term_values(res.theta, t) for t in terms}
    out = []
    f = vfrd.freq_hz
    for i, name in enumerate(vfrd.plant_names):
        out.append({"plant": name, **loop_margins(cl.L[i], vfrd.omega).as_dict(),
                    "hinf": _peaks(spec.hinf, levels, i, f),
                    "hinf_objective": _peaks(spec.hinf_objective, objective_levels, i, f),
                    "h2_terms": {k: float(v[i]) for k, v in values.items()}})
    return out


def _peaks(groups, levels, i: int, freq_hz: np.ndarray) -> dict:
    """{name: {level, freq_hz}}: every group's largest |W M| (levels (plants, N) each) for plant ``i``."""
    out = {}
    for c, M in zip(groups, levels):
        k = int(np.argmax(M[i]))
        out[c.name] = {"level": float(M[i, k]), "freq_hz": float(freq_hz[k])}
    return out
