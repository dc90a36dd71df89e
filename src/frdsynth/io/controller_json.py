"""The controller file: JSON ``frdsynth.controller/1``.

Two forms, both in powers of z^-1 for polynomials:

* common denominator: ``{"format": "frdsynth.controller/1", "Ts": ..., "den": [1, y_1, ..., y_p],
  "num": [[x_10, ..., x_1p], [x_20, ..., x_2p]], "channels": ["vcm", "pzt"]}`` (``channels`` optional);
* state space per path: ``{"format": ..., "Ts": ..., "vcm": {"A", "B", "C", "D"}, "pzt": {...}}``.

Either form may carry an ``"rro_learning": {"period", "harmonics", "gain_re", "gain_im"}`` block: the
periodic-disturbance learning table run in front of the controller (:mod:`frdsynth.periodic.law`).

Files are written atomically (temporary file + rename).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..controller import FORMAT, Controller
from ..periodic.law import LearningLaw
from ..errors import ValidationError
from .files import atomic_write_text, read_text
from .jsonutil import as_float

DEFAULT_CHANNELS = ("vcm", "pzt")


def controller_to_dict(ctrl: Controller) -> dict:
    """The JSON-ready dictionary of ``ctrl`` (common-denominator form when it has one), with its
    ``rro_learning`` block when it has a learning law."""
    out = _paths_to_dict(ctrl)
    if ctrl.rro_learning is not None:
        out["rro_learning"] = ctrl.rro_learning.to_dict()
    return out


def _paths_to_dict(ctrl: Controller) -> dict:
    if ctrl.den is not None and ctrl.num is not None:
        return {
            "format": FORMAT,
            "Ts": ctrl.Ts,
            "den": [float(v) for v in ctrl.den],
            "num": [[float(v) for v in row] for row in ctrl.num],
            "channels": list(ctrl.channel_names),
        }
    out: dict = {"format": FORMAT, "Ts": ctrl.Ts}
    for name, p in zip(ctrl.channel_names, ctrl.paths):
        out[name] = {k: np.asarray(getattr(p, k)).tolist() for k in ("A", "B", "C", "D")}
    return out


def _field(d: dict, key: str, src: str):
    if key not in d:
        raise ValidationError(f"{src}: missing field {key!r}")
    return d[key]


def _channel_names(value, rows: int, src: str) -> list[str]:
    """The field ``channels``: one distinct, non-empty name per row of ``num``."""
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise ValidationError(f"{src}: field 'channels' must be a list of channel names")
    if len(value) != rows:
        raise ValidationError(f"{src}: field 'channels' names {len(value)} channel(s) for {rows} row(s) of 'num'")
    if len(set(value)) != len(value):
        raise ValidationError(f"{src}: field 'channels' names a channel twice: {', '.join(value)}")
    return value


def controller_from_dict(d, *, src: str = "controller") -> Controller:
    """Parse the dictionary form; every malformation is a one-line ``ValidationError`` naming the field."""
    if not isinstance(d, dict):
        raise ValidationError(f"{src}: expected a JSON object")
    ctrl = _paths_from_dict(d, src)
    if "rro_learning" in d:
        ctrl = replace(ctrl, rro_learning=LearningLaw.from_dict(d["rro_learning"], src=src))
    return ctrl


def _paths_from_dict(d: dict, src: str) -> Controller:
    fmt = d.get("format")
    if fmt != FORMAT:
        raise ValidationError(f"{src}: field 'format' must be {FORMAT!r} (got {fmt!r})")
    Ts = as_float(_field(d, "Ts", src))
    if not (math.isfinite(Ts) and Ts > 0):
        raise ValidationError(f"{src}: field 'Ts' must be a positive number of seconds")
    if "den" in d or "num" in d:
        den = _field(d, "den", src)
        num = _field(d, "num", src)
        try:
            den_a = np.asarray(den, dtype=float)
            num_a = np.asarray(num, dtype=float)
        except (TypeError, ValueError, OverflowError):  # OverflowError: an integer beyond any float
            raise ValidationError(f"{src}: fields 'den' and 'num' must be numeric lists") from None
        if den_a.ndim != 1 or den_a.size == 0:
            raise ValidationError(f"{src}: field 'den' must be a non-empty list of numbers")
        if num_a.ndim != 2:
            raise ValidationError(f"{src}: field 'num' must be a list of coefficient lists, one per channel")
        if not (np.all(np.isfinite(den_a)) and np.all(np.isfinite(num_a))):
            raise ValidationError(f"{src}: 'den' or 'num' contains NaN or inf")
        if den_a[0] == 0:
            raise ValidationError(f"{src}: field 'den' must start with a non-zero coefficient (z^0)")
        rows = num_a.shape[0]
        if d.get("channels") is None:
            channels = list(DEFAULT_CHANNELS[:rows]) if rows <= len(DEFAULT_CHANNELS) else []
            channels = channels or [f"u{j + 1}" for j in range(rows)]
        else:
            channels = _channel_names(d["channels"], rows, src)
        try:
            return Controller.from_polynomials(den_a, num_a, float(Ts), tuple(channels))
        except ValidationError as exc:
            raise ValidationError(f"{src}: {exc}") from None
    names = [k for k in d if isinstance(d[k], dict) and k != "rro_learning"]
    if not names:
        raise ValidationError(f"{src}: needs either 'den' and 'num' or per-channel state space ('vcm', 'pzt')")
    systems = []
    for name in names:
        blk = d[name]
        mats = []
        for key in ("A", "B", "C", "D"):
            if key not in blk:
                raise ValidationError(f"{src}: missing field '{name}.{key}'")
            try:
                mats.append(np.asarray(blk[key], dtype=float))
            except (TypeError, ValueError, OverflowError):  # OverflowError: an integer beyond any float
                raise ValidationError(f"{src}: field '{name}.{key}' must be a numeric matrix") from None
        A, B, C, D = mats
        nx = 0 if A.size == 0 else np.atleast_2d(A).shape[0]
        if A.size and np.atleast_2d(A).shape != (nx, nx):
            raise ValidationError(f"{src}: field '{name}.A' must be square")
        if B.size != nx or C.size != nx or D.size != 1:
            raise ValidationError(
                f"{src}: '{name}' must be SISO: B ({nx}x1), C (1x{nx}), D (1x1); got sizes {B.size}, {C.size}, {D.size}"
            )
        systems.append((A, B, C, D))
    try:
        return Controller.from_ss(systems, float(Ts), tuple(names))
    except ValidationError as exc:
        raise ValidationError(f"{src}: {exc}") from None


def load_controller(path) -> Controller:
    """Read a controller file; a missing or malformed file is a one-line ``ValidationError``."""
    p = Path(path)
    return controller_from_dict(load_json(p, "controller file"), src=str(p))


def load_json(path, what: str):
    """The JSON value of the file ``path`` (``what`` it should be, for messages): a missing, malformed or
    ambiguous file (a key twice in one object, which JSON readers resolve differently) is a one-line
    ``ValidationError``."""
    p = Path(path)
    text = read_text(p, what)
    try:
        return json.loads(text, object_pairs_hook=lambda pairs: _unique_keys(pairs, p))
    except ValidationError:
        raise
    except json.JSONDecodeError as exc:
        raise ValidationError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:
        raise ValidationError(f"{p}: not a {what}: nested too deeply to read") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise ValidationError(f"{p}: not valid JSON ({' '.join(str(exc).split())})") from None


def _unique_keys(pairs: list, path: Path) -> dict:
    out = {}
    for key, value in pairs:
        if key in out:
            raise ValidationError(f"{path}: key {key!r} appears twice in one object")
        out[key] = value
    return out


def save_controller(ctrl: Controller, path) -> None:
    atomic_write_text(path, json.dumps(controller_to_dict(ctrl), indent=2) + "\n")
