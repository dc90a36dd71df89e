"""The specification file (TOML).

```toml
[design]                  # all optional
order = 12                # p
iterations = 3            # H2 steps after K_0
rel_tol = 1e-3            # stop when a step lowers the objective by less than this fraction (0: never)
poles_at_one = 2          # known plant poles at z = 1 (rigid body)
integrator = false        # fixed (1 - z^-1) in Y
margin = 1e-3             # relative strictness margin
uncertainty_sigma = 2     # with data carrying a std: bounds hold within this many std (0: ignore the std)
phase_resolution = true   # measured data: low loop gain where the data's phase turns > 30 deg between points
design_points = 300       # design on this many of the data's frequencies (uniformly picked); verify on all
solver = "clarabel"       # or "ipm"

[[hinf]]                  # ||W M||_inf < 1 for every plant
map = "S"                 # S, T, U (needs channel), Y (needs channel)
actuators = ["vcm"]       # optional: only these act (the others failed)
bound_db = 6              # |M| <= 6 dB everywhere; or a list of [freq_hz, dB] breakpoints,
                          # linear in log-frequency: bound_db = [[100, -20], [1000, 6]]
# weight_db = ...         # the same for |W| instead of the bound
# weight_tf = { num = [1, 0], den = [1, 6283] }   # continuous W(s); add Ts = ... for W(z)

[spectra.d_in]            # disturbance spectra (design units), by name
flat = 0.5                # white: |D| = 0.5;  or tf = { num = [...], den = [...] } (continuous, |D(jw)|)

[[objective]]             # minimise the plant average of the sum of scale * ||M D||_2^2 ...
map = "S"
spectrum = "d_in"
scale = 1.0

[[objective]]             # ... plus scale * ||W M||_inf^2, the largest level over the plants
norm = "inf"              # (default "2": an H2 term as above)
map = "U"
channel = "vcm"
bound_db = 20             # optional, as in [[hinf]]: W = 1/bound; default W = 1
scale = 1.0

[[h2]]                    # sum of terms <= bound (variance), plant average or each plant
three_sigma_max = 50      # or: bound = 277.8
mode = "average"
terms = [{ map = "Y", channel = "pzt", spectrum = "d_in" }]
```

Every unknown key, unknown map, channel or spectrum is a one-line ``ValidationError`` naming the file and
the table.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ValidationError
from .files import read_text
from .jsonutil import as_float
from ..frd import Spectrum
from ..spec import H2Constraint, H2Term, HinfConstraint, HinfObjective, Spec, Weight

_DESIGN_KEYS = {"order", "iterations", "poles_at_one", "integrator", "margin", "design_points", "solver", "dc_floor",
                "uncertainty_sigma", "phase_resolution", "rel_tol"}
_WEIGHT_KEYS = ("bound_db", "weight_db", "weight_tf")
_HINF_KEYS = {"map", "channel", "actuators", "plants", "name", *_WEIGHT_KEYS}
_HINF_OBJECTIVE_KEYS = _HINF_KEYS | {"norm", "scale"}
_TERM_KEYS = {"map", "channel", "actuators", "spectrum", "scale"}
_H2_KEYS = {"terms", "bound", "three_sigma_max", "mode", "name"}
_SPECTRUM_KEYS = {"flat", "tf"}
# the largest |dB| of a bound or weight: 10^(dB/20) must stay a floating-point number well within range
_MAX_DB = 6000.0


@dataclass(frozen=True)
class SpecFile:
    """A parsed specification file: the spec (without spectra resolved) and the design options."""

    spec: Spec
    options: dict = field(default_factory=dict)
    spectra_defs: dict = field(default_factory=dict)

    def spectra(self, omega: np.ndarray, n_plants: int) -> dict[str, Spectrum]:
        """The file's spectra evaluated on ``omega`` (rad/s)."""
        out = {}
        for name, d in self.spectra_defs.items():
            if "flat" in d:
                mag = np.full((1, omega.size), float(d["flat"]))
            else:
                num, den = d["tf"]
                mag = np.abs(np.polyval(num, 1j * omega) / np.polyval(den, 1j * omega))[None, :]
            out[name] = Spectrum(omega, mag, name)
        return out


def _err(src: str, where: str, msg: str) -> ValidationError:
    return ValidationError(f"{src}: {where}: {msg}")


def _check_keys(d: dict, allowed: set, src: str, where: str) -> None:
    if not isinstance(d, dict):
        raise _err(src, where, "expected a table")
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise _err(src, where, f"unknown key {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})")


def _list(data: dict, key: str, src: str) -> list:
    """An array of tables (``[[hinf]]``, ...); absent: empty."""
    v = data.get(key, [])
    if not isinstance(v, list):
        raise _err(src, "top level", f"{key!r} must be an array of tables ([[{key}]])")
    return v


def _text(d: dict, key: str, src, where, *, required: bool = False) -> str | None:
    """The string value of ``key`` in ``d`` (None when absent and not ``required``)."""
    if key not in d:
        if required:
            raise _err(src, where, f"missing key {key!r}")
        return None
    v = d[key]
    if not isinstance(v, str):
        raise _err(src, where, f"{key!r} must be a string (got {type(v).__name__})")
    return v


def _number(v, src, where, key, *, positive=False):
    x = as_float(v)
    if not math.isfinite(x) or (positive and x <= 0):
        raise _err(src, where, f"{key!r} must be a {'positive ' if positive else ''}number")
    return x


def _db_weight(v, src, where, key, *, inverse: bool) -> Weight:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        db = _number(v, src, where, key)
        _check_db(np.array([db]), src, where, key)
        return Weight.constant(10 ** ((-db if inverse else db) / 20))
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an integer beyond any float
        raise _err(src, where, f"{key!r} must be a number or a list of [freq_hz, dB] pairs") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise _err(src, where, f"{key!r} must be a number or a list of [freq_hz, dB] pairs")
    _check_db(arr[:, 1], src, where, key)
    try:
        return Weight.piecewise_db(arr[:, 0], arr[:, 1], inverse=inverse)
    except ValidationError as exc:
        raise _err(src, where, str(exc)) from None


def _check_db(db: np.ndarray, src, where, key) -> None:
    if np.any(np.abs(db) > _MAX_DB):  # NaN passes here: the weight refuses it
        raise _err(src, where, f"{key!r}: a level of {float(np.max(np.abs(db))):g} dB is beyond ±{_MAX_DB:g} dB")


def _tf(v, src, where, key):
    if not isinstance(v, dict) or "num" not in v or "den" not in v:
        raise _err(src, where, f"{key!r} must be a table with 'num' and 'den'")
    try:
        num = np.asarray(v["num"], dtype=float)
        den = np.asarray(v["den"], dtype=float)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an integer beyond any float
        raise _err(src, where, f"{key!r}: 'num' and 'den' must be lists of numbers") from None
    if num.ndim != 1 or den.ndim != 1 or not np.any(den):
        raise _err(src, where, f"{key!r}: 'num' and 'den' must be lists of numbers, den not all zero")
    unknown = sorted(set(v) - {"num", "den", "Ts"})
    if unknown:
        raise _err(src, where, f"{key!r}: unknown key {unknown[0]!r} (allowed: Ts, den, num)")
    Ts = v.get("Ts")
    return num, den, None if Ts is None else _number(Ts, src, where, f"{key}.Ts", positive=True)


def _str_list(v, src, where, key):
    if v is None:
        return None
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise _err(src, where, f"{key!r} must be a list of channel names")
    return tuple(v)


def _term(d, src, where, *, keys=_TERM_KEYS) -> H2Term:
    _check_keys(d, keys, src, where)
    if "map" not in d or "spectrum" not in d:
        raise _err(src, where, "a term needs 'map' and 'spectrum'")
    fields = {"map": _text(d, "map", src, where), "spectrum": _text(d, "spectrum", src, where),
              "channel": _text(d, "channel", src, where),
              "actuators": _str_list(d.get("actuators"), src, where, "actuators"),
              "scale": _number(d.get("scale", 1.0), src, where, "scale", positive=True)}
    try:
        return H2Term(**fields)
    except ValidationError as exc:
        raise _err(src, where, str(exc)) from None


def _weight(d: dict, src, where, *, required: bool) -> Weight:
    """The weight of an H-infinity entry: one of ``bound_db``, ``weight_db``, ``weight_tf`` (or, when not
    ``required``, none: W = 1)."""
    given = [k for k in _WEIGHT_KEYS if k in d]
    if len(given) > 1 or (required and not given):
        raise _err(src, where, f"give {'exactly' if required else 'at most'} one of 'bound_db', 'weight_db', "
                   "'weight_tf'")
    if not given:
        return Weight.constant(1.0)
    k = given[0]
    if k != "weight_tf":
        return _db_weight(d[k], src, where, k, inverse=(k == "bound_db"))
    num, den, Ts = _tf(d[k], src, where, k)
    try:
        return Weight.tf(num, den, Ts=Ts)
    except ValidationError as exc:
        raise _err(src, where, str(exc)) from None


def _group_fields(d: dict, src, where, *, weight_required: bool) -> dict:
    """The fields an H-infinity constraint and objective share, checked one by one (each error names the
    key); the closed-loop map and its channel are checked by the dataclass."""
    plants = d.get("plants")
    if plants is not None and (not isinstance(plants, list) or
                               not all(isinstance(p, int) and not isinstance(p, bool) and p >= 1 for p in plants)):
        raise _err(src, where, "'plants' must be a list of plant numbers (1-based)")
    return {"map": _text(d, "map", src, where, required=True),
            "weight": _weight(d, src, where, required=weight_required),
            "channel": _text(d, "channel", src, where),
            "actuators": _str_list(d.get("actuators"), src, where, "actuators"),
            "plants": None if plants is None else tuple(p - 1 for p in plants),
            "name": _text(d, "name", src, where) or ""}


def _norm(d, src, where) -> str:
    """An ``[[objective]]`` entry's norm: "2" (an H2 term, the default) or "inf" (an H-infinity objective)."""
    if not isinstance(d, dict):
        raise _err(src, where, "expected a table")
    v = d.get("norm", "2")
    if isinstance(v, str) and v in ("2", "inf"):
        return v
    if isinstance(v, (int, float)) and not isinstance(v, bool) and v in (2, math.inf):
        return "2" if v == 2 else "inf"
    raise _err(src, where, f"'norm' must be \"2\" (an H2 term, the default) or \"inf\" (an H-infinity objective), "
               f"got {v!r}")


def _hinf_objective(d: dict, src, where) -> HinfObjective:
    _check_keys(d, _HINF_OBJECTIVE_KEYS, src, where)
    fields = _group_fields(d, src, where, weight_required=False)
    scale = _number(d.get("scale", 1.0), src, where, "scale", positive=True)
    try:
        return HinfObjective(**fields, scale=scale)
    except ValidationError as exc:
        raise _err(src, where, str(exc)) from None


def parse_spec(data: dict, *, src: str = "spec") -> SpecFile:
    """Build a :class:`SpecFile` from the TOML's dictionary."""
    _check_keys(data, {"design", "hinf", "objective", "h2", "spectra"}, src, "top level")
    design = data.get("design", {})
    _check_keys(design, _DESIGN_KEYS, src, "[design]")
    hinf = _parse_hinf(data, src)
    objective, hinf_objective = _parse_objectives(data, src)
    h2 = _parse_h2(data, src)
    spectra_defs = _parse_spectra(data, src)
    opts, kw = _parse_design(design, src)
    try:
        spec = Spec(tuple(hinf), tuple(objective), tuple(h2), poles_at_one=opts.get("poles_at_one", 0),
                    name=Path(src).stem, hinf_objective=tuple(hinf_objective), **kw)
    except ValidationError as exc:
        raise _err(src, "specification", str(exc)) from None
    return SpecFile(spec, opts, spectra_defs)


def _parse_hinf(data: dict, src: str) -> list[HinfConstraint]:
    hinf = []
    for i, d in enumerate(_list(data, "hinf", src)):
        where = f"[[hinf]] #{i + 1}"
        _check_keys(d, _HINF_KEYS, src, where)
        fields = _group_fields(d, src, where, weight_required=True)
        try:
            hinf.append(HinfConstraint(**fields))
        except ValidationError as exc:
            raise _err(src, where, str(exc)) from None
    return hinf


def _parse_objectives(data: dict, src: str) -> tuple[list, list]:
    """The ``[[objective]]`` entries: H2 terms and (``norm = "inf"``) H-infinity objectives."""
    objective, hinf_objective = [], []
    for i, d in enumerate(_list(data, "objective", src)):
        where = f"[[objective]] #{i + 1}"
        if _norm(d, src, where) == "inf":
            hinf_objective.append(_hinf_objective(d, src, where))
            continue
        stray = sorted(set(d) & (_HINF_OBJECTIVE_KEYS - _TERM_KEYS - {"norm"}))
        if stray:
            raise _err(src, where, f"{stray[0]!r} belongs to an H-infinity objective (norm = \"inf\"); an H2 term "
                       f"(norm = \"2\", the default) takes {', '.join(sorted(_TERM_KEYS))}")
        objective.append(_term(d, src, where, keys=_TERM_KEYS | {"norm"}))
    return objective, hinf_objective


def _parse_h2(data: dict, src: str) -> list[H2Constraint]:
    h2 = []
    for i, d in enumerate(_list(data, "h2", src)):
        where = f"[[h2]] #{i + 1}"
        _check_keys(d, _H2_KEYS, src, where)
        if ("bound" in d) == ("three_sigma_max" in d):
            raise _err(src, where, "give exactly one of 'bound' (a variance) and 'three_sigma_max'")
        if "bound" in d:
            bound = _number(d["bound"], src, where, "bound", positive=True)
        else:
            sigma = _number(d["three_sigma_max"], src, where, "three_sigma_max", positive=True) / 3
            bound = sigma * sigma  # inf, not OverflowError, when it overflows: refused below
            if not np.isfinite(bound):
                raise _err(src, where, f"'three_sigma_max' {3 * sigma:g} squared is beyond any floating-point number")
        terms = d.get("terms")
        if not isinstance(terms, list) or not terms:
            raise _err(src, where, "'terms' must be a non-empty list of tables")
        try:
            h2.append(H2Constraint(tuple(_term(t, src, f"{where} term {j + 1}") for j, t in enumerate(terms)),
                                   bound, mode=_text(d, "mode", src, where) or "average",
                                   name=_text(d, "name", src, where) or ""))
        except ValidationError as exc:
            if str(exc).startswith(src):
                raise
            raise _err(src, where, str(exc)) from None
    return h2


def _parse_spectra(data: dict, src: str) -> dict:
    spectra_defs = {}
    spectra = data.get("spectra", {})
    if not isinstance(spectra, dict):
        raise _err(src, "top level", "'spectra' must be a table of spectra ([spectra.NAME])")
    for name, d in spectra.items():
        where = f"[spectra.{name}]"
        _check_keys(d, _SPECTRUM_KEYS, src, where)
        if len(d) != 1:
            raise _err(src, where, "give exactly one of 'flat' and 'tf'")
        if "flat" in d:
            spectra_defs[name] = {"flat": _number(d["flat"], src, where, "flat", positive=True)}
        else:
            num, den, _ = _tf(d["tf"], src, where, "tf")
            spectra_defs[name] = {"tf": (num, den)}
    return spectra_defs


def _parse_design(design: dict, src: str) -> tuple[dict, dict]:
    """The ``[design]`` table: the design options (order, iterations, ...) and the :class:`Spec`'s own
    keywords (margin, dc_floor, uncertainty_sigma)."""
    opts = {}
    for key, kind in (("order", int), ("iterations", int), ("poles_at_one", int), ("design_points", int)):
        if key in design:
            v = design[key]
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if key in ("poles_at_one", "iterations") else 1):
                raise _err(src, "[design]", f"{key!r} must be a {'non-negative' if key in ('poles_at_one', 'iterations') else 'positive'} integer")
            opts[key] = v
    for key in ("integrator", "phase_resolution"):
        if key in design:
            if not isinstance(design[key], bool):
                raise _err(src, "[design]", f"{key!r} must be true or false")
            opts[key] = design[key]
    if "solver" in design:
        opts["solver"] = _text(design, "solver", src, "[design]")
    if "rel_tol" in design:
        opts["rel_tol"] = _number(design["rel_tol"], src, "[design]", "rel_tol")
        if opts["rel_tol"] < 0:
            raise _err(src, "[design]", "'rel_tol' must be a non-negative number (0: every step is taken)")
    kw = {}
    if "margin" in design:
        kw["margin"] = _number(design["margin"], src, "[design]", "margin")
    if "dc_floor" in design:
        kw["dc_floor"] = _number(design["dc_floor"], src, "[design]", "dc_floor", positive=True)
    if "uncertainty_sigma" in design:
        v = _number(design["uncertainty_sigma"], src, "[design]", "uncertainty_sigma")
        if v < 0:
            raise _err(src, "[design]", "'uncertainty_sigma' must be a non-negative number (0 ignores the data's std)")
        kw["uncertainty_sigma"] = v
    return opts, kw


def load_spec(path) -> SpecFile:
    p = Path(path)
    text = read_text(p, "specification file")
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise ValidationError(f"{p}: not a specification: nested too deeply to read") from None
    except ValueError as exc:  # TOMLDecodeError, or an integer of more digits than Python converts
        raise ValidationError(f"{p}: not valid TOML ({' '.join(str(exc).split())})") from None
    return parse_spec(data, src=str(p))
