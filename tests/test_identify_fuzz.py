"""No record file crashes the process or escapes as a traceback: truncations at many offsets, random
bytes, wrong types and shapes, NaN and inf, empty vectors, mismatched lengths, 2-D arrays, text where
numbers belong, in CSV, .npz, MAT v5 (plain and compressed) and v7.3 files. Through the Python API each
is either read (and identified, or refused) or refused with one ValidationError line; a few go through
the command line in a fresh process: exit 2, one line ``frdsynth: error: ...``, no traceback (a crash
of scipy's MAT reader would show as a negative exit status)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import io as sio

import _identify_plants as P
from _matlab_files import v5_double_vector, v5_file, write_mat73
from frdsynth.errors import ValidationError
from frdsynth.identify import identify, read_records
from frdsynth.identify.excitation import prbs

U = np.tile(prbs(63), 4)
Y = P.simulate(P.plant(), U) + 0.01 * np.random.default_rng(0).standard_normal(U.size)


def _write(tmp_path, fmt: str, variables: dict | None = None):
    v = {"u": U, "y": Y, "Ts": P.TS} if variables is None else variables
    if fmt == "csv":
        path = tmp_path / "rec.csv"
        t = np.arange(U.size) * P.TS
        path.write_text("t,u,y\n" + "\n".join(f"{a!r},{b!r},{c!r}" for a, b, c in zip(t, U, Y)) + "\n")
    elif fmt == "npz":
        path = tmp_path / "rec.npz"
        np.savez(path, **v)
    elif fmt in ("mat5", "mat5z"):
        path = tmp_path / "rec.mat"
        sio.savemat(path, v, do_compression=fmt == "mat5z")
    else:
        path = tmp_path / "rec.mat"
        write_mat73(path, v)
    return path


def _outcome(path) -> str:
    """"read" or "refused"; any other exception fails the test."""
    try:
        identify(read_records([path]))
    except ValidationError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path)), str(exc)
        return "refused"
    return "read"


FORMATS = ["csv", "npz", "mat5", "mat5z", "mat73"]


@pytest.mark.parametrize("fmt", FORMATS)
def test_truncated_files(tmp_path, fmt):
    whole = _write(tmp_path, fmt).read_bytes()
    cut = tmp_path / f"cut{_write(tmp_path, fmt).suffix}"
    offsets = sorted(set(np.linspace(0, len(whole) - 1, 40).astype(int)) | set(range(0, 200, 9)))
    outcomes = []
    for n in offsets:
        cut.write_bytes(whole[:n])
        outcomes.append(_outcome(cut))
    assert outcomes.count("refused") >= len(offsets) // 2  # a cut CSV may still hold whole rows


@pytest.mark.parametrize("fmt", FORMATS)
def test_random_byte_changes_and_random_files(tmp_path, fmt):
    rng = np.random.default_rng(FORMATS.index(fmt))
    whole = bytearray(_write(tmp_path, fmt).read_bytes())
    bad = tmp_path / f"bad{'.csv' if fmt == 'csv' else '.npz' if fmt == 'npz' else '.mat'}"
    for _ in range(60):
        data = bytearray(whole)
        for pos in rng.integers(0, len(data), rng.integers(1, 9)):
            data[pos] = rng.integers(0, 256)
        bad.write_bytes(bytes(data))
        _outcome(bad)
    for size in (0, 7, 127, 128, 600, 5000):
        bad.write_bytes(rng.integers(0, 256, size, dtype=np.uint8).tobytes())
        assert _outcome(bad) == "refused"


_BAD_CONTENTS = [
    ({"u": "abc", "y": Y, "Ts": P.TS}, "variable 'u' must be numbers (got text)"),
    ({"u": np.column_stack([U, U]), "y": Y, "Ts": P.TS}, "variable 'u' is a 2-D array (252 x 2); give one vector"),
    ({"u": np.ones((4, 63, 2)), "y": Y, "Ts": P.TS}, "variable 'u' is a 3-D array"),
    ({"u": U + 1j, "y": Y, "Ts": P.TS}, "variable 'u' is complex; a time-domain signal is real"),
    ({"u": U, "y": np.zeros(0), "Ts": P.TS}, "variable 'y' is empty"),
    ({"u": U, "y": np.where(np.arange(Y.size) == 4, np.nan, Y), "Ts": P.TS},
     "variable 'y' contains NaN or inf (sample 5)"),
    ({"u": np.where(np.arange(U.size) == 0, np.inf, U), "y": Y, "Ts": P.TS},
     "variable 'u' contains NaN or inf (sample 1)"),
    ({"u": U, "y": Y[:-1], "Ts": P.TS}, "'u' has 252 samples and 'y' 251; every signal needs one value per sample"),
    ({"u": U, "y": Y, "Ts": "fast"}, "variable 'Ts' must be one positive number of seconds"),
    ({"u": U, "y": Y, "Ts": -0.01}, "variable 'Ts' must be one positive number of seconds"),
    ({"u": U, "y": Y, "Ts": np.array([0.01, 0.02])}, "variable 'Ts' must be one positive number of seconds"),
    ({"u": U, "y": Y, "Ts": np.nan}, "variable 'Ts' must be one positive number of seconds"),
    ({"u": U[:10], "y": Y[:10], "Ts": P.TS}, "10 samples; an identification needs at least 16"),
    ({"u": np.ones_like(U), "y": Y, "Ts": P.TS}, "input 'u' is constant: nothing excites the plant"),
]


@pytest.mark.parametrize("fmt", ["npz", "mat5"])
@pytest.mark.parametrize("variables, message", _BAD_CONTENTS)
def test_wrong_contents_are_named(tmp_path, fmt, variables, message):
    path = _write(tmp_path, fmt, variables)
    with pytest.raises(ValidationError) as info:
        identify(read_records([path]))
    assert str(info.value).startswith(f"{path}: ") and message in str(info.value)


@pytest.mark.parametrize("variables, message", [
    ({"u": {"a": 1.0}, "y": Y, "Ts": P.TS}, "variable 'u' must be numbers (got a cell or struct)"),
    ({"u": np.array([U, "x"], dtype=object), "y": Y, "Ts": P.TS},
     "variable 'u' must be numbers (got a cell or struct)"),
    ({"d": {"OutputData": "text", "InputData": U[:, None], "Ts": P.TS}},
     "field 'OutputData' must be numbers (got text)"),
    ({"d": {"OutputData": Y[:, None], "InputData": U[:, None], "Ts": P.TS,
            "InputName": np.array(["a", "b"], dtype=object)}},
     "field 'InputName' names 2 channels, the data have 1"),
    ({"d": {"OutputData": Y[:, None], "InputData": U[:, None], "Ts": P.TS, "Period": 1.5}},
     "field 'Period' must be whole numbers of samples >= 2 or Inf (got 1.5)"),
    ({"d": {"OutputData": Y[:, None], "InputData": U[:, None], "Ts": 0.0}}, "field 'Ts' must be one positive number"),
    ({"d": {"OutputData": Y[:, None], "InputData": U[:-3, None], "Ts": P.TS}},
     "OutputData has 252 samples and InputData 249"),
])
def test_wrong_mat_contents_are_named(tmp_path, variables, message):
    path = _write(tmp_path, "mat5", variables)
    with pytest.raises(ValidationError) as info:
        identify(read_records([path]))
    assert str(info.value).startswith(f"{path}") and message in str(info.value), str(info.value)


@pytest.mark.parametrize("text, message", [
    ("t,u,y\n0,1,x\n", "rec.csv, line 2, column 3 'y': not a number ('x')"),
    ("t,u,y\n0,1,nan\n", "rec.csv, line 2, column 3 'y': NaN or inf"),
    ("t,u\n0,1\n0.01,2\n", "rec.csv: no output 'y' (the file holds u; --output names the output)"),
    ("t,u,y\n", "rec.csv: no data rows after the header"),
    ("", "rec.csv: no header line (expected e.g. 't,u,y')"),
    ("t;u;y\n0;1;2\n", "fields are separated by commas (or tabs); this file seems to use ';'"),
    ("t,u,y,u\n0,1,2,3\n", "the header names a column twice"),
])
def test_malformed_csv_records(tmp_path, text, message):
    path = tmp_path / "rec.csv"
    path.write_text(text)
    with pytest.raises(ValidationError) as info:
        read_records([path])
    assert message in str(info.value)


def _crashing_mat(tmp_path):
    """A record whose 'u' claims data type 8: scipy 1.17's loadmat dies of a segmentation fault on it."""
    path = tmp_path / "crash.mat"
    path.write_bytes(v5_file(v5_double_vector(b"u", U, data_type=8), v5_double_vector(b"y", Y),
                             v5_double_vector(b"Ts", [P.TS])))
    return path


def test_the_command_line_says_one_line_and_exits_2(tmp_path):
    mat = _write(tmp_path, "mat5z")
    cut = tmp_path / "cut.mat"
    cut.write_bytes(mat.read_bytes()[:300])
    nan = tmp_path / "nan.csv"
    nan.write_text("t,u,y\n0,1,2\n0.01,nan,3\n")
    text = tmp_path / "text.npz"
    np.savez(text, u=np.array(["a", "b"]), y=Y, Ts=P.TS)
    for path in (_crashing_mat(tmp_path), cut, nan, text):
        res = subprocess.run([sys.executable, "-m", "frdsynth.cli", "identify", str(path), "--out",
                              str(tmp_path / "out.npz")], capture_output=True, text=True, timeout=180)
        assert res.returncode == 2, (path, res.returncode, res.stderr)
        lines = res.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"frdsynth: error: {path}"), res.stderr
        assert "Traceback" not in res.stderr and not (tmp_path / "out.npz").exists()
