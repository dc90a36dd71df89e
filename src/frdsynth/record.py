"""The design record and the design directory: what every design writes, whatever its plant source.

The record is the contract between the design pipeline, verification, the report and the fleet. This
module builds it from a :class:`frdsynth.pipeline.Design` (:meth:`DesignRecord.of`) and is the one owner of
the design directory: its file names, its atomic writes (:func:`write_design`), what an earlier run left
there (:func:`set_aside_stale`, :func:`write_error`) and reading it back (:func:`load_record`,
:func:`controller_file`)::

    DIR/controller.json             the controller of a verified design
    DIR/controller.unverified.json  the controller when the verification failed or could not decide
    DIR/metrics.json                the record
    DIR/frd.npz                     the measured data, where the record's ``source.data_file`` names it
    DIR/report.html                 the report (:mod:`frdsynth.report.html`)
    DIR/error.txt                   a fleet's design that could not be computed: the exception, one line

The record's schema is versioned by ``format``; a reader refuses another major version. Top-level keys:

``format``            ``"frdsynth.design/1"``
``status``            ``"verified"`` | ``"failed"`` | ``"unverified"`` (the verification's status)
``source``            the plant source: ``kind`` (``"measured"``, ``"hdd-benchmark"``, ``"python-control"``),
                      ``description``, ``plants``, ``channels``, ``Ts`` (s), ``points`` (of its FRD),
                      ``files`` (measured data), ``data_file`` (the FRD kept in the design directory, e.g.
                      ``frd.npz``, or null when the source is a model the report can rebuild)
``settings``          order, iterations, design and verification grid sizes, solver, fixed integrator,
                      margin, poles_at_one, how K_0 was found
``spec``              ``hinf``: [{name, map, channel, actuators, plants}], ``hinf_objective``: [{name, map,
                      channel, actuators, plants, scale}], ``objective``: [labels of the H2 terms],
                      ``h2``: [{name, bound, mode, terms}]
``hinf_bounds``       per H-infinity constraint its bound 1/|W| in dB on a log grid: {name, map, channel,
                      actuators, freq_hz: [...], bound_db: [...]} (null where unbounded)
``poles_at_one``      the data's estimate (:class:`frdsynth.verify.PoleEstimate.as_dict`), or null
``plants``            per plant: ``plant``, the margins of :meth:`frdsynth.analysis.Margins.as_dict`
                      (crossover, GM and PM with frequencies, all crossings, disk margin, peak |S|),
                      ``hinf``: {constraint name: {level, freq_hz}} on the verification grid,
                      ``hinf_objective``: {objective name: {level, freq_hz}} there too,
                      ``h2_terms``: {term label: value} (variances in design units) on the design grid
``iterations``        per solve: index, kind, status, objective, bound, IPM iterations, times, cones,
                      residuals, note, groups [{name, kind, worst, limit}], levels of the H-infinity
                      objectives on the design grid [{name, level, freq_hz, plant, scale}],
                      previous_objective (H2 steps: the step's reference controller's true objective on the
                      same grid; null for K_0)
``objective_history`` the true objective after each solve: the plant-averaged H2 terms plus every
                      H-infinity objective's scale * level^2
``verification``      {status, passed, checks: [{name, kind, status, passed, detail, evidence}]}; ``kind``
                      is :class:`frdsynth.verify.CheckKind`'s value (``hinf``, ``stability-eigenvalues``,
                      ``stability-winding``, ``learning-convergence``) or null for a check made by hand.
                      Records written before it had no ``kind``: readers take a missing one as null
``timing_s``          synthesis, solve, assemble, verify, analysis, total (s)
``extensions``        per plant source, e.g. ``benchmark``: the time-domain scores {cases, worst, example,
                      stable_dsa, stable_vcm_only, analysis}

Values are strict JSON: no NaN or infinity (null instead).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import ValidationError
from .io.controller_json import save_controller
from .io.files import atomic_write_text
from .io.frd_files import write_npz
from .io.jsonutil import json_safe, write_json

FORMAT = "frdsynth.design/1"
CONTROLLER_FILE = "controller.json"
UNVERIFIED_CONTROLLER_FILE = "controller.unverified.json"
METRICS_FILE = "metrics.json"
DATA_FILE = "frd.npz"
REPORT_FILE = "report.html"
ERROR_FILE = "error.txt"
# what a run leaves that a later run of other results must not seem to have written (the record and the
# data are always rewritten by a design that is written)
STALE = (CONTROLLER_FILE, UNVERIFIED_CONTROLLER_FILE, REPORT_FILE)
BOUND_GRID_POINTS = 400


@dataclass(frozen=True)
class DesignRecord:
    """One design's record (module docstring); :meth:`as_dict` is the ``metrics.json`` content."""

    status: str
    source: dict
    settings: dict
    spec: dict
    hinf_bounds: list
    poles_at_one: dict | None
    plants: list
    iterations: list
    objective_history: list
    verification: dict
    timing_s: dict
    extensions: dict = field(default_factory=dict)

    @classmethod
    def of(cls, design) -> "DesignRecord":
        """The record of a :class:`frdsynth.pipeline.Design`."""
        src, res, spec = design.source, design.synthesis, design.spec
        return cls(
            status=record_status(design.verification),
            source=src.as_dict(data_file=None if src.is_model else DATA_FILE),
            settings=design.settings, spec=spec_summary(spec), hinf_bounds=bounds_json(spec, *design.band_hz),
            poles_at_one=design.poles.as_dict(), plants=design.plants, iterations=iterations_json(res),
            objective_history=[float(r.objective) for r in res.history],
            verification=design.verification.as_dict(), timing_s=design.timing_s,
            extensions=design.extensions,
        )

    def as_dict(self) -> dict:
        return json_safe({
            "format": FORMAT, "status": self.status, "source": self.source, "settings": self.settings,
            "spec": self.spec, "hinf_bounds": self.hinf_bounds, "poles_at_one": self.poles_at_one,
            "plants": self.plants, "iterations": self.iterations, "objective_history": self.objective_history,
            "verification": self.verification, "timing_s": self.timing_s, "extensions": self.extensions,
        })


def record_status(ver) -> str:
    """The design record's ``status`` of a :class:`frdsynth.verify.Verification`: verified, failed or
    unverified."""
    return {"passed": "verified", "failed": "failed", "unverified": "unverified"}[ver.status.value]


def _group_summary(c) -> dict:
    return {"name": c.name, "map": c.map, "channel": c.channel, "actuators": list(c.actuators) if c.actuators else None,
            "plants": list(c.plants) if c.plants is not None else None}


def spec_summary(spec) -> dict:
    """The record's ``spec`` of a :class:`frdsynth.spec.Spec`."""
    return {
        "name": spec.name, "poles_at_one": spec.poles_at_one, "margin": spec.margin,
        "hinf": [_group_summary(c) for c in spec.hinf],
        "hinf_objective": [{**_group_summary(c), "scale": c.scale} for c in spec.hinf_objective],
        "objective": [t.label for t in spec.objective],
        "h2": [{"name": h.name, "bound": h.bound, "mode": h.mode, "terms": [t.label for t in h.terms]}
               for h in spec.h2],
    }


def bounds_json(spec, f_lo_hz: float, f_hi_hz: float, n: int = BOUND_GRID_POINTS) -> list[dict]:
    """Every H-infinity bound 1/|W| in dB on a log grid over the design band (None where unbounded)."""
    f = np.geomspace(max(f_lo_hz, 1e-3), f_hi_hz, n)
    out = []
    for c in spec.hinf:
        w = c.weight.magnitude(2 * np.pi * f) if c.weight.kind != "frd" else None
        if w is None:
            continue
        with np.errstate(divide="ignore"):
            bound_db = np.where(w > 0, -20 * np.log10(np.maximum(w, 1e-300)), np.inf)
        out.append({"name": c.name, "map": c.map, "channel": c.channel,
                    "actuators": list(c.actuators) if c.actuators else None,
                    "freq_hz": [float(x) for x in f], "bound_db": [float(x) if np.isfinite(x) else None for x in bound_db]})
    return out


def iterations_json(res) -> list[dict]:
    """The record's ``iterations`` of a :class:`frdsynth.synthesis.SynthesisResult`."""
    return [
        {"index": r.index, "kind": r.kind, "status": r.status, "objective": float(r.objective),
         "bound": float(r.bound), "ipm_iterations": int(r.ipm_iterations), "solve_time_s": float(r.solve_time_s),
         "assemble_time_s": float(r.assemble_time_s), "cones": int(r.cones), "solver": r.solver, "note": r.note,
         "residuals": r.residuals, "previous_objective": r.previous_objective,
         "groups": [{"name": g.name, "kind": g.kind, "worst": float(g.worst), "limit": float(g.limit)}
                    for g in r.groups],
         "levels": [{"name": v.name, "level": v.level, "freq_hz": v.where_hz, "plant": v.plant, "scale": v.scale}
                    for v in r.levels]}
        for r in res.history
    ]


# ---------------------------------------------------------------- the design directory
def controller_file(status: str) -> str:
    """The controller's file name of a record with this ``status``: only a verified design writes
    ``controller.json``, so that no unverified controller can be taken for one."""
    return CONTROLLER_FILE if status == "verified" else UNVERIFIED_CONTROLLER_FILE


def write_design(directory, controller, record: dict, *, data=None, set_aside: bool = True,
                 say: Callable[[str], None] | None = None) -> Path:
    """Write one design into ``directory`` (created if missing), every file atomically, and return the
    controller's path.

    ``record``: the ``metrics.json`` content (:meth:`DesignRecord.as_dict`); its status names the
    controller's file (:func:`controller_file`); ``data``: the FRD that the record's ``source.data_file``
    names (measured data). The outputs of an earlier run that would contradict this one (the other
    controller file, a report of other results, an error file) are renamed ``NAME.stale`` and said through
    ``say`` (:func:`set_aside_stale`), or, without ``set_aside`` (a fleet's own directories), removed.
    """
    out = Path(directory)
    name = controller_file(record["status"])
    data_file = record["source"].get("data_file")
    if (data is None) != (data_file is None):
        raise ValueError("the data written must be the data the record names (source.data_file)")
    if data is not None:
        write_npz(data, out / data_file)
    save_controller(controller, out / name)
    write_json(out / METRICS_FILE, record)
    if set_aside:
        set_aside_stale(out, keep=name, say=say)
    else:
        _remove(out, (*STALE, ERROR_FILE), keep=name)
    return out / name


def save_design(directory, design, *, set_aside: bool = True, say: Callable[[str], None] | None = None) -> Path:
    """:func:`write_design` of a :class:`frdsynth.pipeline.Design`: its controller, its record and, for
    measured data, the data."""
    return write_design(directory, design.controller, DesignRecord.of(design).as_dict(),
                        data=None if design.source.is_model else design.source.frd, set_aside=set_aside, say=say)


def set_aside_stale(directory, *, keep: str | None = None, say: Callable[[str], None] | None = None) -> None:
    """Rename the outputs of an earlier run in ``directory`` (:data:`STALE`, except ``keep``) to
    ``NAME.stale`` and say so, so that nothing left there looks like this run's result."""
    out = Path(directory)
    for name in STALE:
        p = out / name
        if name != keep and p.exists():
            p.replace(out / f"{name}.stale")
            if say is not None:
                say(f"note: {p} is from an earlier run: renamed to {name}.stale")


def write_error(directory, message: str) -> None:
    """A design that could not be computed (a fleet's): ``error.txt`` holds ``message`` (one line), and
    every other output of an earlier run there, the record included, is removed."""
    out = Path(directory)
    atomic_write_text(out / ERROR_FILE, message + "\n")
    _remove(out, (*STALE, METRICS_FILE), keep=ERROR_FILE)


def _remove(out: Path, names, *, keep: str) -> None:
    for name in names:
        if name != keep and (out / name).exists():
            (out / name).unlink()


def load_record(directory) -> dict:
    """``directory/metrics.json`` as a dictionary; a missing, malformed or foreign file is a one-line
    ``ValidationError`` naming it."""
    path = Path(directory) / METRICS_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValidationError(f"{path}: no such design record (written by 'frdsynth design' or "
                              "'frdsynth hdd design')") from None
    except OSError as exc:
        raise ValidationError(f"{path}: cannot read ({exc.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValidationError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ValidationError(f"{path}: expected a JSON object")
    fmt = data.get("format")
    if not isinstance(fmt, str) or not fmt.startswith("frdsynth.design/"):
        raise ValidationError(f"{path}: not a frdsynth design record (format {fmt!r}, expected {FORMAT!r})")
    if fmt.split("/", 1)[1].split(".")[0] != FORMAT.split("/", 1)[1]:
        raise ValidationError(f"{path}: design record format {fmt!r}; this frdsynth reads {FORMAT!r}")
    return data
