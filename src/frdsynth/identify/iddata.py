"""MATLAB ``iddata`` objects exported as structs (``s = get(data); save f.mat s``, or an old release's
``save``): the fields ``OutputData``, ``InputData``, ``Ts``, ``Period``, ``InputName``, ``OutputName``,
``ExperimentName``, ``Tstart``, ``Notes`` (others, such as ``TimeUnit``, ``Domain``, ``y``, ``u``, may be
there too). A multi-experiment object holds cell arrays (one cell per experiment) in ``OutputData`` and
``InputData`` (and in ``Ts``, ``Period``, ``Tstart``): each experiment becomes a :class:`Record`.

Per experiment: ``OutputData`` is N x ny, ``InputData`` N x nu; ``Ts`` in the object's ``TimeUnit``
(seconds when absent); ``Period`` one value per input, in samples, ``Inf`` for a non-periodic input. The
inputs are every column of ``InputData`` unless ``--input`` names some (by ``InputName``); a column named
by ``--reference`` is the reference excitation of a closed loop; an object with several outputs needs
``--output``. Tstart and Notes are not used.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ValidationError
from ..io.files import check_sampling_time
from ..io.matlab import MatStruct
from .record import Record, SignalNames, signal_vector

__all__ = ["IDDATA_FIELDS", "is_iddata", "iddata_records"]

IDDATA_FIELDS = ("OutputData", "InputData", "Ts", "Period", "InputName", "OutputName", "ExperimentName", "Tstart",
                 "Notes")
_TIME_UNITS = {"seconds": 1.0, "milliseconds": 1e-3, "microseconds": 1e-6, "nanoseconds": 1e-9, "minutes": 60.0,
               "hours": 3600.0, "days": 86400.0}


def is_iddata(s: MatStruct) -> bool:
    """Whether a struct is an iddata export (it has both data fields)."""
    return "OutputData" in s.fields and "InputData" in s.fields


def _strings(value) -> list[str] | None:
    """The strings of a cell array of char or a char matrix (None when absent or empty)."""
    if value is None:
        return None
    arr = np.asarray(value)
    if arr.dtype == object:
        out = []
        for item in arr.reshape(-1, order="F"):
            s = _strings(item)
            out.append("".join(s) if s else "")
        return out or None
    if arr.dtype.kind in "US":
        return [str(v) for v in arr.reshape(-1)] or None
    return None


def _per_experiment(value, count: int, src: str, name: str) -> list:
    """A field that is a cell array with one value per experiment, or one value for all of them."""
    if isinstance(value, np.ndarray) and value.dtype == object:
        items = list(value.reshape(-1, order="F"))
        if len(items) != count:
            raise ValidationError(f"{src}: field {name!r} holds {len(items)} cells for {count} experiments")
        return items
    return [value] * count


def _matrix(value, src: str, name: str, width: int | None) -> np.ndarray:
    """One experiment's N x channels data as floats; a row vector of one channel is taken as a column."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf" or arr.ndim != 2:
        if arr.dtype.kind in "biuf" and arr.ndim == 1:
            arr = arr[:, None]
        else:
            return signal_vector(value, src, name, "field")[:, None]  # its message for text, cells, 3-D
    if width is not None and arr.shape[1] != width and arr.shape[0] == width:
        arr = arr.T
    if arr.size == 0:
        raise ValidationError(f"{src}: field {name!r} is empty")
    data = arr.astype(float)
    bad = ~np.isfinite(data)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise ValidationError(f"{src}: field {name!r} contains NaN or inf (sample {k + 1}, channel {j + 1})")
    return data


def _period(values, src: str, name: str) -> np.ndarray:
    """``Period``: one value per input (or one for all), in samples, Inf for non-periodic."""
    arr = np.asarray(values)
    if arr.size == 0:
        return np.array([])
    if arr.dtype.kind not in "biuf":
        raise ValidationError(f"{src}: field {name!r} must be numbers of samples or Inf")
    p = arr.astype(float).reshape(-1)
    finite = p[np.isfinite(p)]
    if np.any(np.isnan(p)) or np.any(p == -math.inf) or np.any((finite < 2) | (finite % 1 != 0)):
        raise ValidationError(f"{src}: field {name!r} must be whole numbers of samples >= 2 or Inf "
                              f"(got {', '.join(f'{v:g}' for v in p)})")
    return p


def _common_period(periods: np.ndarray, columns: list[int]) -> float | None:
    """The one period of the given input columns: the common value, inf when none is periodic, None
    when unknown or when they differ."""
    if periods.size == 0:
        return None
    values = {float(periods[j if periods.size > 1 else 0]) for j in columns}
    return values.pop() if len(values) == 1 else None


def _names_of(value, count: int, default: str, src: str, name: str) -> list[str]:
    got = _strings(value)
    if got is None or all(not g for g in got):
        return [f"{default}{j + 1}" for j in range(count)]
    if len(got) != count:
        raise ValidationError(f"{src}: field {name!r} names {len(got)} channels, the data have {count}")
    if len(set(got)) != len(got):
        raise ValidationError(f"{src}: field {name!r} repeats a name ({', '.join(got)})")
    return got


def iddata_records(s: MatStruct, *, src: str, stem: str, prefix: str | None, names: SignalNames,
                   Ts: float | None) -> list[Record]:
    """The experiments of an iddata struct as records.

    Parameters
    ----------
    s : MatStruct
        The struct (fields as in the module docstring).
    src : str
        The file and variable, for messages.
    stem : str
        The file's stem: the plant name of a single experiment.
    prefix : str, optional
        Put before the plant names (the variable's name when the file holds several iddata structs).
    names : SignalNames
        ``inputs`` (by InputName) to consider, ``output`` (by OutputName), ``reference`` (an input column).
    Ts : float, optional
        --ts: checked against the struct's own.
    """
    f = s.fields
    domain = _strings(f.get("Domain"))
    if domain and domain[0].lower() != "time":
        raise ValidationError(f"{src}: a {domain[0]}-domain iddata; frdsynth identify reads time-domain records")
    outs, ins = _cells(f["OutputData"]), _cells(f["InputData"])
    if len(outs) != len(ins):
        raise ValidationError(f"{src}: {len(outs)} experiments in 'OutputData' but {len(ins)} in 'InputData'")
    count = len(outs)
    if "Ts" not in f:
        raise ValidationError(f"{src}: the iddata struct has no field 'Ts'")
    unit_name = (_strings(f.get("TimeUnit")) or ["seconds"])[0]
    if unit_name not in _TIME_UNITS:
        raise ValidationError(f"{src}: field 'TimeUnit' is {unit_name!r}; expected one of {', '.join(_TIME_UNITS)}")
    unit = _TIME_UNITS[unit_name]
    Ts_all = [check_sampling_time(v, src, "field 'Ts'") * unit for v in _per_experiment(f["Ts"], count, src, "Ts")]
    periods = [_period(v, src, "Period") for v in _per_experiment(f.get("Period", np.array([])), count, src, "Period")]
    exp_names = _strings(f.get("ExperimentName")) or []
    named = len(exp_names) == count and len(set(exp_names)) == count and all(exp_names)
    labels = exp_names if named else [f"{k + 1}" for k in range(count)]
    out: list[Record] = []
    for k in range(count):
        where = src if count == 1 else f"{src}, experiment {labels[k]!r}"
        y_all = _matrix(outs[k], where, "OutputData" if count == 1 else f"OutputData{{{k + 1}}}", None)
        u_all = _matrix(ins[k], where, "InputData" if count == 1 else f"InputData{{{k + 1}}}", None)
        out_names = _names_of(f.get("OutputName"), y_all.shape[1], "y", where, "OutputName")
        in_names = _names_of(f.get("InputName"), u_all.shape[1], "u", where, "InputName")
        if y_all.shape[0] != u_all.shape[0]:
            raise ValidationError(f"{where}: OutputData has {y_all.shape[0]} samples and InputData {u_all.shape[0]}")
        output, wanted, ref_col = _columns(in_names, out_names, names, where)
        cols = [in_names.index(n) for n in wanted]
        period = _common_period(periods[k], [ref_col] if ref_col is not None else cols)
        if count == 1:
            plant = prefix or stem
        elif named:
            plant = f"{prefix}_{labels[k]}" if prefix else labels[k]
        else:
            plant = f"{prefix or stem}_{k + 1}"
        if Ts is not None and not math.isclose(Ts_all[k], check_sampling_time(Ts, "--ts", "the sampling time"),
                                               rel_tol=1e-9):
            raise ValidationError(f"{where}: field 'Ts' is {Ts_all[k]:g} s but --ts {Ts:g} was given")
        out.append(Record(where, plant, Ts_all[k], u_all[:, cols], tuple(wanted), y_all[:, out_names.index(output)],
                          output, None if ref_col is None else u_all[:, ref_col], names.reference, period,
                          origin=prefix or stem))
    return out


def _columns(in_names: list[str], out_names: list[str], names: SignalNames, where: str):
    """(the output's name, the input columns' names, the reference's column or None) asked for by
    ``names`` among an experiment's InputName and OutputName."""
    if names.output is None and len(out_names) > 1:
        raise ValidationError(f"{where}: {len(out_names)} outputs ({', '.join(out_names)}): choose one with --output")
    output = names.output or out_names[0]
    if output not in out_names:
        raise ValidationError(f"{where}: no output {output!r} (OutputName: {', '.join(out_names)})")
    wanted = list(names.inputs or [n for n in in_names if n != names.reference])
    for n in wanted + ([names.reference] if names.reference else []):
        if n not in in_names:
            raise ValidationError(f"{where}: no input {n!r} (InputName: {', '.join(in_names)})")
    if names.reference in wanted:
        raise ValidationError(f"{where}: {names.reference!r} is named both as an input and as the reference")
    return output, wanted, in_names.index(names.reference) if names.reference else None


def _cells(value) -> list:
    """The experiments of a data field: the cells of a cell array, or the one matrix."""
    if isinstance(value, np.ndarray) and value.dtype == object:
        return list(value.reshape(-1, order="F"))
    return [value]
