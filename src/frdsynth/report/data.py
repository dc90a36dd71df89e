"""What the design report shows, computed once: inputs read from a design directory, closed-loop
frequency responses on a dense grid, the benchmark analysis and the re-simulation of the controller.

Computing lives here, drawing in :mod:`.figures`, page assembly in :mod:`.html`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from ..analysis import ClosedLoop, closed_loop
from ..controller import Controller
from ..errors import ValidationError
from ..hdd import CaseAnalysis, SimResult, analyze, benchmark_frd, simulate
from ..io.controller_json import load_controller

CONTROLLER_FILE = "controller.json"
UNVERIFIED_CONTROLLER_FILE = "controller.unverified.json"  # what a design that failed verification writes
METRICS_FILE = "metrics.json"
F_MIN_HZ = 10.0
F_MAX_HZ = 25200.0


@dataclass(frozen=True)
class ReportInputs:
    """The controller and the metrics dictionary (metrics.json, keys optional) of one design;
    ``controller_file``: the file the controller was read from."""

    source_dir: FsPath
    controller: Controller
    metrics: dict
    controller_file: str = CONTROLLER_FILE

    @property
    def unverified(self) -> bool:
        return self.controller_file == UNVERIFIED_CONTROLLER_FILE


@dataclass(frozen=True)
class ReportData:
    """Everything the report draws and tabulates.

    ``freq_hz`` (N,) log grid; ``dsa``/``vcm_only``: closed loops of all 9 cases with both actuators
    resp. the VCM alone; ``analysis``: :class:`frdsynth.hdd.CaseAnalysis` per case; ``sim``: the
    re-simulation of the cases whose DSA loop is stable (None when there is none), with traces.
    """

    inputs: ReportInputs
    freq_hz: np.ndarray
    dsa: ClosedLoop
    vcm_only: ClosedLoop
    analysis: tuple[CaseAnalysis, ...]
    sim: SimResult | None

    @property
    def sim_by_case(self) -> dict:
        return {} if self.sim is None else {r.case.number: r for r in self.sim.cases}


def load_inputs(directory) -> ReportInputs:
    """Read ``controller.json`` and ``metrics.json`` of ``directory``; a missing or malformed file is a
    one-line :class:`ValidationError` naming it.

    A design that failed verification leaves ``controller.unverified.json`` instead: it is read when
    there is no ``controller.json``, or when metrics.json records the failure (a ``controller.json``
    beside it is then left over from an earlier run).
    """
    d = FsPath(directory)
    if not d.is_dir():
        raise ValidationError(f"{d}: no such design directory")
    mpath = d / METRICS_FILE
    try:
        metrics = json.loads(mpath.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValidationError(f"{mpath}: no such metrics file (written by 'frdsynth hdd design')") from None
    except OSError as exc:
        raise ValidationError(f"{mpath}: cannot read ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise ValidationError(f"{mpath}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(metrics, dict):
        raise ValidationError(f"{mpath}: expected a JSON object")
    ver = metrics.get("verification")
    failed = isinstance(ver, dict) and ver.get("passed") is False
    name = CONTROLLER_FILE
    if (d / UNVERIFIED_CONTROLLER_FILE).exists() and (failed or not (d / CONTROLLER_FILE).exists()):
        name = UNVERIFIED_CONTROLLER_FILE
    return ReportInputs(d, load_controller(d / name), metrics, name)


def compute(inputs: ReportInputs, *, n_freq: int = 2000) -> ReportData:
    """Closed loops on ``n_freq`` log-spaced frequencies (10 Hz .. 25.2 kHz), the per-case analysis and
    the benchmark re-simulation (stable cases only) of ``inputs.controller``."""
    freq_hz = np.logspace(math.log10(F_MIN_HZ), math.log10(F_MAX_HZ), int(n_freq))
    frd = benchmark_frd(2 * np.pi * freq_hz)
    K = inputs.controller
    analysis = tuple(analyze(K))
    stable = [a.case.number for a in analysis if a.stable_dsa]
    sim = simulate(K, cases=stable, keep_traces=True) if stable else None
    return ReportData(
        inputs=inputs,
        freq_hz=freq_hz,
        dsa=closed_loop(frd, K),
        vcm_only=closed_loop(frd, K, channels=["vcm"]),
        analysis=analysis,
        sim=sim,
    )


def hinf_bounds(metrics: dict, map_name: str, *, vcm_only: bool):
    """``(label, freq_hz, bound_db)`` of the H-infinity bounds in ``metrics["hinf_bounds"]`` on map
    ``map_name`` ("S", "U", ...) for the VCM-only loop (``actuators == ["vcm"]``) or the dual-stage loop
    (``actuators`` null or both); U bounds only on the VCM channel (``channel`` null or "vcm")."""
    out = []
    for b in metrics.get("hinf_bounds") or []:
        if not isinstance(b, dict) or b.get("map") != map_name:
            continue
        acts = b.get("actuators")
        is_vcm_only = acts is not None and list(acts) == ["vcm"]
        if is_vcm_only != vcm_only:
            continue
        if map_name == "U" and b.get("channel") not in (None, "vcm"):
            continue
        try:
            f = np.asarray(b["freq_hz"], dtype=float)
            db = np.asarray(b["bound_db"], dtype=float)
        except (KeyError, TypeError, ValueError):
            continue
        if f.shape == db.shape and f.size:
            out.append((str(b.get("name", map_name)), f, db))
    return out


def case_scores(block) -> dict:
    """``{case: (three_sigma_pct, max_abs_ycp_nm)}`` of a metrics ``cases`` list (entries without a
    case number are ignored)."""
    out = {}
    for c in block or []:
        if isinstance(c, dict) and isinstance(c.get("case"), int):
            out[c["case"]] = (_num(c.get("three_sigma_pct")), _num(c.get("max_abs_ycp_nm")))
    return out


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan
