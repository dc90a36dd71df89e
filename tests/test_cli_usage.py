"""The command line as a new user meets it: usage errors and bad output paths in one line (exit 2) before
any work, option ranges, ``--version``, ``--quiet``, and help texts that agree with the presets.

The tests run as root, which may write into any directory whatever its mode bits: unwritable places are
therefore also ``/proc`` paths (no process creates files there) and paths below a regular file.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from frdsynth.cli import main
from frdsynth.errors import ValidationError
from frdsynth.hdd.presets import get_preset
from frdsynth.io.files import check_output_dir, check_output_file

TS = 1e-3
FREQ_HZ = np.geomspace(1.0, 500.0, 80)
SPEC = """
[design]
order = 3
iterations = 1

[[hinf]]
map = "S"
bound_db = 6

[spectra.d]
flat = 1.0

[[objective]]
map = "S"
spectrum = "d"
"""
PROC_OUT = "/proc/frdsynth-out"
needs_proc = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc")


def _plant_csv(path: Path) -> Path:
    """A damped resonance with one sample of delay (the toy of test_cli_errors)."""
    z = np.exp(2j * np.pi * FREQ_HZ * TS)
    w0 = 2 * np.pi * 60 * TS
    a1, a2 = -2 * 0.6 * np.cos(w0), 0.36
    G = 2.0 * (1 + a1 + a2) * z**-1 / (1 + a1 * z**-1 + a2 * z**-2)
    rows = "\n".join(f"{float(f)!r},{float(g.real)!r},{float(g.imag)!r}" for f, g in zip(FREQ_HZ, G))
    path.write_text("freq_hz,g_re,g_im\n" + rows + "\n")
    return path


@pytest.fixture
def inputs(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    ctrl = tmp_path / "ctrl.json"
    ctrl.write_text(json.dumps({"format": "frdsynth.controller/1", "Ts": TS, "den": [1.0, -0.5],
                                "num": [[0.2, 0.1]], "channels": ["g"]}))
    return {"frd": _plant_csv(tmp_path / "p1.csv"), "spec": spec, "ctrl": ctrl}


def _one_line(args, *, status: int = 2) -> str:
    """Run the CLI; exit ``status``, exactly one line on stderr and nothing on stdout; return the line."""
    res = CliRunner().invoke(main, [str(a) for a in args])
    assert res.exit_code == status, (res.stdout, res.stderr)
    assert res.stdout == "", res.stdout
    lines = res.stderr.splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("frdsynth: error: ")
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Any design, simulation or analysis is a test failure: paths must be refused before."""
    import importlib

    import frdsynth.hdd
    import frdsynth.workflow

    def fail(*args, **kwargs):
        raise AssertionError("work started before the output path was checked")

    # the module, not the function of the same name that frdsynth.hdd exports
    monkeypatch.setattr(importlib.import_module("frdsynth.hdd.design"), "design", fail)
    monkeypatch.setattr(frdsynth.workflow, "design_from_files", fail)
    monkeypatch.setattr(frdsynth.hdd, "simulate", fail)
    monkeypatch.setattr(frdsynth.hdd, "analyze", fail)


# ---------------------------------------------------------------------------------------------- A: the helpers
def test_check_output_dir(tmp_path):
    assert check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # nothing created
    assert check_output_dir(tmp_path) == tmp_path
    assert list(tmp_path.iterdir()) == []  # the probe is gone
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ValidationError, match=rf"^--out {f}: is an existing file, not a directory$"):
        check_output_dir(f)
    with pytest.raises(ValidationError, match=rf"^--plots {f / 'sub'}: {f} is a file, not a directory$"):
        check_output_dir(f / "sub", "--plots")


@needs_proc
def test_check_output_paths_in_proc():
    with pytest.raises(ValidationError, match=rf"^--out {PROC_OUT}: cannot create a directory in /proc"):
        check_output_dir(PROC_OUT)
    with pytest.raises(ValidationError,
                       match=r"^--json /proc/x\.json: cannot write in /proc \(it takes no new files\)$"):
        check_output_file("/proc/x.json", "--json")


def test_check_output_file(tmp_path):
    assert check_output_file(tmp_path / "sub" / "a.json", "--json") == tmp_path / "sub" / "a.json"
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValidationError, match=rf"^--json {tmp_path}: is a directory, not a file$"):
        check_output_file(tmp_path, "--json")
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ValidationError, match=r"file is a file, not a directory$"):
        check_output_file(f / "a.json", "--json")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_directory(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(ValidationError, match=r"cannot write in .*ro \(Permission denied\)"):
            check_output_dir(ro)
        with pytest.raises(ValidationError, match=r"cannot create a directory in .*ro \(Permission denied\)"):
            check_output_dir(ro / "out")
    finally:
        ro.chmod(0o755)


def test_unwritable_directory_as_root_sees_it(tmp_path, monkeypatch):
    """What a read-only directory does to a user who is not root, simulated: the probe is refused."""
    import errno

    from frdsynth.io import files

    def refuse(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(files.tempfile, "mkstemp", refuse)
    monkeypatch.setattr(files.tempfile, "mkdtemp", refuse)
    with pytest.raises(ValidationError, match=rf"^--out {tmp_path}: cannot write in {tmp_path} \(Permission denied\)$"):
        check_output_dir(tmp_path)
    with pytest.raises(ValidationError, match=r"cannot create a directory in .* \(Permission denied\)$"):
        check_output_dir(tmp_path / "new")
    msg = _one_line(["hdd", "analyze", "--json", tmp_path / "a.json"])
    assert msg == f"frdsynth: error: --json {tmp_path / 'a.json'}: cannot write in {tmp_path} (Permission denied)"


# ---------------------------------------------------------------------------------------------- A: every command
def _bad_dirs(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    bad = [(f, "is an existing file, not a directory"), (f / "sub", "a_file is a file, not a directory")]
    if os.path.isdir("/proc/self"):
        bad.append((Path(PROC_OUT), "cannot create a directory in /proc"))
    return bad


def test_design_refuses_bad_out_before_work(inputs, tmp_path, no_work):
    for out, why in _bad_dirs(tmp_path):
        msg = _one_line(["design", "--frd", inputs["frd"], "--spec", inputs["spec"], "--ts", TS, "--out", out])
        assert msg.startswith(f"frdsynth: error: --out {out}: ") and why in msg


def test_hdd_design_refuses_bad_out_before_work(tmp_path, no_work):
    for out, why in _bad_dirs(tmp_path):
        assert why in _one_line(["hdd", "design", "--out", out])


def test_hdd_simulate_and_analyze_refuse_bad_outputs(tmp_path, no_work):
    for out, why in _bad_dirs(tmp_path):
        msg = _one_line(["hdd", "simulate", "--plots", out])
        assert msg.startswith(f"frdsynth: error: --plots {out}: ") and why in msg
    assert f"--json {tmp_path}: is a directory, not a file" in _one_line(["hdd", "simulate", "--json", tmp_path])
    assert f"--json {tmp_path}: is a directory" in _one_line(["hdd", "analyze", "--json", tmp_path])
    below_file = tmp_path / "a_file" / "x.json"
    assert "a_file is a file, not a directory" in _one_line(["hdd", "analyze", "--json", below_file])


@needs_proc
def test_json_in_proc_refused(tmp_path, no_work):
    assert "cannot write in /proc" in _one_line(["hdd", "analyze", "--json", "/proc/frdsynth.json"])
    assert "cannot write in /proc" in _one_line(["hdd", "simulate", "--json", "/proc/frdsynth.json"])


def test_export_refuses_bad_outputs(inputs, tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    for target in ("c", "mat", "sos"):
        msg = _one_line(["export", inputs["ctrl"], "--to", target, "--out", f / "ctrl"])
        assert f"--out {f / 'ctrl'}: {f} is a file, not a directory" in msg
    assert "is a directory" in _one_line(["export", inputs["ctrl"], "--to", "json", "--out", tmp_path])


@needs_proc
def test_export_refuses_unwritable_default_next_to_controller():
    # checked before the controller is read: /proc/version is no controller, but the error is the path
    msg = _one_line(["export", "/proc/version", "--to", "c"])
    assert msg == "frdsynth: error: default output file /proc/version.h: cannot write in /proc (it takes no new files)"
    msg = _one_line(["export", "/proc/version", "--to", "mat"])
    assert "default output file /proc/version.mat: cannot write in /proc" in msg


def test_report_refuses_file_and_missing_directory(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    assert "is a file" in _one_line(["report", f])
    assert "does not exist" in _one_line(["report", tmp_path / "none"])


# ---------------------------------------------------------------------------------------------- C: options, usage
@pytest.mark.parametrize("option, value, message", [
    ("--order", "0", "--order must be a positive integer (got 0)"),
    ("--iterations", "-1", "--iterations must be a non-negative integer (got -1)"),
    ("--design-points", "0", "--design-points must be an integer >= 10 (got 0)"),
    ("--design-points", "9", "--design-points must be an integer >= 10 (got 9)"),
    ("--order", "two", "--order must be a positive integer (got two)"),
])
def test_design_option_ranges_in_one_line(inputs, tmp_path, option, value, message):
    out = tmp_path / "out"
    msg = _one_line(["design", "--frd", inputs["frd"], "--spec", inputs["spec"], "--ts", TS, "--out", out,
                     option, value])
    assert msg == f"frdsynth: error: {message} (see 'frdsynth design --help')"
    assert not out.exists()


@pytest.mark.parametrize("option, value, message", [
    ("--order", "0", "--order must be a positive integer (got 0)"),
    ("--points", "5", "--points must be an integer >= 10 (got 5)"),
    ("--iterations", "-1", "--iterations must be a non-negative integer (got -1)"),
])
def test_hdd_design_option_ranges_in_one_line(tmp_path, no_work, option, value, message):
    msg = _one_line(["hdd", "design", "--out", tmp_path / "out", option, value])
    assert msg == f"frdsynth: error: {message} (see 'frdsynth hdd design --help')"


@pytest.mark.parametrize("args, message", [
    (["--bogus"], "No such option '--bogus' (see 'frdsynth --help')"),
    (["nosuch"], "No such command 'nosuch' (see 'frdsynth --help')"),
    (["hdd", "nosuch"], "No such command 'nosuch' (see 'frdsynth hdd --help')"),
    (["design"], "Missing option '--frd' (see 'frdsynth design --help')"),
    (["hdd", "design", "--preset", "fast"],
     "Invalid value for '--preset': 'fast' is not one of 'best', 'paper', 'learning' (see 'frdsynth hdd design --help')"),
    (["export"], "Missing argument 'CONTROLLER' (see 'frdsynth export --help')"),
    (["analyze", "--frd", "x.csv"], "Missing option '--controller' (see 'frdsynth analyze --help')"),
])
def test_usage_errors_in_one_line(args, message):
    assert _one_line(args) == f"frdsynth: error: {message}"


def test_version_from_the_console_script():
    exe = shutil.which("frdsynth", path=str(Path(sys.executable).parent)) or shutil.which("frdsynth")
    if exe is None:
        pytest.skip("the console script is not installed")
    res = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0 and res.stdout == f"frdsynth {version('frdsynth')}\n", res
    res = subprocess.run([exe, "design", "--order", "0", "--frd", "x.csv", "--spec", "s.toml"],
                         capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr == ("frdsynth: error: --order must be a positive integer (got 0) "
                          "(see 'frdsynth design --help')\n")


# what `frdsynth --version` and `--help` must not import: each takes a large part of a second or more (NumPy
# and SciPy included: the package's modules import them, the commands import those modules when they run)
HEAVY = ("numpy", "scipy", "matplotlib", "dask", "distributed", "pyarrow", "numba", "h5py", "control", "clarabel")


def test_importing_the_cli_imports_no_heavy_module():
    """The command line imports what a command needs when it runs: ``import frdsynth.cli`` (which
    ``--version`` and every ``--help`` do) pulls in none of :data:`HEAVY` (a property, not a timing)."""
    res = subprocess.run([sys.executable, "-X", "importtime", "-c", "import frdsynth.cli"], capture_output=True,
                         text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    imported = {line.rsplit("|", 1)[1].strip() for line in res.stderr.splitlines() if line.startswith("import time:")}
    assert "frdsynth.cli.design_commands" in imported and "click" in imported  # the parse is what it claims
    assert sorted(m for m in imported if m.split(".")[0] in HEAVY) == []
    # and the package's own names are still there, on first use
    res = subprocess.run([sys.executable, "-c", "import sys, frdsynth; frdsynth.FRD; print('numpy' in sys.modules)"],
                         capture_output=True, text=True, timeout=120, check=False)
    assert res.stdout == "True\n", res.stderr


def test_quiet_keeps_results_only(inputs, tmp_path):
    args = ["design", "--frd", inputs["frd"], "--spec", inputs["spec"], "--ts", TS, "--solver", "clarabel",
            "--no-report"]
    loud = CliRunner().invoke(main, [str(a) for a in args + ["--out", tmp_path / "a"]])
    quiet = CliRunner().invoke(main, ["-q", *[str(a) for a in args + ["--out", tmp_path / "b"]]])
    assert loud.exit_code == 0 and quiet.exit_code == 0, (loud.output, quiet.output)
    assert any(line.startswith("design:") for line in loud.stdout.splitlines())
    assert any(line.startswith("check:") for line in loud.stdout.splitlines())
    wrote = [line for line in quiet.stdout.splitlines()]
    assert wrote and all(line.startswith("wrote ") for line in wrote), quiet.stdout
    assert wrote == [line.replace(str(tmp_path / "a"), str(tmp_path / "b"))
                     for line in loud.stdout.splitlines() if line.startswith("wrote ")]
    assert (tmp_path / "b" / "controller.json").exists()


# ---------------------------------------------------------------------------------------------- C: help texts
def _help(*args) -> str:
    res = CliRunner().invoke(main, [*args, "--help"], terminal_width=200)
    assert res.exit_code == 0, res.output
    return " ".join(res.output.split())


def test_hdd_design_help_agrees_with_the_presets():
    best, paper, learning = get_preset("best"), get_preset("paper"), get_preset("learning")
    text = _help("hdd", "design")
    assert f"best {best.order}, paper {paper.order}, learning {learning.order}" in text
    assert f"best {best.iterations}, paper {paper.iterations}, learning {learning.iterations}" in text
    assert f"best at order {learning.order}" in text
    assert not best.integrator and not paper.integrator
    assert "preset's: none" in text and "integrator)" not in text
    assert f"order {best.order}, {best.iterations} H2 steps, no integrator" in text
    assert f"order {paper.order}, {paper.iterations} H2 steps, no integrator" in text
    assert "x>=1" in text and "x>=10" in text and "x>=0" in text


def test_design_help_states_ranges_and_defaults():
    text = _help("design")
    assert "x>=10" in text and "a quarter of them" in text and "else 8" in text and "else 2" in text


def test_every_command_has_help():
    for args in ([], ["hdd"], ["hdd", "design"], ["hdd", "simulate"], ["hdd", "analyze"], ["design"], ["export"],
                 ["report"], ["analyze"]):
        assert "Usage:" in _help(*args)
    assert "-q, --quiet" in _help()


def test_say_under_quiet_keeps_results_and_the_closing_table(capsys):
    import click

    from frdsynth.cli.app import _QUIET, say

    lines = ["design: 2 plants", "check: pass  stability", "note: results/controller.json is from an earlier run",
             "", "case temp", "   1   25", "worst: 3σ(y_c) = 7.1 % Tp", "wrote results/controller.json"]
    with click.Context(main) as ctx:
        ctx.meta[_QUIET] = True
        for line in lines:
            say(line)
        say("iteration 3", result=False)
        say("a result", result=True)
    assert capsys.readouterr().out.splitlines() == lines[2:] + ["a result"]
    for line in lines:  # outside a command every line prints
        say(line)
    assert capsys.readouterr().out.splitlines() == lines
