"""Time-domain records of identification experiments, read once and validated into :class:`Record`.

One file holds one experiment (one plant, unit or operating point, named after the file's stem), or,
as a MATLAB ``iddata`` export, several (:mod:`.iddata`). Formats:

CSV (``.csv``, ``.txt``)
    A header naming the columns (``t,u,y,r`` ...); ``#`` starts a comment line. A time column ``t`` or
    ``time`` (s, uniformly spaced) gives the sampling time; without one, ``Ts`` must be given.
``.npz``
    Vectors named ``u``, ``y`` (and ``r``) and a scalar ``Ts`` (s).
MATLAB ``.mat`` (v5 and v7.3)
    The same variables as a MATLAB user saves them (``save f.mat u y Ts``), or an ``iddata`` struct.

The signal names are options (``inputs``, ``output``, ``reference``); every malformation is a one-line
:class:`~frdsynth.errors.ValidationError` naming the file and the variable (or line and column).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import ValidationError
from ..io.csv_table import read_csv_table
from ..io.files import check_sampling_time, load_npz, refuse_repeated_files
from ..io.matlab import MatStruct, load_mat
from .iddata import iddata_records, is_iddata
from .record import DEFAULT_INPUT, DEFAULT_OUTPUT, DEFAULT_REFERENCE, Record, SignalNames, signal_vector

__all__ = ["read_records"]

_TIME_COLUMNS = ("t", "time")
_TIME_STEP_RTOL = 0.01  # a time column's steps may differ from their mean by 1 % (printing rounds them)


def _file_Ts(value, src: str, Ts: float | None) -> float:
    """The sampling time: the file's (``value``, None when it has none) checked against ``Ts`` (--ts)."""
    given = None if Ts is None else check_sampling_time(Ts, "--ts", "the sampling time")
    if value is None:
        if given is None:
            raise ValidationError(f"{src}: holds no sampling time (a scalar 'Ts' in s); give --ts")
        return given
    own = check_sampling_time(value, src, "variable 'Ts'")
    if given is not None and not math.isclose(own, given, rel_tol=1e-9):
        raise ValidationError(f"{src}: variable 'Ts' is {own:g} s but --ts {given:g} was given")
    return own


def _named_record(get, names_found, src: str, stem: str, sampling_time, names: SignalNames) -> Record:
    """A record from a file of named vectors: ``get(name)`` returns a vector, ``names_found`` lists the
    names the file holds, ``sampling_time()`` the sampling time in s (asked once the signals are there)."""
    wanted = names.inputs or (DEFAULT_INPUT,)
    output = names.output or DEFAULT_OUTPUT
    have = [n for n in wanted if n in names_found]
    if not have:
        listing = ", ".join(sorted(names_found)) or "nothing"
        raise ValidationError(f"{src}: no input {' or '.join(repr(n) for n in wanted)} (the file holds {listing}; "
                              "--input names the input)")
    if output not in names_found:
        raise ValidationError(f"{src}: no output {output!r} (the file holds {', '.join(sorted(names_found))}; "
                              "--output names the output)")
    if names.reference is not None and names.reference not in names_found:
        raise ValidationError(f"{src}: no reference {names.reference!r} (the file holds "
                              f"{', '.join(sorted(names_found))})")
    Ts = sampling_time()
    inputs = [get(n) for n in have]
    y = get(output)
    r = get(names.reference) if names.reference else None
    unused = DEFAULT_REFERENCE if (names.reference is None and DEFAULT_REFERENCE in names_found
                                   and DEFAULT_REFERENCE not in have) else None
    for n, x in zip(have, inputs):
        if x.size != y.size:
            raise ValidationError(f"{src}: {n!r} has {x.size} samples and {output!r} {y.size}; every signal needs "
                                  "one value per sample")
    if r is not None and r.size != y.size:
        raise ValidationError(f"{src}: {names.reference!r} has {r.size} samples and {output!r} {y.size}; every "
                              "signal needs one value per sample")
    return Record(src, stem, Ts, np.column_stack(inputs), tuple(have), y, output, r, names.reference,
                  unused_reference=unused)


def _csv_record(path, names: SignalNames, Ts: float | None) -> Record:
    table = read_csv_table(path, example="t,u,y")
    src = table.source
    if not table.rows:
        raise ValidationError(f"{src}: no data rows after the header")
    data = table.values()
    columns = {h: data[:, c] for c, h in enumerate(table.header)}
    if len(columns) != len(table.header):
        raise ValidationError(f"{src}: the header names a column twice ({', '.join(table.header)})")
    time = next((h for h in table.header if h.lower() in _TIME_COLUMNS), None)
    t = None if time is None else columns.pop(time)

    def sampling_time() -> float:
        given = None if Ts is None else check_sampling_time(Ts, "--ts", "the sampling time")
        if t is None:
            if given is None:
                raise ValidationError(f"{src}: a CSV file holds no sampling time: give --ts (s), or a time column "
                                      "'t' (s)")
            return given
        steps = np.diff(t)
        mean = (t[-1] - t[0]) / max(t.size - 1, 1)
        if t.size < 2 or mean <= 0 or np.any(np.abs(steps - mean) > _TIME_STEP_RTOL * mean):
            k = int(np.argmax(np.abs(steps - mean))) if t.size > 1 else 0
            raise ValidationError(f"{src}, line {table.lines[min(k + 1, t.size - 1)]}: column {time!r} is not "
                                  f"uniformly spaced in time (step {steps[k] if steps.size else 0:g} s, mean "
                                  f"{mean:g} s)")
        if given is not None and abs(given - mean) > _TIME_STEP_RTOL * mean:
            raise ValidationError(f"{src}: column {time!r} steps by {mean:g} s but --ts {given:g} was given")
        return mean

    return _named_record(lambda n: columns[n], set(columns), src, Path(path).stem, sampling_time, names)


def _npz_record(path, names: SignalNames, Ts: float | None) -> Record:
    src = str(path)
    arrays = load_npz(path, objects="store signals as numeric arrays")
    return _named_record(lambda n: signal_vector(arrays[n], src, n), set(arrays) - {"Ts"}, src, Path(path).stem,
                         lambda: _file_Ts(arrays.get("Ts"), src, Ts), names)


def _mat_records(path, names: SignalNames, Ts: float | None) -> list[Record]:
    mat = load_mat(path)
    src, values = mat.source, mat.variables
    plain = set(names.inputs or (DEFAULT_INPUT,)) | {names.output or DEFAULT_OUTPUT}
    for n in sorted(plain | {"Ts"}):
        if n in mat.unreadable:
            raise ValidationError(f"{src}: variable {n!r} is {mat.unreadable[n]}, which frdsynth does not read")
    structs = {k: v for k, v in values.items() if isinstance(v, MatStruct)}
    if not (plain & set(values) or structs) and mat.unreadable:
        k, what = next(iter(mat.unreadable.items()))
        raise ValidationError(f"{src}: variable {k!r} is {what}, which frdsynth does not read (an iddata object: save "
                              f"it as a struct, s = get({k}); save file.mat s; or save vectors 'u', 'y' and 'Ts')")
    if plain & set(values) or not structs:
        vectors = {k: v for k, v in values.items() if k != "Ts"}
        return [_named_record(lambda n: signal_vector(vectors[n], src, n), set(vectors), src, Path(path).stem,
                              lambda: _file_Ts(values.get("Ts"), src, Ts), names)]
    found = {k: v for k, v in structs.items() if is_iddata(v)}
    if not found:
        k, v = next(iter(structs.items()))
        raise ValidationError(f"{src}: variable {k!r} is a struct with the fields {', '.join(v.fields) or '(none)'}, "
                              "not an iddata export (OutputData, InputData, Ts, Period, InputName, OutputName, "
                              "ExperimentName, ...); or save vectors 'u', 'y' and a scalar 'Ts'")
    out = []
    for k, v in found.items():
        prefix = k if len(found) > 1 else None
        out.extend(iddata_records(v, src=f"{src}, variable {k!r}", stem=Path(path).stem, prefix=prefix, names=names,
                                  Ts=Ts))
    return out


_READERS = {".csv": "csv", ".txt": "csv", ".npz": "npz", ".mat": "mat"}


def read_records(paths, *, names: SignalNames | None = None, Ts: float | None = None) -> list[Record]:
    """The experiments of the given files, in order (an iddata file may hold several).

    Parameters
    ----------
    paths : sequence of str or os.PathLike
        CSV (``.csv``, ``.txt``), ``.npz`` or MATLAB ``.mat`` files (conventions in the module docstring).
    names : SignalNames, optional
        The input(s), output and reference to read (defaults: ``u``, ``y``, no reference).
    Ts : float, optional
        Sampling time in s: needed for CSV without a time column; checked against the files' own.

    Returns
    -------
    list of Record
    """
    names = names or SignalNames()
    paths = list(paths)
    if not paths:
        raise ValidationError("no record files given")
    refuse_repeated_files(paths)
    out: list[Record] = []
    for p in paths:
        kind = _READERS.get(Path(p).suffix.lower())
        if kind is None:
            raise ValidationError(f"{p}: cannot tell the format from the suffix {Path(p).suffix!r} "
                                  "(use .csv, .npz or .mat)")
        if kind == "csv":
            out.append(_csv_record(p, names, Ts))
        elif kind == "npz":
            out.append(_npz_record(p, names, Ts))
        else:
            out.extend(_mat_records(p, names, Ts))
    return out
