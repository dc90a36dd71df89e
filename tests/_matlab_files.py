"""MAT-files written by hand for the tests (they have no MATLAB): v7.3 as MATLAB's ``save -v7.3`` lays
them out, with h5py; v5 element by element (:func:`v5_file`), to make the corrupt files scipy trusts.

The layout (MathWorks' HDF5-based MAT-file, as MATLAB R2019b-R2024a writes it): a 512-byte header in
the HDF5 user block; one dataset or group per variable with a ``MATLAB_class`` attribute; arrays at least
2-D and stored transposed (HDF5 holds the column-major data with the dimensions reversed), so a 1 x n row
is an (n, 1) dataset; char as uint16 codes (``MATLAB_int_decode`` 2); complex as the compound
{real, imag}; cell arrays as datasets of object references to datasets in the group ``#refs#``; a
1 x 1 struct as a group whose members are its fields; a struct array as a group whose fields are
reference arrays (with no ``MATLAB_class`` of their own) of the struct's size; empty arrays as their
dimensions with ``MATLAB_empty`` 1.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import h5py
import numpy as np


@dataclass
class StructArray:
    """A 1 x n struct array (a list of dicts with the same keys)."""

    elements: list


@dataclass
class Raw:
    """A dataset of the given MATLAB class and contents, as they are (e.g. a function handle)."""

    cls: str
    data: np.ndarray


class _Writer:
    def __init__(self, f):
        self.f = f
        self.refs = f.require_group("#refs#")
        self.n = 0

    def ref(self, value):
        self.n += 1
        return self.put(self.refs, f"r{self.n}", value).ref

    def put(self, parent, name, value):
        if isinstance(value, Raw):
            ds = parent.create_dataset(name, data=value.data)
            ds.attrs["MATLAB_class"] = np.bytes_(value.cls)
            return ds
        if isinstance(value, dict):
            g = parent.create_group(name)
            g.attrs["MATLAB_class"] = np.bytes_("struct")
            for k, v in value.items():
                self.put(g, k, v)
            return g
        if isinstance(value, StructArray):
            g = parent.create_group(name)
            g.attrs["MATLAB_class"] = np.bytes_("struct")
            for k in value.elements[0]:
                refs = np.array([[self.ref(e[k])] for e in value.elements], dtype=h5py.ref_dtype)
                g.create_dataset(k, data=refs)
            return g
        if isinstance(value, list):  # a 1 x n cell array
            refs = np.array([[self.ref(v)] for v in value], dtype=h5py.ref_dtype)
            ds = parent.create_dataset(name, data=refs)
            ds.attrs["MATLAB_class"] = np.bytes_("cell")
            return ds
        if isinstance(value, str):
            if not value:
                return self.empty(parent, name, "char")
            ds = parent.create_dataset(name, data=np.array([[ord(c)] for c in value], dtype=np.uint16))
            ds.attrs["MATLAB_class"] = np.bytes_("char")
            ds.attrs["MATLAB_int_decode"] = np.int32(2)
            return ds
        arr = np.asarray(value)
        if arr.size == 0:
            return self.empty(parent, name, "double")
        arr = arr.reshape(1, -1) if arr.ndim < 2 else arr  # MATLAB: at least 2-D, vectors are rows
        if np.iscomplexobj(arr):
            data = np.empty(arr.shape, dtype=[("real", "<f8"), ("imag", "<f8")])
            data["real"], data["imag"] = arr.real, arr.imag
        else:
            data = arr.astype(float)
        ds = parent.create_dataset(name, data=data.T)
        ds.attrs["MATLAB_class"] = np.bytes_("double")
        return ds

    @staticmethod
    def empty(parent, name, cls):
        ds = parent.create_dataset(name, data=np.array([0, 0], dtype=np.uint64))
        ds.attrs["MATLAB_class"] = np.bytes_(cls)
        ds.attrs["MATLAB_empty"] = np.uint8(1)
        return ds


def write_mat73(path, variables: dict) -> None:
    """Write ``variables`` as MATLAB's ``save -v7.3`` would: arrays (vectors as 1 x n rows; complex
    allowed), str (char rows), lists (1 x n cell arrays), dicts (1 x 1 structs), :class:`StructArray`,
    :class:`Raw` datasets."""
    with h5py.File(path, "w", userblock_size=512) as f:
        w = _Writer(f)
        for name, value in variables.items():
            w.put(f, name, value)
    text = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    header = text.ljust(116, b" ") + b"\0" * 8 + b"\x00\x02" + b"IM"
    with open(path, "r+b") as fh:
        fh.write(header.ljust(512, b"\0"))


# ---------------------------------------------------------------------------------------------- v5
def v5_element(mdtype: int, data: bytes) -> bytes:
    """A full-format data element, padded to 8 bytes."""
    return struct.pack("<II", mdtype, len(data)) + data + b"\0" * (-len(data) % 8)


def v5_matrix(mclass: int, dims, name: bytes, parts: bytes, *, flags: int = 0) -> bytes:
    """An miMATRIX element: array flags (class ``mclass``), dimensions, name, then ``parts``."""
    body = (v5_element(6, struct.pack("<II", mclass | flags, 0)) + v5_element(5, struct.pack(f"<{len(dims)}i", *dims))
            + v5_element(1, name) + parts)
    return struct.pack("<II", 14, len(body)) + body


def v5_file(*variables: bytes) -> bytes:
    """A MAT-file v5 (little-endian) holding the given top-level elements."""
    header = b"MATLAB 5.0 MAT-file, written by the tests".ljust(116, b" ") + b"\0" * 8 + b"\x00\x01IM"
    return header + b"".join(variables)


def v5_double_vector(name: bytes, values, *, data_type: int = 9) -> bytes:
    """A 1 x n double variable whose data element claims the type code ``data_type`` (9: miDOUBLE)."""
    data = np.asarray(values, dtype=float).tobytes()
    return v5_matrix(6, (1, len(values)), name, v5_element(data_type, data))
