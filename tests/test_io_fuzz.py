"""No input crashes the readers: fuzzed FRD files (CSV, ``.npz``, pickles read with ``allow_pickle``), spec
TOML and controller JSON either read or are refused with one :class:`ValidationError` line; no other
exception, no warning. The inputs are valid files cut at many offsets, with bytes flipped, with tokens
such as ``nan``, ``1e400`` or a 5000-digit integer spliced in, random bytes, and structured mutations
(values of the wrong type, shape or nesting, keys removed or added, arrays of other dtypes and shapes).
A sample of the refused files goes through the command line: one line, exit status 2, no traceback.

Every case is generated from a fixed seed, so a failure names a reproducible input.
"""

from __future__ import annotations

import copy
import json
import pickle
import random
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from frdsynth.errors import ValidationError
from frdsynth.frd import FRD
from frdsynth.io.controller_json import controller_from_dict, load_controller
from frdsynth.io.frd_files import read_frd, write_csv, write_npz
from frdsynth.io.spec_toml import load_spec, parse_spec

TS = 1e-3
FREQ_HZ = np.geomspace(1.0, 400.0, 20)
SPEC = """\
[design]
order = 3
iterations = 1
poles_at_one = 0
solver = "ipm"
margin = 0.001

[[hinf]]
name = "peak"
map = "S"
bound_db = [[10, 6], [100, 3]]
plants = [1, 2]

[[hinf]]
map = "U"
channel = "vcm"
actuators = ["vcm"]
weight_tf = { num = [1, 2], den = [1, 3] }

[spectra.d]
tf = { num = [1.0], den = [1e-3, 1.0] }

[[objective]]
map = "S"
spectrum = "d"
scale = 2.0

[[h2]]
three_sigma_max = 50
mode = "each"
terms = [{ map = "Y", channel = "pzt", spectrum = "d" }]
"""
CONTROLLER = {"format": "frdsynth.controller/1", "Ts": TS, "den": [1, -0.5, 0.1],
              "num": [[0.2, 0.1, 0], [0.1, 0, 0]], "channels": ["vcm", "pzt"],
              "rro_learning": {"period": 10, "harmonics": [1, 2], "gain_re": [0.1, 0.2], "gain_im": [0, 0.1]}}
CONTROLLER_SS = {"format": "frdsynth.controller/1", "Ts": TS,
                 "vcm": {"A": [[0.5, 0.1], [0, 0.2]], "B": [[1], [0]], "C": [[1, 1]], "D": [[0]]},
                 "pzt": {"A": [], "B": [], "C": [], "D": [[0.3]]}}
TOKENS = [b"nan", b"inf", b"-inf", b"1e400", b"-1e400", b"1e308", b"-1e308", b"1e-320", b"0", b"-1", b"[]", b"{}",
          b'""', b"true", b"null", b"[[[1]]]", b"9" * 5000, b"[" * 5000, b"\xff\xfe", b"\x00"]


def _frd() -> FRD:
    resp = np.exp(-1j * FREQ_HZ / 100) * np.array([[[1.0], [0.5]], [[1.2], [0.4]]])
    return FRD(2 * np.pi * FREQ_HZ, resp, TS, ("a", "b"), ("vcm", "pzt"), std=0.05 * np.abs(resp))


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> dict[str, bytes]:
    """Valid files of every kind the readers take, as bytes."""
    d = tmp_path_factory.mktemp("good")
    frd = _frd()
    write_npz(frd, d / "x.npz")
    (csv,) = write_csv(frd.select(plants=[0]), d)
    return {".csv": csv.read_bytes(), ".npz": (d / "x.npz").read_bytes(), ".pkl": pickle.dumps(frd.to_control()),
            ".toml": SPEC.encode(), ".json": json.dumps(CONTROLLER).encode(),
            ".ss.json": json.dumps(CONTROLLER_SS).encode()}


def _mutants(data: bytes, rng: random.Random, n: int) -> list[bytes]:
    """``data`` cut at many offsets (the first 30 bytes one by one), then ``n`` random mutations each:
    bytes flipped, a token spliced in, a span repeated or deleted, or random bytes."""
    cuts = sorted(set(range(min(30, len(data)))) | {len(data) * k // 40 for k in range(40)})
    out = [data[:c] for c in cuts]
    for _ in range(n):
        b = bytearray(data)
        kind = rng.randrange(5)
        i = rng.randrange(len(b))
        if kind == 0:
            for _ in range(rng.randrange(1, 8)):
                b[rng.randrange(len(b))] = rng.randrange(256)
        elif kind == 1:
            b[i:i + rng.randrange(0, 6)] = rng.choice(TOKENS)
        elif kind == 2:
            j = min(len(b), i + rng.randrange(1, 50))
            b[i:j] = b[i:j] * rng.randrange(2, 5)
        elif kind == 3:
            del b[i:i + rng.randrange(1, 30)]
        else:
            b = bytearray(rng.randbytes(rng.randrange(0, 400)))
        out.append(bytes(b))
    return out


def _outcome(read, arg) -> str:
    """"ok", "refused" (a one-line ValidationError) or what went wrong: another exception or a warning
    (turned into an exception here), a message of several lines."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            read(arg)
        except ValidationError as exc:
            return "refused" if "\n" not in str(exc) else f"several lines: {str(exc)[:200]!r}"
        except Exception as exc:  # noqa: BLE001 - what the test is looking for
            return f"{type(exc).__name__}: {str(exc)[:200]}"
    return "ok"


READERS = {".csv": lambda p: read_frd(p, Ts=TS), ".npz": read_frd, ".toml": load_spec, ".json": load_controller,
           ".ss.json": load_controller}


@pytest.mark.parametrize("suffix", list(READERS))
def test_fuzzed_files_are_read_or_refused_in_one_line(good, tmp_path, suffix):
    rng = random.Random(f"fuzz {suffix}")
    outcomes = {}
    for k, data in enumerate(_mutants(good[suffix], rng, 250)):
        path = tmp_path / f"f{k}{suffix}"
        path.write_bytes(data)
        outcomes[path.name] = _outcome(READERS[suffix], path)
    bad = {name: o for name, o in outcomes.items() if o not in ("ok", "refused")}
    assert not bad, bad
    assert list(outcomes.values()).count("refused") > len(outcomes) // 2  # the mutants do break the files


_PICKLE_CHILD = """
import resource, sys, warnings
# a corrupt pickle may ask NumPy for any amount of memory: a bound makes that a MemoryError
resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))
from frdsynth.errors import ValidationError
from frdsynth.io.frd_files import read_frd
warnings.simplefilter("error")
for path in sys.argv[1:]:
    try:
        read_frd(path, allow_pickle=True)
        print("ok")
    except ValidationError as exc:
        print("refused" if "\\n" not in str(exc) else "several lines")
    except Exception as exc:
        print(type(exc).__name__, str(exc)[:200].replace("\\n", " "))
"""


@pytest.mark.skipif(sys.platform != "linux", reason="bounds the child's memory with RLIMIT_AS")
def test_fuzzed_pickles_read_with_allow_pickle_are_read_or_refused(good, tmp_path):
    """With --allow-pickle a pickle's code runs, so it is fuzzed in a child process with its memory bounded:
    a corrupt pickle may build arrays of any size."""
    rng = random.Random("fuzz .pkl")
    paths = []
    for k, data in enumerate(_mutants(good[".pkl"], rng, 150)):
        paths.append(tmp_path / f"f{k}.pkl")
        paths[-1].write_bytes(data)
    res = subprocess.run([sys.executable, "-c", _PICKLE_CHILD, *map(str, paths)], capture_output=True, text=True,
                         timeout=600, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    outcomes = dict(zip((p.name for p in paths), res.stdout.splitlines(), strict=True))
    bad = {name: o for name, o in outcomes.items() if o not in ("ok", "refused")}
    assert not bad, bad


# ---------------------------------------------------------------- structured mutations
def _value(rng: random.Random, depth: int = 0):
    """A value of a random type, shape or nesting."""
    pool = [0, -1, 3, 10**30, 2**63, 10**400, 0.5, -1.0, 1e308, -1e308, 1e-320, float("nan"), float("inf"), "", "S",
            "vcm", "x" * 60, True, False, None, [], {}, [[1, 2], [3]], [[[1.0]]], [1e308, -1e308], [float("nan")]]
    if depth < 2 and rng.random() < 0.25:
        return [_value(rng, depth + 1) for _ in range(rng.randrange(1, 4))]
    if depth < 2 and rng.random() < 0.15:
        return {rng.choice(["map", "num", "den", "A", "flat", "tf", "terms", "zzz"]): _value(rng, depth + 1)}
    return copy.deepcopy(rng.choice(pool))


def _mutate(tree, rng: random.Random):
    """``tree`` (JSON-like) with one to three of its values replaced, deleted, or keys added."""
    tree = copy.deepcopy(tree)
    for _ in range(rng.randrange(1, 4)):
        paths, stack = [], [((), tree)]
        while stack:
            path, node = stack.pop()
            items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
            for key, child in items:
                paths.append(path + (key,))
                stack.append((path + (key,), child))
        if not paths:
            return tree
        path = rng.choice(paths)
        parent = tree
        for key in path[:-1]:
            parent = parent[key]
        r = rng.random()
        if r < 0.7:
            parent[path[-1]] = _value(rng)
        elif r < 0.85 and isinstance(parent, dict):
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[rng.choice(["zzz", "Ts", "channels", "name", "plants", "rro_learning", "std"])] = _value(rng)
    return tree


@pytest.mark.parametrize("what", ["spec", "controller", "controller_ss"])
def test_wrong_types_shapes_and_nesting_are_refused_in_one_line(what):
    read, tree = {"spec": (lambda t: parse_spec(t, src="s.toml"), tomllib.loads(SPEC)),
                  "controller": (lambda t: controller_from_dict(t, src="c.json"), CONTROLLER),
                  "controller_ss": (lambda t: controller_from_dict(t, src="c.json"), CONTROLLER_SS)}[what]
    rng = random.Random(f"structure {what}")
    outcomes = [_outcome(read, _mutate(tree, rng)) for _ in range(1500)]
    bad = sorted({o for o in outcomes if o not in ("ok", "refused")})
    assert not bad, bad


def _array(rng: random.Random) -> np.ndarray:
    shape = rng.choice([(), (0,), (20,), (2, 2, 20), (1, 20), (20, 2), (2, 2, 20, 1), (3,)])
    return rng.choice([
        lambda: np.zeros(shape, dtype=rng.choice(["f8", "c16", "i4", "u1", "f2", "bool", "M8[s]"])),
        lambda: np.full(shape, rng.choice([np.nan, np.inf, 1e308, -1.0, 1e-320])),
        lambda: np.ones(shape) * (1 + 1j) * rng.choice([1.0, 1e200, 1e308]),
        lambda: np.zeros(shape, dtype=[("real", "f8"), ("imag", "f8")]),
        lambda: np.array(["a", "b", "c"])[: rng.randrange(4)],
        lambda: np.array([b"x", b"y"]),
        lambda: np.array(rng.choice([1e-3, -1.0, 0.0, np.nan])),
        lambda: np.geomspace(1, rng.choice([400, 600, 1e6]), 20)[:: rng.choice([1, -1])],
    ])()


def test_npz_arrays_of_wrong_types_and_shapes_are_refused_in_one_line(good, tmp_path):
    import io

    base = dict(np.load(io.BytesIO(good[".npz"])))
    rng = random.Random("structure npz")
    outcomes = {}
    for k in range(400):
        arrays = dict(base)
        for _ in range(rng.randrange(1, 3)):
            key = rng.choice([*arrays, "omega", "zzz", "std"])
            if key in arrays and rng.random() < 0.2:
                del arrays[key]
            else:
                arrays[key] = _array(rng)
        path = tmp_path / f"s{k}.npz"
        np.savez(path, **arrays)
        outcomes[path.name] = (_outcome(read_frd, path), {n: (str(a.dtype), a.shape) for n, a in arrays.items()})
    bad = {name: o for name, o in outcomes.items() if o[0] not in ("ok", "refused")}
    assert not bad, bad


# ---------------------------------------------------------------- what the mutations found
def test_what_the_fuzzing_found_is_refused(tmp_path, monkeypatch):
    """Each input here once escaped as another exception or a warning."""
    cases = {
        "deep.json": b"[" * 100_000,                                        # RecursionError
        "digits.json": b'{"Ts": ' + b"9" * 5000 + b"}",                   # int conversion limit: ValueError
        "twice.json": b'{"format": "frdsynth.controller/1", "Ts": 0.001, "Ts": 0.002, "den": [1], "num": [[1]]}',
        "names.json": json.dumps({**CONTROLLER, "channels": True}).encode(),              # len(True)
        "tiny_den.json": json.dumps({**CONTROLLER, "den": [1e-320, 0.5, 0.1]}).encode(),  # overflow warning
        "harmonic.json": json.dumps({**CONTROLLER, "rro_learning": {**CONTROLLER["rro_learning"],
                                                                    "harmonics": [1, 10**30]}}).encode(),
        "deep.toml": b"a = " + b"[" * 100_000,
        "digits.toml": b"[design]\norder = " + b"9" * 5000 + b"\n",
        "spectrum.toml": SPEC.replace('spectrum = "d"\nscale', "spectrum = 2.5\nscale").encode(),  # .name
        "huge.toml": SPEC.replace("bound_db = [[10, 6], [100, 3]]", "bound_db = -1e308").encode(),  # OverflowError
        "sigma.toml": SPEC.replace("three_sigma_max = 50", "three_sigma_max = 1e300").encode(),
        "hinf.toml": b"hinf = 3\n",
        "db.csv": b"freq_hz,g_mag_db,g_phase_deg\n1,1e308,0\n2,0,0\n",
    }
    for name, data in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        read = READERS[path.suffix]
        assert _outcome(read, path) == "refused", name
    messages = {}
    for name in ("twice.json", "db.csv", "huge.toml"):
        with pytest.raises(ValidationError) as info:
            READERS[Path(name).suffix](tmp_path / name)
        messages[name] = str(info.value)
    assert messages["twice.json"] == f"{tmp_path / 'twice.json'}: key 'Ts' appears twice in one object"
    assert messages["db.csv"] == (f"{tmp_path / 'db.csv'}, line 2, column 2 'g_mag_db': 1e+308 dB is beyond any "
                                  "floating-point number")
    assert "'bound_db': a level of 1e+308 dB is beyond ±6000 dB" in messages["huge.toml"]
    # an archive that says it unpacks to more than an FRD file may hold (1 GiB; 1 KiB here) is refused
    # before it is unpacked
    import zipfile

    from frdsynth.io import frd_files

    monkeypatch.setattr(frd_files, "NPZ_MAX_BYTES", 2**10)
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("response.npy", bytes(2**10 + 1))
    with pytest.raises(ValidationError, match=r"bomb\.npz: its arrays would unpack to 1025 bytes, more than the "
                                              r"1024 bytes \(9\.54e-07 GiB\) an FRD file may hold$"):
        read_frd(bomb)


# ---------------------------------------------------------------- through the command line
def test_a_sample_through_the_command_line_in_one_line(good, tmp_path):
    """Refused files of every kind given to the installed command: exit status 2, one line on stderr
    ``frdsynth: error: ...`` naming the file, nothing on stdout, no traceback."""
    ctrl = tmp_path / "ok.json"
    ctrl.write_bytes(good[".json"])
    (tmp_path / "frd.npz").write_bytes(good[".npz"])
    rng = random.Random("command line")
    samples = []
    for suffix in (".csv", ".npz"):
        refused = [m for m in _mutants(good[suffix], rng, 60)
                   if _outcome(READERS[suffix], _written(tmp_path / f"probe{suffix}", m)) == "refused"]
        for k, data in enumerate(rng.sample(refused, 2)):
            path = _written(tmp_path / f"bad{k}{suffix}", data)
            samples.append((path, ["analyze", "--frd", str(path), "--controller", str(ctrl)]))
    # a pickle: refused unread without --allow-pickle; with it, a truncated one (no memory bound here)
    for k, extra in enumerate(([], ["--allow-pickle"])):
        path = _written(tmp_path / f"bad{k}.pkl", good[".pkl"][: len(good[".pkl"]) // 2])
        samples.append((path, ["analyze", "--frd", str(path), "--controller", str(ctrl), *extra]))
    for suffix, option in ((".json", "--controller"), (".toml", "--spec")):
        data = next(m for m in _mutants(good[suffix], rng, 60)
                    if _outcome(READERS[suffix], _written(tmp_path / f"probe{suffix}", m)) == "refused")
        path = _written(tmp_path / f"bad{suffix}", data)
        args = (["analyze", "--frd", str(tmp_path / "frd.npz"), "--controller", str(path)] if option == "--controller"
                else ["design", "--frd", str(tmp_path / "frd.npz"), "--spec", str(path), "--out", str(tmp_path / "o")])
        samples.append((path, args))
    for path, args in samples:
        res = subprocess.run([sys.executable, "-m", "frdsynth.cli", *args], capture_output=True, text=True,
                             timeout=300, check=False)
        assert res.returncode == 2, (path.name, res.stdout, res.stderr)
        assert res.stdout == "" and "Traceback" not in res.stderr, (path.name, res.stderr)
        lines = res.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"frdsynth: error: {path}"), (path.name, res.stderr)
    assert not (tmp_path / "o").exists()


def _written(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path

