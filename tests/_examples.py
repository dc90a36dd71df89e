"""The scripts of ``examples/`` as modules, for the tests that rebuild an example's models, and what those
tests share: the commands run in-process, the loop of a generator's plant with a designed controller, the
bounds of a specification file."""

from __future__ import annotations

import importlib.util
import sys
import tomllib
from pathlib import Path

import numpy as np
from scipy import signal

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load_example(directory: str, script: str):
    """``examples/<directory>/<script>`` imported once (as ``<directory>_<stem>``)."""
    name = f"{directory}_{Path(script).stem}"
    if name not in sys.modules:  # dataclasses need their module registered while it executes
        spec = importlib.util.spec_from_file_location(name, EXAMPLES / directory / script)
        sys.modules[name] = importlib.util.module_from_spec(spec)
        keep, sys.dont_write_bytecode = sys.dont_write_bytecode, True  # no __pycache__ in examples/
        try:
            spec.loader.exec_module(sys.modules[name])
        finally:
            sys.dont_write_bytecode = keep
    return sys.modules[name]


def run_cli(args) -> str:
    """``frdsynth ARGS`` in-process; it must exit 0. Returns its output."""
    from click.testing import CliRunner

    from frdsynth.cli import main

    res = CliRunner().invoke(main, [str(a) for a in args])
    assert res.exit_code == 0, res.output
    return res.output


def characteristic(b, a, controller) -> np.ndarray:
    """The closed loop's characteristic polynomial a Y + b X (powers of z^-1) of a plant b/a (z^-1, from a
    generator) and a one-channel controller X/Y; its roots are the closed-loop eigenvalues."""
    ad, bx = np.convolve(a, controller.den), np.convolve(b, controller.num[0])
    out = np.zeros(max(ad.size, bx.size))
    out[:ad.size] += ad
    out[:bx.size] += bx
    return out


def loop_radius(b, a, controller) -> float:
    """The largest closed-loop eigenvalue modulus (:func:`characteristic`)."""
    return float(np.max(np.abs(np.roots(characteristic(b, a, controller)))))


def reference_step(b, a, controller, n: int) -> np.ndarray:
    """The output of the loop u = K (r - y) after a unit step of r, n samples from rest: T = b X / (a Y + b X)."""
    return signal.lfilter(np.convolve(b, controller.num[0]), characteristic(b, a, controller), np.ones(n))


def bound(entry: dict, freq_hz) -> np.ndarray:
    """|1/W| of a specification file's ``[[hinf]]`` entry at ``freq_hz`` (Hz), from the file's own numbers:
    ``bound_db`` (a level, or breakpoints linear in log f and constant beyond the ends) or ``weight_tf`` (W(s))."""
    f = np.asarray(freq_hz, dtype=float)
    if "weight_tf" in entry:
        s = 2j * np.pi * f
        return np.abs(np.polyval(entry["weight_tf"]["den"], s) / np.polyval(entry["weight_tf"]["num"], s))
    db = entry["bound_db"]
    if np.isscalar(db):
        return np.full(f.shape, 10 ** (db / 20))
    knots = np.asarray(db, dtype=float)
    return 10 ** (np.interp(np.log10(f), np.log10(knots[:, 0]), knots[:, 1]) / 20)


def spec_entries(path: Path) -> dict:
    """The ``[[hinf]]`` entries of a specification file by name."""
    return {e["name"]: e for e in tomllib.loads(path.read_text())["hinf"]}
