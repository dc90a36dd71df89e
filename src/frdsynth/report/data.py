"""What the design report shows, computed once from a design directory: the record, the controller, the
plants of the record's source and the closed loops on the plants' grid.

Any design directory: ``metrics.json`` (:mod:`frdsynth.record`), the controller (``controller.json``, or
``controller.unverified.json`` when the record's status is not ``"verified"``) and, for measured data, the
FRD kept beside them (the record's ``source.data_file``). Measured plants are shown on exactly their
measured points; a model is evaluated on a log grid over the record's band, by the record extension that
has one (an :class:`Extension`, :mod:`.extensions`).

Computing lives here (an extension's own part with it), drawing in :mod:`.figures`, page assembly in
:mod:`.html`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, NoReturn

import numpy as np

from ..analysis import ClosedLoop, Crossing, Margins, closed_loop, margins
from ..controller import Controller
from ..errors import ValidationError
from ..frd import FRD
from ..io.controller_json import load_controller
from ..io.frd_files import read_npz
from ..record import METRICS_FILE, controller_file, load_record
from ..step_response import StepResponse, grid_period, step_response

STATUSES = ("verified", "failed", "unverified")
# margins that are +inf when their crossing does not exist (the record writes null for inf and NaN)
_INF_WHEN_NULL = ("gain_margin_db", "phase_margin_deg", "disk_gain_margin_db")
_MARGIN_FLOATS = ("crossover_hz", "gain_margin_db", "gain_margin_hz", "phase_margin_deg", "phase_margin_hz",
                  "disk_margin", "disk_margin_hz", "disk_gain_margin_db", "disk_phase_margin_deg",
                  "peak_sensitivity_db", "peak_sensitivity_hz", "modulus_margin")


@dataclass(frozen=True)
class ReportInputs:
    """The record (``metrics.json`` as a dictionary) and the controller of one design directory;
    ``controller_file``: the file the controller was read from."""

    source_dir: Path
    record: dict
    controller: Controller
    controller_file: str

    @property
    def status(self) -> str:
        """``"verified"``, ``"failed"`` or ``"unverified"``."""
        return self.record["status"]


@dataclass(frozen=True)
class Bound:
    """One H-infinity bound 1/|W| of the record: ``bound_db`` (dB, NaN where unbounded) on ``freq_hz``
    (Hz); ``actuators``: the active channels of its loop (None: all); ``plants``: the plants it applies
    to (None: all)."""

    name: str
    map: str
    channel: str | None
    actuators: tuple[str, ...] | None
    plants: tuple[str, ...] | None
    freq_hz: np.ndarray
    bound_db: np.ndarray

    @property
    def constant_db(self) -> float | None:
        """The level in dB when the bound is one constant over its whole band, else None."""
        b = self.bound_db
        if b.size and np.all(np.isfinite(b)) and np.ptp(b) < 1e-6:
            return float(b[0])
        return None


@dataclass(frozen=True)
class Loop:
    """The closed loops of all plants with the channels ``actuators`` active (the others failed,
    G_j = 0); ``full``: every channel is active."""

    actuators: tuple[str, ...]
    full: bool
    cl: ClosedLoop

    @property
    def label(self) -> str:
        names = " + ".join(self.actuators)
        return f"all actuators ({names})" if self.full else f"{names} only"

    def response(self, map_name: str, channel: str | None = None) -> np.ndarray:
        """The map ``"S"``, ``"T"``, ``"U"`` or ``"Y"`` (the last two of ``channel``), (plants, N)."""
        if map_name in ("S", "T"):
            return getattr(self.cl, map_name)
        return getattr(self.cl, map_name)[:, self.cl.channel_names.index(channel)]


@dataclass(frozen=True)
class ReportData:
    """Everything the generic report draws and tabulates.

    ``frd``: the plants on the report grid (the measured points, or the model on a log grid);
    ``loops``: the full loop first, then one per actuator subset the spec names; ``K``: (channels, N) the
    controller on ``frd.omega`` in the FRD's channel order; ``margins``: per plant, the record's margins
    (on the verification grid); ``recomputed``: per plant, the margins on the report grid; ``bounds``: the
    record's H-infinity bounds; ``extras``: per extension key, the data its :attr:`Extension.compute`
    made.
    """

    inputs: ReportInputs
    frd: FRD
    measured: bool
    loops: tuple[Loop, ...]
    K: np.ndarray
    margins: tuple[Margins, ...]
    recomputed: tuple[Margins, ...]
    bounds: tuple[Bound, ...]
    extras: dict = field(default_factory=dict)
    step: StepResponse | None = None
    step_note: str = ""

    @property
    def record(self) -> dict:
        return self.inputs.record

    def bounds_on(self, loop: Loop, map_name: str, channel: str | None = None) -> list[Bound]:
        """The bounds on ``map_name`` (of ``channel``) of ``loop``."""
        return [b for b in self.bounds if b.map == map_name and b.channel == channel
                and _subset(b.actuators, self.frd.channel_names) == loop.actuators]

    def process_sensitivity(self, loop: Loop, channel: str) -> np.ndarray:
        """G_j S of ``loop`` for the channel ``channel`` (plants, N): from a disturbance at actuator j's
        input to the output."""
        return self.frd.response[:, self.frd.channel_index(channel)] * loop.cl.S

    def s_bound_db(self) -> float | None:
        """The tightest constant |S| bound (dB) of the full loop, or None when the spec has none."""
        levels = [b.constant_db for b in self.bounds if b.map == "S" and b.constant_db is not None
                  and _subset(b.actuators, self.frd.channel_names) == self.frd.channel_names]
        return min(levels) if levels else None


@dataclass(frozen=True)
class Extension:
    """What one block of the record's ``extensions`` (its ``key``) adds to the report.

    ``sections(data, dpi=...)``: its (id, title, html) sections, after the generic ones; ``lead(data)``:
    one more, right after the summary; ``compute(inputs)``: its data, computed once before any section
    (:attr:`ReportData.extras`); ``model(omega, record)``: the plants the record names, of a model source,
    on any grid (rad/s), for a record that keeps no data file.
    """

    key: str
    sections: Callable[..., list[tuple[str, str, str]]]
    lead: Callable[[ReportData], tuple[str, str, str]] | None = None
    compute: Callable[[ReportInputs], object] | None = None
    model: Callable[[np.ndarray, dict], FRD] | None = None


def _subset(actuators, channels: tuple[str, ...]) -> tuple[str, ...]:
    """The active channels of a constraint's ``actuators`` (None: all), in the FRD's order."""
    return channels if actuators is None else tuple(c for c in channels if c in actuators)


def _fail(path: Path, what: str) -> NoReturn:
    raise ValidationError(f"{path}: {what}")


def _check_record(record: dict, path: Path) -> None:
    """The keys the report reads, with their types (one-line ``ValidationError`` naming ``path``)."""
    if record.get("status") not in STATUSES:
        _fail(path, f"'status' must be one of {', '.join(STATUSES)} (got {record.get('status')!r})")
    for key, kind in (("source", dict), ("spec", dict), ("plants", list), ("verification", dict)):
        if not isinstance(record.get(key), kind):
            _fail(path, f"'{key}' missing or not a JSON {'object' if kind is dict else 'array'}")
    if not isinstance(record["source"].get("kind"), str):
        _fail(path, "'source.kind' missing or not a string")
    for key, kind in (("settings", dict), ("timing_s", dict), ("extensions", dict), ("iterations", list),
                      ("objective_history", list), ("hinf_bounds", list)):
        if record.get(key) is not None and not isinstance(record[key], kind):
            _fail(path, f"'{key}' is not a JSON {'object' if kind is dict else 'array'}")
    for key, block in (record.get("extensions") or {}).items():
        if not isinstance(block, dict):
            _fail(path, f"'extensions.{key}' is not a JSON object")
    if not isinstance(record["verification"].get("checks", []), list):
        _fail(path, "'verification.checks' is not a JSON array")
    for i, p in enumerate(record["plants"]):
        if not isinstance(p, dict) or not isinstance(p.get("plant"), str):
            _fail(path, f"plants[{i}] is not an object with a 'plant' name")


def load_inputs(directory) -> ReportInputs:
    """Read the record and the controller of ``directory``; a missing or malformed file is a one-line
    :class:`ValidationError` naming it.

    The controller is ``controller.json`` of a verified design and ``controller.unverified.json``
    otherwise (a design that failed or could not be verified writes that file instead).
    """
    d = Path(directory)
    if not d.is_dir():
        raise ValidationError(f"{d}: no such design directory")
    record = load_record(d)
    _check_record(record, d / METRICS_FILE)
    name = controller_file(record["status"])
    return ReportInputs(d, record, load_controller(d / name), name)


def load_plants(inputs: ReportInputs, *, n_freq: int = 2000,
                model: Callable[[np.ndarray, dict], FRD] | None = None) -> tuple[FRD, bool]:
    """The plants of the record's source and whether they are measured points.

    The FRD file of the design directory (``source.data_file``) when the record names one; else ``model``
    (an extension's, :attr:`Extension.model`) on ``n_freq`` log-spaced frequencies over the record's band
    (``source.f_min_hz`` .. ``f_max_hz``). A model source without one keeps no data the report could
    rebuild: a ``ValidationError``.
    """
    src = inputs.record["source"]
    metrics = inputs.source_dir / METRICS_FILE
    data_file = src.get("data_file")
    if data_file:
        path = inputs.source_dir / str(data_file)
        frd = read_npz(path)
        where, measured = path, True
    elif model is not None:
        f_lo, f_hi = _band(src, metrics)
        frd = model(2 * np.pi * np.geomspace(f_lo, f_hi, int(n_freq)), inputs.record)
        where, measured = metrics, False
    else:
        raise ValidationError(f"{metrics}: the {src['kind']!r} source keeps no data file (source.data_file is "
                              "null): the report cannot rebuild its plants")
    names = src.get("plants")
    if isinstance(names, list) and list(frd.plant_names) != names:
        raise ValidationError(f"{where}: plants {', '.join(frd.plant_names)}; the record has {', '.join(map(str, names))}")
    K = inputs.controller
    if abs(K.Ts - frd.Ts) > 1e-9 * frd.Ts:
        raise ValidationError(f"{inputs.source_dir / inputs.controller_file}: Ts {K.Ts:g} s; the plants' "
                              f"({where.name}) {frd.Ts:g} s")
    if K.n_channels != frd.n_channels:
        raise ValidationError(f"{inputs.source_dir / inputs.controller_file}: {K.n_channels} channel(s); the "
                              f"plants ({where.name}) have {frd.n_channels}")
    return frd, measured


def _band(src: dict, path: Path) -> tuple[float, float]:
    lo, hi = src.get("f_min_hz"), src.get("f_max_hz")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in (lo, hi)) or lo >= hi:
        _fail(path, "'source.f_min_hz' and 'source.f_max_hz' must be two increasing positive frequencies")
    return float(lo), float(hi)


def record_margins(entry: dict, *, where: str) -> Margins:
    """A record's per-plant margins (:meth:`frdsynth.analysis.Margins.as_dict`) as :class:`Margins`:
    null is +inf for a margin whose crossing does not exist, NaN otherwise."""
    values = {}
    for key in _MARGIN_FLOATS:
        v = entry.get(key)
        if v is None:
            values[key] = math.inf if key in _INF_WHEN_NULL else math.nan
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            values[key] = float(v)
        else:
            raise ValidationError(f"{where}: '{key}' is not a number")
    for key in ("phase_crossings", "gain_crossings"):
        try:
            values[key] = tuple(Crossing(math.nan if c["freq_hz"] is None else float(c["freq_hz"]),
                                         math.nan if c["margin"] is None else float(c["margin"]))
                                for c in entry.get(key) or [])
        except (TypeError, KeyError, ValueError):
            raise ValidationError(f"{where}: '{key}' is not a list of {{freq_hz, margin}}") from None
    return Margins(**values)


def record_bounds(record: dict, path: Path) -> tuple[Bound, ...]:
    """The record's ``hinf_bounds`` as :class:`Bound` (the plants a constraint applies to from its
    ``spec.hinf`` entry)."""
    plants_of = {c.get("name"): c.get("plants") for c in record["spec"].get("hinf") or [] if isinstance(c, dict)}
    out = []
    for i, b in enumerate(record.get("hinf_bounds") or []):
        try:
            f = np.asarray(b["freq_hz"], dtype=float)
            db = np.asarray([math.nan if v is None else v for v in b["bound_db"]], dtype=float)
            name, map_name = str(b["name"]), str(b["map"])
        except (TypeError, KeyError, ValueError):
            raise ValidationError(f"{path}: hinf_bounds[{i}] needs name, map, freq_hz and bound_db") from None
        if f.ndim != 1 or f.shape != db.shape:
            _fail(path, f"hinf_bounds[{i}]: freq_hz and bound_db differ in length")
        acts, plants = b.get("actuators"), plants_of.get(name)
        out.append(Bound(name, map_name, b.get("channel"), tuple(acts) if acts else None,
                         tuple(plants) if plants is not None else None, f, db))
    return tuple(out)


def loop_subsets(record: dict, channels: tuple[str, ...]) -> list[tuple[str, ...]]:
    """All channels first, then every other actuator subset the spec's H-infinity constraints and
    objectives name."""
    out = [channels]
    for c in (record["spec"].get("hinf") or []) + (record["spec"].get("hinf_objective") or []):
        acts = c.get("actuators") if isinstance(c, dict) else None
        sub = _subset(acts, channels)
        if sub and sub not in out:
            out.append(sub)
    return out


def compute(inputs: ReportInputs, *, n_freq: int = 2000, extensions: tuple[Extension, ...] = ()) -> ReportData:
    """The plants of the record's source (:func:`load_plants`, with the model of the first of ``extensions``
    that has one), the closed loops of every actuator subset, the controller's response and the margins;
    then each extension's data."""
    frd, measured = load_plants(inputs, n_freq=n_freq, model=next((e.model for e in extensions if e.model), None))
    K = inputs.controller
    channels = frd.channel_names
    loops = tuple(Loop(sub, sub == channels, closed_loop(frd, K, channels=None if sub == channels else list(sub)))
                  for sub in loop_subsets(inputs.record, channels))
    Kw = K.freq_response(frd.omega)
    if set(K.channel_names) == set(channels):
        Kw = Kw[[K.channel_names.index(c) for c in channels]]
    path = inputs.source_dir / METRICS_FILE
    by_name = {p["plant"]: p for p in inputs.record["plants"]}
    missing = [n for n in frd.plant_names if n not in by_name]
    if missing:
        _fail(path, f"'plants' has no entry for {', '.join(missing)}")
    recorded = tuple(record_margins(by_name[n], where=f"{path}: plant {n}") for n in frd.plant_names)
    extras = {e.key: e.compute(inputs) for e in extensions if e.compute is not None}
    step, step_note = closed_loop_step(inputs, frd, measured, Kw)
    return ReportData(inputs, frd, measured, loops, Kw, recorded, tuple(margins(loops[0].cl)),
                      record_bounds(inputs.record, path), extras, step, step_note)


def integrator_in_loop(record: dict, controller: Controller) -> bool:
    """Whether the loop has a pole at z = 1: in the controller (a fixed integrator, or one of an initial
    controller) or in the plants (the pole count at z = 1 the design used)."""
    poles = controller.poles()
    declared = (record.get("settings") or {}).get("poles_at_one")
    return bool(np.any(np.abs(poles - 1.0) < 1e-6)) or (isinstance(declared, int) and declared > 0)


def closed_loop_step(inputs: ReportInputs, frd: FRD, measured: bool,
                     K: np.ndarray) -> tuple[StepResponse | None, str]:
    """The step response of the full loop from measured plants on the bins of one period, with the band of
    their std (:func:`frdsynth.step_response.step_response`), and ""; or None and why there is none."""
    if not measured:
        return None, ("the plants are a model evaluated on a log grid, not measured on the bins k/(N Ts) of one "
                      "period, which the estimate needs")
    try:
        grid_period(frd.omega, frd.Ts)
    except ValidationError as e:
        return None, f"the measured grid is not the bins of one period: {e}"
    return step_response(frd.omega, frd.response, K, frd.Ts, std=frd.std,
                         integrator=integrator_in_loop(inputs.record, inputs.controller)), ""
