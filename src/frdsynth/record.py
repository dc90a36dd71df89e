"""The design record: what every design writes as ``metrics.json``, whatever its plant source.

The record is the contract between the design pipeline, verification, the report and the fleet. Its
schema is versioned by ``format``; a reader refuses another major version. Top-level keys:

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
                      objectives on the design grid [{name, level, freq_hz, plant, scale}]
``objective_history`` the true objective after each solve: the plant-averaged H2 terms plus every
                      H-infinity objective's scale * level^2
``verification``      {status, passed, checks: [{name, status, passed, detail, evidence}]}
``timing_s``          synthesis, solve, assemble, verify, analysis, total (s)
``extensions``        per plant source, e.g. ``benchmark``: the time-domain scores {cases, worst, example,
                      stable_dsa, stable_vcm_only, analysis}

Values are strict JSON: no NaN or infinity (null instead).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from .errors import ValidationError
from .io.jsonutil import json_safe

FORMAT = "frdsynth.design/1"
METRICS_FILE = "metrics.json"
DATA_FILE = "frd.npz"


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

    def as_dict(self) -> dict:
        return json_safe({
            "format": FORMAT, "status": self.status, "source": self.source, "settings": self.settings,
            "spec": self.spec, "hinf_bounds": self.hinf_bounds, "poles_at_one": self.poles_at_one,
            "plants": self.plants, "iterations": self.iterations, "objective_history": self.objective_history,
            "verification": self.verification, "timing_s": self.timing_s, "extensions": self.extensions,
        })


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
