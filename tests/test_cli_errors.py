"""Bad input and failed designs at the command line: one line on stderr naming the file and line, column
or field; exit status 2 for bad input, 1 for infeasible, solver or verification failures; no traceback;
and never a ``controller.json`` in the output directory.

The FRD files are small (one plant per file, one channel ``g``, 80 frequencies at Ts = 1 ms) and written
into ``tmp_path``; the plant is a stable, well-damped second-order system that a low-order controller
handles easily, so that every case fails for the reason it is meant to and for no other.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from frdsynth.cli import main
from frdsynth.errors import SolverError
from frdsynth.io.frd_files import read_frd
from frdsynth.solvers.base import SolverSettings
from frdsynth.verify import Check, CheckStatus, Verification, verify_design
from frdsynth.workflow import design_from_files

TS = 1e-3
# log-spaced from 1 Hz, so that the lowest decade shows the plant's pole count at z = 1 (none); the last
# point is the Nyquist frequency
FREQ_HZ = np.geomspace(1.0, 500.0, 80)

GOOD_SPEC = """
[design]
order = 3
iterations = 1

[[hinf]]
name = "peak |S|"
map = "S"
bound_db = 6

[spectra.d]
flat = 1.0

[[objective]]
map = "S"
spectrum = "d"
"""


def _plant(gain: float, f0: float) -> np.ndarray:
    """A discrete toy: a damped resonance at ``f0`` Hz with one sample of delay, evaluated on the circle."""
    z = np.exp(2j * np.pi * FREQ_HZ * TS)
    w0 = 2 * np.pi * f0 * TS
    a1, a2 = -2 * 0.6 * np.cos(w0), 0.36
    return gain * (1 + a1 + a2) * z**-1 / (1 + a1 * z**-1 + a2 * z**-2)


def _write_frd(path: Path, G, *, freq=FREQ_HZ, channel="g", header=None, rows=None) -> Path:
    header = header or f"freq_hz,{channel}_re,{channel}_im"
    rows = rows if rows is not None else [f"{float(f)!r},{float(g.real)!r},{float(g.imag)!r}" for f, g in zip(freq, G)]
    path.write_text("# toy plant\n" + header + "\n" + "\n".join(rows) + "\n")
    return path


@pytest.fixture
def files(tmp_path):
    return [_write_frd(tmp_path / f"p{i + 1}.csv", _plant(g, f)) for i, (g, f) in enumerate([(2.0, 60), (2.4, 70)])]


@pytest.fixture
def spec(tmp_path):
    p = tmp_path / "spec.toml"
    p.write_text(GOOD_SPEC)
    return p


def _spec(tmp_path, text: str) -> Path:
    p = tmp_path / "bad_spec.toml"
    p.write_text(text)
    return p


def _run(args, out: Path | None, *, status: int):
    """Invoke the CLI; check status, one stderr line, no traceback, no controller.json; return stderr."""
    res = CliRunner().invoke(main, args)
    assert res.exit_code == status, (res.stdout, res.stderr)
    assert "Traceback" not in res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("frdsynth: error: ")
    if out is not None:
        assert not (out / "controller.json").exists()
    return lines[0]


def _design(files, spec, out, *extra):
    return ["design", *[a for f in files for a in ("--frd", str(f))], "--spec", str(spec), "--ts", str(TS),
            "--out", str(out), "--solver", "clarabel", "--no-report", *extra]


# ---------------------------------------------------------------------------------------------- baseline
def test_good_input_designs(files, spec, tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(main, _design(files, spec, out))
    assert res.exit_code == 0, (res.stdout, res.stderr)
    assert (out / "controller.json").exists() and "check: pass" in res.stdout


# ---------------------------------------------------------------------------------------------- bad FRD files
def _rows(G, freq=FREQ_HZ):
    return [f"{float(f)!r},{float(g.real)!r},{float(g.imag)!r}" for f, g in zip(freq, G)]


def test_nan_in_frd(files, spec, tmp_path):
    rows = _rows(_plant(2.0, 60))
    rows[9] = rows[9].rsplit(",", 1)[0] + ",nan"
    bad = _write_frd(tmp_path / "nan.csv", None, rows=rows)
    out = tmp_path / "out"
    msg = _run(_design([files[0], bad], spec, out), out, status=2)
    # line 1 is the comment, line 2 the header: data row 10 is line 12
    assert f"{bad}, line 12, column 3 'g_im': NaN or inf" in msg
    assert not out.exists()


def test_frequencies_not_increasing(spec, tmp_path):
    freq = FREQ_HZ.copy()
    freq[[20, 21]] = freq[[21, 20]]
    bad = _write_frd(tmp_path / "swap.csv", _plant(2.0, 60), freq=freq)
    out = tmp_path / "out"
    msg = _run(_design([bad], spec, out), out, status=2)
    assert f"{bad}, line 24: frequencies not strictly increasing" in msg


def test_above_nyquist(spec, tmp_path):
    freq = np.linspace(2.0, 520.0, FREQ_HZ.size)
    bad = _write_frd(tmp_path / "nyq.csv", _plant(2.0, 60), freq=freq)
    out = tmp_path / "out"
    msg = _run(_design([bad], spec, out), out, status=2)
    k = int(np.argmax(freq > 500.0))
    assert f"{bad}, line {k + 3}: frequency" in msg and "above the Nyquist frequency 500 Hz" in msg


def test_inconsistent_channels(files, spec, tmp_path):
    other = _write_frd(tmp_path / "other.csv", _plant(2.0, 60), channel="h")
    out = tmp_path / "out"
    msg = _run(_design([files[0], other], spec, out), out, status=2)
    assert f"{other}: channels (h) differ from those of {files[0]} (g)" in msg


def test_inconsistent_grid_size(files, spec, tmp_path):
    short = _write_frd(tmp_path / "short.csv", None, rows=_rows(_plant(2.0, 60))[:-5])
    out = tmp_path / "out"
    msg = _run(_design([files[0], short], spec, out), out, status=2)
    assert f"{short}: 75 frequencies, but {files[0]} has 80; grids must be equal" in msg


def test_missing_column(spec, tmp_path):
    rows = [f"{float(f)!r},{float(g.real)!r}" for f, g in zip(FREQ_HZ, _plant(2.0, 60))]
    bad = _write_frd(tmp_path / "half.csv", None, header="freq_hz,g_re", rows=rows)
    out = tmp_path / "out"
    msg = _run(_design([bad], spec, out), out, status=2)
    assert f"{bad}: column 2 'g_re' has no matching column 'g_im'" in msg


def test_short_row(spec, tmp_path):
    rows = _rows(_plant(2.0, 60))
    rows[4] = rows[4].rsplit(",", 1)[0]
    bad = _write_frd(tmp_path / "row.csv", None, rows=rows)
    out = tmp_path / "out"
    msg = _run(_design([bad], spec, out), out, status=2)
    assert f"{bad}, line 7: 2 values, the header (line 2) has 3 columns" in msg


def test_unknown_unit(spec, tmp_path):
    bad = _write_frd(tmp_path / "unit.csv", _plant(2.0, 60), header="freq_hz,g_re,g_imag")
    out = tmp_path / "out"
    msg = _run(_design([bad], spec, out), out, status=2)
    assert f"{bad}: column 3 'g_imag' has no known unit suffix" in msg


def test_missing_ts(files, spec, tmp_path):
    out = tmp_path / "out"
    args = _design(files, spec, out)
    i = args.index("--ts")
    msg = _run(args[:i] + args[i + 2:], out, status=2)
    assert msg == f"frdsynth: error: {files[0]}: a CSV file holds no sampling time: give it with --ts SECONDS (Ts= in Python)"


# ---------------------------------------------------------------------------------------------- bad specs
def test_unknown_channel(files, tmp_path):
    bad = _spec(tmp_path, GOOD_SPEC + '\n[[hinf]]\nmap = "U"\nchannel = "pzt"\nbound_db = 20\n')
    out = tmp_path / "out"
    msg = _run(_design(files, bad, out), out, status=2)
    assert "Hinf U_pzt: unknown channel 'pzt'; the data has g" in msg


def test_unknown_weight_key(files, tmp_path):
    bad = _spec(tmp_path, GOOD_SPEC.replace("bound_db = 6", "bound_db = 6\nbound = 2"))
    out = tmp_path / "out"
    msg = _run(_design(files, bad, out), out, status=2)
    assert f"{bad}: [[hinf]] #1: unknown key 'bound'" in msg


def test_unknown_spectrum(files, tmp_path):
    bad = _spec(tmp_path, GOOD_SPEC.replace('spectrum = "d"', 'spectrum = "vibration"'))
    out = tmp_path / "out"
    msg = _run(_design(files, bad, out), out, status=2)
    assert "S·vibration: unknown disturbance spectrum 'vibration' (known: d)" in msg


def test_not_toml(files, tmp_path):
    bad = _spec(tmp_path, "[design\norder = 3\n")
    out = tmp_path / "out"
    msg = _run(_design(files, bad, out), out, status=2)
    assert f"{bad}: not valid TOML" in msg and "line 1" in msg


def test_order_below_fixed_factors(files, tmp_path):
    bad = _spec(tmp_path, GOOD_SPEC.replace("order = 3", "order = 3\nintegrator = true"))
    out = tmp_path / "out"
    msg = _run(_design(files, bad, out, "--order", "1"), out, status=2)
    assert "order 1 is not above the fixed denominator factor's degree 1" in msg


# ---------------------------------------------------------------------------------------------- failures
def test_infeasible(files, tmp_path):
    bad = _spec(tmp_path, GOOD_SPEC.replace("bound_db = 6", "bound_db = -40").replace('"peak |S|"', '"tiny S"'))
    out = tmp_path / "out"
    msg = _run(_design(files, bad, out), out, status=1)
    assert "infeasible" in msg and "constraint group 'tiny S'" in msg
    assert " Hz" in msg and "tightest at" in msg
    assert not out.exists()


def test_solver_failure_names_solver_and_status(files, spec):
    with pytest.raises(SolverError) as err:
        design_from_files([str(f) for f in files], spec, Ts=TS, solver="clarabel",
                          settings=SolverSettings(max_iter=1))
    msg = str(err.value)
    assert "solver 'clarabel'" in msg and "status 'iteration limit'" in msg
    assert "\n" not in msg


def test_unstable_controller_fails_verification(files, spec):
    md = design_from_files([str(f) for f in files], spec, Ts=TS, solver="clarabel")
    assert md.verification.passed
    param = md.synthesis.param
    # flip the sign of the controller: positive feedback around a stable plant with a DC gain of 2
    theta = md.synthesis.theta.copy()
    theta[param.x_slice(0)] *= -1
    dense = read_frd([str(f) for f in files], Ts=TS)
    ver = verify_design(theta, md.synthesis.spec, param, frd=dense, design_omega=md.synthesis.design_omega)
    assert ver.status is CheckStatus.FAILED
    assert [c.status for c in ver.checks if "winding number" in c.name] == [CheckStatus.FAILED]


def test_verification_failure_at_cli(files, spec, tmp_path, monkeypatch):
    import frdsynth.pipeline as wf

    def failing(*args, **kwargs):
        return Verification((Check("stability [g] (winding number)", False, "winding numbers [1.0]"),))

    monkeypatch.setattr(wf, "verify_design", failing)
    out = tmp_path / "out"
    msg = _run(_design(files, spec, out), out, status=1)
    assert "the design failed verification: stability [g] (winding number) (winding numbers [1.0])" in msg
    # kept for inspection under a name nobody mistakes for a verified controller
    assert (out / "controller.unverified.json").exists() and (out / "metrics.json").exists()


@pytest.mark.parametrize("status, word", [(CheckStatus.FAILED, "FAILED"), (CheckStatus.UNVERIFIED, "UNVERIFIED")])
def test_a_design_that_is_not_verified_has_its_report(files, spec, tmp_path, monkeypatch, status, word):
    """The README promises a report for every design: a failed or unverified one writes it too (its banner
    says so), then exits 1 or 3."""
    import frdsynth.pipeline as wf

    check = Check("stability [g] (winding number)", status, "made up by the test")
    monkeypatch.setattr(wf, "verify_design", lambda *a, **k: Verification((check,)))
    out = tmp_path / "out"
    args = [a for a in _design(files, spec, out) if a != "--no-report"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == (1 if status is CheckStatus.FAILED else 3), (res.stdout, res.stderr)
    assert len(res.stderr.splitlines()) == 1 and "Traceback" not in res.stdout + res.stderr
    assert f"wrote {out / 'controller.unverified.json'} (not verified: kept for inspection)" in res.stdout
    assert f"wrote {out / 'report.html'}" in res.stdout
    page = (out / "report.html").read_text()
    assert f'<div class="banner bad">{word}: 1 of 1 checks' in page
    assert not (out / "controller.json").exists()


def test_periodic_is_checked_before_any_design_work(files, spec, tmp_path, monkeypatch):
    import frdsynth.workflow as wf

    def fail(*args, **kwargs):
        raise AssertionError("design work started before --periodic was checked")

    monkeypatch.setattr(wf, "design", fail)
    out = tmp_path / "out"
    # Ts = 1 ms: a 3-sample period has one harmonic (333 Hz) below the Nyquist frequency
    msg = _run(_design(files, spec, out, "--periodic", "3"), out, status=2)
    assert msg == ("frdsynth: error: --periodic 3: only harmonic 1 (333.3 Hz) of a 3-sample period lies in the "
                   "measured band 1-500 Hz; a learning table needs at least 2 (a longer period has more)")
    msg = _run(_design(files, spec, out, "--periodic", "50", "--harmonics", "1-5,30"), out, status=2)
    assert msg == ("frdsynth: error: --harmonics: harmonic 30 is above 24, the highest of a 50-sample period "
                   "(h < period / 2)")
    # 1 Hz is the lowest measured frequency: harmonic 1 of 2000 samples (0.5 Hz) lies below it
    msg = _run(_design(files, spec, out, "--periodic", "2000", "--harmonics", "1,4"), out, status=2)
    assert msg == ("frdsynth: error: --harmonics: harmonic(s) 1 of a 2000-sample period lie outside the measured "
                   "band 1-500 Hz")
    assert not out.exists()


def test_initial_controller_channels_by_name(files, spec, tmp_path):
    ctrl = tmp_path / "k0.json"
    ctrl.write_text(json.dumps({"format": "frdsynth.controller/1", "Ts": TS, "den": [1.0, -0.5],
                                "num": [[0.05, 0.0]], "channels": ["motor"]}))
    out = tmp_path / "out"
    msg = _run(_design(files, spec, out, "--initial", str(ctrl)), out, status=2)
    assert msg == ("frdsynth: error: the controller's channel 'motor' is none of the data's (g); channels are "
                   "matched by name: map them with --map-channels (e.g. motor=g) if that is what you mean")
    msg = _run(_design(files, spec, out, "--map-channels", "motor=g"), out, status=2)
    assert msg == "frdsynth: error: --map-channels maps the channels of the --initial controller: give --initial too"
    res = CliRunner().invoke(main, _design(files, spec, out, "--initial", str(ctrl), "--map-channels", "motor=g"))
    # mapped, the controller starts the design (whose verification on these 80 points is not the point here)
    assert res.exit_code in (0, 3), (res.stdout, res.stderr)
    assert "note: controller channels applied to the data's: motor -> g" in res.stdout
    assert json.loads((out / "metrics.json").read_text())["settings"]["initial"] == "given"


def test_missing_files(spec, tmp_path):
    out = tmp_path / "out"
    msg = _run(_design([tmp_path / "none.csv"], spec, out), out, status=2)
    assert f"{tmp_path / 'none.csv'}: no such file" in msg
    msg = _run(_design([tmp_path / "data.xlsx"], spec, out), out, status=2)
    assert "cannot tell the format from the suffix '.xlsx'" in msg


# ---------------------------------------------------------------------------------------------- hdd design
def test_hdd_bad_order(tmp_path):
    out = tmp_path / "out"
    msg = _run(["hdd", "design", "--order", "0", "--out", str(out)], out, status=2)
    assert "--order must be a positive integer (got 0)" in msg


def test_hdd_bad_spec(tmp_path):
    bad = _spec(tmp_path, GOOD_SPEC.replace("[design]", "[design]\nsolvr = 'ipm'"))
    out = tmp_path / "out"
    msg = _run(["hdd", "design", "--spec", str(bad), "--out", str(out)], out, status=2)
    assert f"{bad}: [design]: unknown key 'solvr'" in msg
    msg = _run(["hdd", "design", "--spec", str(tmp_path / "nope.toml"), "--out", str(out)], out, status=2)
    assert "no such specification file" in msg


# ---------------------------------------------------------------------------------------------- unreadable inputs
def test_files_that_are_not_what_their_suffix_says(files, spec, tmp_path):
    out = tmp_path / "out"
    text_mat = tmp_path / "plant.mat"
    text_mat.write_text("freq_hz,g_re,g_im\n1,2,3\n2,3,4\n")  # was: internal error: IndexError
    msg = _run(_design([text_mat], spec, out), out, status=2)
    assert f"{text_mat}: not a readable MAT-file: no MATLAB header, and it looks like a text file" in msg
    text_npz = tmp_path / "plant.npz"
    text_npz.write_text("freq_hz,g_re,g_im\n1,2,3\n")
    msg = _run(_design([text_npz], spec, out), out, status=2)
    assert f"{text_npz}: not a NumPy .npz archive" in msg
    binary = tmp_path / "plant.csv"
    binary.write_bytes(bytes(range(256)))
    msg = _run(_design([binary], spec, out), out, status=2)
    assert f"{binary}: not a text file" in msg or f"{binary}: not a UTF-8 text file" in msg
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    msg = _run(_design([files[0], folder], spec, out), out, status=2)
    assert f"{folder}: is a directory, not a CSV file" in msg
    assert not out.exists()


def test_same_file_twice_at_cli(files, spec, tmp_path):
    out = tmp_path / "out"
    msg = _run(_design([files[0], files[1], files[0]], spec, out), out, status=2)
    assert msg == f"frdsynth: error: {files[0]}: the same file is given twice; each plant's data once"


def test_semicolon_csv_at_cli(spec, tmp_path):
    rows = [r.replace(",", ";") for r in _rows(_plant(2.0, 60))]
    bad = _write_frd(tmp_path / "eu.csv", None, header="freq_hz;g_re;g_im", rows=rows)
    out = tmp_path / "out"
    msg = _run(_design([bad], spec, out), out, status=2)
    assert msg == (f"frdsynth: error: {bad}, line 2: fields are separated by commas (or tabs); this file seems to "
                   "use ';' (a European-locale export?)")
