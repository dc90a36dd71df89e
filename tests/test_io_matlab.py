"""The one MAT-file loader (:mod:`frdsynth.io.matlab`): the same values from v5 and v7.3, structs and cells
included, and v5 files checked element by element before scipy reads them (:mod:`frdsynth.io.mat5_check`),
so that a corrupt file is a one-line error and never a crash of the process."""

from __future__ import annotations

import struct
import subprocess
import sys
import zlib

import numpy as np
import pytest
from scipy import io as sio

from _matlab_files import Raw, StructArray, v5_double_vector, v5_element, v5_file, v5_matrix, write_mat73
from frdsynth.errors import ValidationError
from frdsynth.io import mat5_check
from frdsynth.io.frd_files import read_mat
from frdsynth.io.matlab import MatStruct, load_mat

VARIABLES = {"u": np.arange(5.0), "z": np.array([1 + 2j, 3.0]), "Ts": 0.02, "name": "op1",
             "s": {"a": 1.5, "label": "text", "names": ["in1", "in2"]},
             "cells": [np.array([1.0, 2.0]), "x"]}


def _check_values(m) -> None:
    v = m.variables
    np.testing.assert_array_equal(v["u"], np.arange(5.0)[None, :])
    np.testing.assert_array_equal(v["z"], np.array([[1 + 2j, 3.0]]))
    assert v["Ts"].shape == (1, 1) and v["Ts"][0, 0] == 0.02
    assert list(v["name"]) == ["op1"]
    s = v["s"]
    assert isinstance(s, MatStruct) and list(s.fields) == ["a", "label", "names"]
    assert s.fields["a"][0, 0] == 1.5 and list(s.fields["label"]) == ["text"]
    assert [str(x[0]) for x in s.fields["names"].reshape(-1)] == ["in1", "in2"]
    cells = v["cells"]
    assert cells.dtype == object and cells.shape == (1, 2)
    np.testing.assert_array_equal(cells[0, 0], [[1.0, 2.0]])
    assert list(cells[0, 1]) == ["x"]


@pytest.mark.parametrize("compress", [False, True])
def test_v5_values(tmp_path, compress):
    path = tmp_path / "v5.mat"
    # savemat writes a list of str as a char matrix: object arrays make the cells MATLAB would hold
    cells = {k: np.array(v, dtype=object) if isinstance(v, list) else v for k, v in VARIABLES.items()}
    cells["s"] = {**VARIABLES["s"], "names": np.array(VARIABLES["s"]["names"], dtype=object)}
    sio.savemat(path, cells, do_compression=compress)
    _check_values(load_mat(path))


def test_v73_values_in_matlabs_layout(tmp_path):
    path = tmp_path / "v73.mat"
    write_mat73(path, VARIABLES)
    _check_values(load_mat(path))


def test_struct_arrays_and_cells_of_structs(tmp_path):
    """A 1 x 2 struct array is an object array of MatStruct in both versions; a cell holding a struct
    stays a cell of a MatStruct (scipy returns both as object arrays: the elements tell them apart)."""
    v5 = tmp_path / "sa5.mat"
    sio.savemat(v5, {"sa": np.array([{"p": 1.0}, {"p": 2.0}], dtype=object), "c": [{"q": 3.0}, 4.0]})
    v73 = tmp_path / "sa73.mat"
    write_mat73(v73, {"sa": StructArray([{"p": 1.0}, {"p": 2.0}])})
    for path in (v5, v73):
        sa = load_mat(path).variables["sa"]
        assert sa.shape == (1, 2) and [e.fields["p"][0, 0] for e in sa.reshape(-1)] == [1.0, 2.0]
    c = load_mat(v5).variables["c"]
    assert c.shape == (1, 2) and isinstance(c[0, 0], MatStruct) and c[0, 0].fields["q"][0, 0] == 3.0


def test_what_cannot_be_read_is_named_not_loaded(tmp_path):
    """A classdef object (v5: class 17, whose contents only MATLAB defines) and a function handle
    (v7.3) are left unread, named in ``unreadable``; the other variables load; the FRD reader names them."""
    junk = v5_element(1, b"MCOS") + v5_element(1, b"iddata") + b"\xff" * 64
    body = v5_element(6, struct.pack("<II", 17, 0)) + v5_element(1, b"response") + junk
    path = tmp_path / "obj.mat"
    path.write_bytes(v5_file(v5_double_vector(b"freq_hz", [1.0, 2.0]),
                              struct.pack("<II", 14, len(body)) + body))
    m = load_mat(path)
    assert list(m.variables) == ["freq_hz"]
    assert m.unreadable == {"response": "a MATLAB object of a classdef class"}
    with pytest.raises(ValidationError, match=r"obj\.mat: variable 'response' is a MATLAB object of a classdef"):
        read_mat(path, Ts=0.1)
    p73 = tmp_path / "fh.mat"
    write_mat73(p73, {"f": Raw("function_handle", np.zeros((1, 1))), "u": np.ones(3)})
    m = load_mat(p73)
    assert list(m.variables) == ["u"] and m.unreadable == {"f": "of MATLAB class 'function_handle'"}


def _write(tmp_path, data: bytes):
    path = tmp_path / "bad.mat"
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("data, message", [
    # the data type code of a numeric element outside MATLAB's: scipy 1.17 dereferences a NULL pointer
    (v5_file(v5_double_vector(b"u", [1.0, 2.0], data_type=8)), "numeric data of unknown type 8 at byte 184"),
    (v5_file(v5_double_vector(b"u", [1.0, 2.0], data_type=10_000)), "numeric data of unknown type 10000"),
    # dimensions that do not match the data: 10^9 elements announced in 16 bytes
    (v5_file(v5_matrix(6, (1, 10**9), b"u", v5_element(9, b"\0" * 16))), "numeric data of 16 bytes for 1000000000"),
    (v5_file(v5_matrix(1, (1, 10**9), b"c", b"")), "1000000000 elements in 0 bytes"),
    (v5_file(v5_matrix(6, (1, -2), b"u", v5_element(9, b"\0" * 16))), r"dimensions \[1, -2\]"),
    # struct field names without the NUL byte scipy reads up to (it would read past the buffer)
    (v5_file(v5_matrix(2, (1, 1), b"s", v5_element(5, struct.pack("<i", 4)) + v5_element(1, b"abcd")
                         + v5_double_vector(b"", [1.0]))), "a field name without its terminating NUL byte"),
    (v5_file(v5_matrix(2, (1, 1), b"s", v5_element(5, struct.pack("<i", 0)) + v5_element(1, b""))),
     "a field name length of 0"),
    # a tag past the end, a header of another version, bytes left after the last variable
    (v5_file(v5_double_vector(b"u", [1.0, 2.0]))[:-9], "runs past the end of the file"),
    (v5_file(v5_double_vector(b"u", [1.0]))[:124] + b"\x00\x02IM" + b"\0" * 16,
     "a v7.3 header, but the file holds no HDF5"),
    (v5_file(v5_double_vector(b"u", [1.0])) + b"\1\2\3", "3 bytes after the last variable"),
    (v5_file(v5_double_vector(b"u", [1.0]), v5_double_vector(b"u", [2.0])), "variable 'u' appears twice"),
    # a compressed variable that is cut short, or is no zlib stream
    (v5_file(struct.pack("<II", 15, 20) + zlib.compress(v5_double_vector(b"u", [1.0] * 50))[:20]), "is cut short"),
    (v5_file(struct.pack("<II", 15, 8) + b"notzlib!"), "does not decompress"),
])
def test_corrupt_v5_files_are_refused_before_scipy_reads_them(tmp_path, data, message):
    path = _write(tmp_path, data)
    with pytest.raises(ValidationError, match=message) as info:
        load_mat(path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_cells_nested_too_deep_are_refused(tmp_path):
    inner = v5_double_vector(b"", [1.0])
    for _ in range(mat5_check.MAX_DEPTH + 2):
        inner = v5_matrix(1, (1, 1), b"", inner)
    with pytest.raises(ValidationError, match=f"nested deeper than {mat5_check.MAX_DEPTH}"):
        load_mat(_write(tmp_path, v5_file(inner)))


def test_a_compressed_variable_larger_than_the_cap_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(mat5_check, "MAX_DECOMPRESSED_BYTES", 1 << 10)
    path = _write(tmp_path, b"")
    sio.savemat(path, {"u": np.zeros(10_000)}, do_compression=True)
    with pytest.raises(ValidationError, match="holds more than"):
        load_mat(path)


def test_the_crafted_file_that_crashes_scipy_is_a_clean_error_in_a_fresh_process(tmp_path):
    """The process survives: exit status 0 and the one-line message (a crash would be -11, SIGSEGV)."""
    path = _write(tmp_path, v5_file(v5_double_vector(b"u", [1.0, 2.0], data_type=8)))
    code = ("import sys\nfrom frdsynth.io.matlab import load_mat\nfrom frdsynth.errors import ValidationError\n"
            f"try:\n    load_mat({str(path)!r})\nexcept ValidationError as e:\n    print(e)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "numeric data of unknown type 8" in res.stdout
