"""MATLAB MAT-files as plain Python values: v4 and v5 (``save -v7``) through scipy, v7.3 (``save -v7.3``,
HDF5) through h5py. The one loader of the package (the FRD reader and the records reader use it).

Values, the same from every version:

- numeric and logical arrays: NumPy arrays in MATLAB's shape (at least 2-D; complex where MATLAB's are);
- char arrays: NumPy string arrays, one string per row (``'abc'`` is ``array(['abc'])``);
- cell arrays: object arrays of values, in MATLAB's shape;
- structs (and old-style class objects, such as a System Identification Toolbox ``iddata`` saved by
  an old release): :class:`MatStruct` for a 1x1 struct, object arrays of :class:`MatStruct` otherwise.

Variables that nothing here can read (classdef objects, function handles, sparse matrices) are not
loaded; :attr:`MatFile.unreadable` says what each is.

Crashes: scipy's v5 reader is compiled code that trusts the file, and some corrupt files make it die of
a segmentation fault (a data type code outside MATLAB's, for one). Every v5 file is therefore checked
element by element before scipy sees it (:mod:`.mat5_check`), and scipy reads only the variables whose
every element was checked; nothing is loaded in a child process. The v4 reader is Python code (its
failures are exceptions), and HDF5 validates its own structures.
"""

from __future__ import annotations

import struct
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ValidationError
from .files import check_input_file
from .mat5_check import MAX_DEPTH, check_v5

__all__ = ["MatFile", "MatStruct", "load_mat"]

_NUMERIC_CLASSES = {"double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
                    "logical"}


@dataclass(frozen=True)
class MatStruct:
    """A 1x1 MATLAB struct, or an old-style class object (then ``classname`` is its class).

    Parameters
    ----------
    fields : dict
        Field name -> value (values as described in the module docstring), in the file's order.
    classname : str, optional
    """

    fields: dict[str, Any]
    classname: str | None = None


@dataclass(frozen=True)
class MatFile:
    """The variables of a MAT-file.

    Parameters
    ----------
    source : str
        The file's name, for messages.
    variables : dict
        Variable name -> value, in the file's order.
    unreadable : dict
        Name -> what the variable is, for the variables that were not loaded (e.g. "a function handle").
    """

    source: str
    variables: dict[str, Any]
    unreadable: dict[str, str] = field(default_factory=dict)


def _header_problem(path) -> str | None:
    """Why the file cannot be a MAT-file v4/v5 (scipy's own test indexes past the end of a file of
    20 to 127 bytes, and of any length it takes text for a version number); None when it may be one."""
    with open(path, "rb") as fh:
        head = fh.read(128)
    if len(head) < 20:
        return f"{len(head)} bytes, too short for one"
    if 0 in head[:4]:
        return None  # v4: no signature, scipy decides
    if len(head) == 128 and head[126:128] in (b"IM", b"MI"):
        return None
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:  # binary, or a multi-byte character cut at byte 128
        text = ""
    if text and all(c.isprintable() or c in "\r\n\t" for c in text):
        return "no MATLAB header, and it looks like a text file (a CSV file needs the suffix .csv)"
    return "no MATLAB header (v5 files start with 'MATLAB 5.0 MAT-file', v7.3 files are HDF5)"


# ---------------------------------------------------------------------------------------------- v4, v5
def _from_scipy(value):
    """scipy's value (read with struct_as_record=False, squeeze_me=False) in this module's form."""
    from scipy.io.matlab import MatlabObject, mat_struct

    if isinstance(value, mat_struct):
        return MatStruct({k: _from_scipy(getattr(value, k)) for k in value._fieldnames})
    if isinstance(value, np.ndarray) and value.dtype == object:
        # a struct array holds mat_struct elements, a cell array arrays (a cell holding a struct: an array)
        is_struct = value.size > 0 and all(isinstance(v, mat_struct) for v in value.flat)
        classname = value.classname if isinstance(value, MatlabObject) else None
        out = np.empty(value.shape, dtype=object)
        for idx in np.ndindex(value.shape):
            item = _from_scipy(value[idx])
            out[idx] = MatStruct(item.fields, classname) if classname is not None else item
        return out.flat[0] if is_struct and out.size == 1 else out
    return value


def _load_v5(path, src: str) -> MatFile:
    from scipy import io as sio
    from scipy.io.matlab import MatReadError, MatReadWarning

    problem = _header_problem(path)
    if problem:
        raise ValidationError(f"{src}: not a readable MAT-file: {problem}")
    data = Path(path).read_bytes()
    is_v4 = 0 in data[:4]
    infos = () if is_v4 else check_v5(data, src)
    names = None if is_v4 else [v.name for v in infos if v.loadable and v.name]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MatReadWarning)  # about what check_v5 has refused
            raw = {} if names == [] else sio.loadmat(path, variable_names=names, struct_as_record=False,
                                                     squeeze_me=False, chars_as_strings=True)
    except (MatReadError, ValueError, TypeError, OSError, IndexError, KeyError, EOFError, NotImplementedError,
            UnicodeDecodeError, struct.error, zlib.error, RecursionError, MemoryError) as exc:
        raise ValidationError(f"{src}: not a readable MAT-file ({exc})") from None
    variables = {}
    for k, v in raw.items():
        if k.startswith("__"):
            continue
        if isinstance(v, str):  # scipy's "Read error: ..." for a variable it could not read
            raise ValidationError(f"{src}: variable {k!r} is not readable ({v})")
        variables[k] = _from_scipy(v)
    unreadable = {v.name: v.problem for v in infos if not v.loadable and v.name}
    return MatFile(src, variables, unreadable)


# ---------------------------------------------------------------------------------------------- v7.3
def _attr(node, name: str) -> str:
    value = node.attrs.get(name, b"")
    return value.decode() if isinstance(value, bytes) else str(value)


class _H5Reader:
    """MATLAB's HDF5 layout: a dataset or group per variable with a ``MATLAB_class`` attribute; arrays
    transposed (HDF5 holds the column-major data with the dimensions reversed); cell elements and the
    fields of struct arrays as object references into ``#refs#``; complex as the compound {real, imag}."""

    def __init__(self, f, src: str):
        self.f, self.src = f, src

    def value(self, node, name: str, depth: int = 0):
        import h5py

        if depth > MAX_DEPTH:
            raise ValidationError(f"{self.src}: variable {name!r} is nested deeper than {MAX_DEPTH} levels")
        cls = _attr(node, "MATLAB_class")
        if isinstance(node, h5py.Group):
            if "MATLAB_sparse" in node.attrs:
                return _Unread("a sparse matrix")
            if cls != "struct":
                return _Unread(f"a MATLAB object of class {cls!r}" if cls else "an HDF5 group that is not a struct")
            return self.struct(node, name, depth)
        if node.attrs.get("MATLAB_empty", 0):
            return (np.zeros((0, 0), dtype=object) if cls == "cell" else np.array([], dtype=str) if cls == "char"
                    else np.zeros((0, 0)))
        data = node[()]
        if cls == "cell":
            return self.refs(np.asarray(data), name, depth)
        if data.dtype.names:
            if set(data.dtype.names) != {"real", "imag"}:
                raise ValidationError(f"{self.src}: field {name!r} is a compound that is not MATLAB complex")
            data = data["real"] + 1j * data["imag"]
        if data.dtype == h5py.ref_dtype:
            raise ValidationError(f"{self.src}: field {name!r} holds references; expected a numeric array")
        data = np.asarray(data).T
        if cls == "char":
            if data.dtype.kind not in "iu":
                raise ValidationError(f"{self.src}: field {name!r} is char data of type {data.dtype}")
            return np.array(["".join(chr(c) for c in row) for row in np.atleast_2d(data)])
        if cls not in _NUMERIC_CLASSES:
            return _Unread(f"of MATLAB class {cls!r}" if cls else "an HDF5 dataset without a MATLAB class")
        return data.astype(bool) if cls == "logical" else data

    def refs(self, refs: np.ndarray, name: str, depth: int) -> np.ndarray:
        """The values an array of object references points to, in MATLAB's shape."""
        refs = refs.T
        out = np.empty(refs.shape, dtype=object)
        for idx in np.ndindex(refs.shape):
            try:
                target = self.f[refs[idx]]
            except (ValueError, KeyError, RuntimeError, OSError) as exc:
                raise ValidationError(f"{self.src}: field {name!r} holds a broken reference ({exc})") from None
            out[idx] = self.value(target, name, depth + 1)
        return out

    def struct(self, group, name: str, depth: int):
        import h5py

        names = [k for k in group if not k.startswith("#")]
        arrays = [group[k] for k in names]
        # a struct array stores each field as an array of references without a MATLAB class of its own
        if names and all(isinstance(a, h5py.Dataset) and a.dtype == h5py.ref_dtype and not _attr(a, "MATLAB_class")
                         for a in arrays):
            columns = {k: self.refs(np.asarray(a[()]), f"{name}.{k}", depth) for k, a in zip(names, arrays)}
            shapes = {c.shape for c in columns.values()}
            if len(shapes) != 1:
                raise ValidationError(f"{self.src}: the fields of struct array {name!r} differ in size")
            (shape,) = shapes
            out = np.empty(shape, dtype=object)
            for idx in np.ndindex(shape):
                out[idx] = MatStruct({k: c[idx] for k, c in columns.items()})
            return out[(0,) * len(shape)] if out.size == 1 else out
        return MatStruct({k: self.value(a, f"{name}.{k}", depth + 1) for k, a in zip(names, arrays)})


@dataclass(frozen=True)
class _Unread:
    """A value nothing here reads, with what it is."""

    what: str


def _load_v73(path, src: str) -> MatFile:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            reader = _H5Reader(f, src)
            values = {k: reader.value(f[k], k) for k in f if not k.startswith("#")}
    except (OSError, KeyError, ValueError, RuntimeError, TypeError) as exc:
        if isinstance(exc, ValidationError):
            raise
        raise ValidationError(f"{src}: not a readable MAT-file v7.3 ({exc})") from None
    return MatFile(src, {k: v for k, v in values.items() if not isinstance(v, _Unread)},
                   {k: v.what for k, v in values.items() if isinstance(v, _Unread)})


def load_mat(path) -> MatFile:
    """The variables of a MAT-file (v4, v5 or v7.3), every malformation a one-line ``ValidationError``.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    MatFile
        Values as described in the module docstring; variables that cannot be read are named in
        ``unreadable``, not loaded.
    """
    import h5py

    src = str(path)
    check_input_file(path, "MAT-file")
    return _load_v73(path, src) if h5py.is_hdf5(path) else _load_v5(path, src)
