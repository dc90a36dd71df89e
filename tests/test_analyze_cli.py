"""``frdsynth analyze`` on generated "measured" data with known truth (``_plants``): margins against
python-control's ``stability_margins`` on an FRD built independently (the CSV numbers times the controller
evaluated by python-control), stability statuses against the closed-loop eigenvalues of the discrete
models, strict JSON, figures.

The controller is a textbook lead with a roll-off pole, Tustin-discretised and prewarped at 300 Hz, its
gain putting |L| = 1 there for unit 1; with the opposite sign it destabilises the loop.
"""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
from click.testing import CliRunner

import _plants as P
from frdsynth.cli import main
from frdsynth.controller import Controller
from frdsynth.frd import FRD
from frdsynth.io.frd_files import write_npz

FREQ_HZ = P.grid("log", 2000)
FC_HZ, LEAD, ROLL_OFF = 300.0, 3.0, 5.0


def _lead() -> tuple[np.ndarray, np.ndarray]:
    """(den, num) in powers of z^-1 of k (1 + s/(wc/a)) / ((1 + s/(a wc)) (1 + s/(b wc))), unit |L| at wc."""
    wc = 2 * np.pi * FC_HZ
    c = wc / np.tan(wc * P.TS / 2)

    def first_order(w):  # (1 + s/w) (1 + z^-1) under Tustin
        return np.array([1 + c / w, 1 - c / w])

    num = np.convolve(first_order(wc / LEAD), [1.0, 1.0])
    den = np.convolve(first_order(wc * LEAD), first_order(wc * ROLL_OFF))
    num, den = num / den[0], den / den[0]
    zi = np.exp(-1j * wc * P.TS)
    K = np.polyval(num[::-1], zi) / np.polyval(den[::-1], zi)
    return den, num / abs(P.response(2, 0, np.array([FC_HZ]))[0] * K)


def _write_controller(path, den, nums, channels):
    path.write_text(json.dumps({"format": "frdsynth.controller/1", "Ts": P.TS, "den": [float(v) for v in den],
                                "num": [[float(v) for v in n] for n in nums], "channels": list(channels)}))
    return path


def _analyze(args, *, status=0):
    res = CliRunner().invoke(main, ["analyze", *[str(a) for a in args]])
    assert res.exit_code == status, (res.stdout, res.stderr)
    return res


def _strict(path):
    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")
    return json.loads(path.read_text(), parse_constant=refuse)


def _csv_response(path) -> np.ndarray:
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return data[:, 1] + 1j * data[:, 2]


# ---------------------------------------------------------------------------------------------- one channel
@pytest.fixture(scope="module")
def units(tmp_path_factory):
    d = tmp_path_factory.mktemp("units")
    return P.write_units(d / "clean", 2, FREQ_HZ, noise=0.0), P.write_units(d / "noisy", 2, FREQ_HZ)


def test_margins_as_python_control_and_stable_by_eigenvalues(units, tmp_path):
    files = units[0]
    den, num = _lead()
    ctrl = _write_controller(tmp_path / "lead.json", den, [num], ["motor"])
    out = tmp_path / "a.json"
    res = _analyze(["--frd", *files, "--controller", ctrl, "--json", out])
    assert P.closed_loop_radius(2, Controller.from_polynomials(den, num[None], P.TS)) < 1  # the truth
    rec = _strict(out)
    assert rec["format"] == "frdsynth.analysis/1" and rec["channels"] == ["motor"]
    assert [p["plant"] for p in rec["plants"]] == ["u1", "u2"]
    K = control.tf(num, den, P.TS)  # coefficients of z^-i are those of z^(q-i) over z^q
    omega = 2 * np.pi * FREQ_HZ
    Kz = np.array([K(z) for z in np.exp(1j * omega * P.TS)])
    for f, p in zip(files, rec["plants"]):
        L = _csv_response(f) * Kz
        gm, pm, sm, wpc, wgc, _ = control.stability_margins(control.frd(L, omega))
        assert p["gain_margin_db"] == pytest.approx(20 * np.log10(gm), abs=0.01)
        assert p["gain_margin_hz"] == pytest.approx(wpc / (2 * np.pi), rel=1e-3)
        assert p["phase_margin_deg"] == pytest.approx(pm, abs=0.01)
        assert p["phase_margin_hz"] == pytest.approx(wgc / (2 * np.pi), rel=1e-3)
        # python-control minimises |1 + L| on a spline through the samples; ours is the grid's minimum
        assert p["modulus_margin"] == pytest.approx(sm, rel=1e-4)
        assert p["peak_sensitivity_db"] == pytest.approx(-20 * np.log10(p["modulus_margin"]), abs=1e-9)
        assert len(p["gain_crossings"]) == 1 and p["crossover_hz"] == p["gain_crossings"][0]["freq_hz"]
        assert {c["freq_hz"] for c in p["phase_crossings"]} >= {p["gain_margin_hz"]}
        # the balanced disk margin by its definition (Seiler, Packard and Gahinet 2020) on the same points:
        # alpha = 1 / max |S - 1/2| (python-control's disk_margins takes no FRD)
        dist = np.abs(1 / (1 + L) - 0.5)
        assert p["disk_margin"] == pytest.approx(1 / dist.max(), rel=1e-9)
        assert p["disk_margin_hz"] == pytest.approx(FREQ_HZ[np.argmax(dist)], rel=1e-12)
        assert p["stability"] == {"motor": "passed"} and p["margins_are_stability_margins"] is True
    assert [(s["plant"], s["channels"], s["status"]) for s in rec["stability"]] == [
        ("u1", ["motor"], "passed"), ("u2", ["motor"], "passed")]
    ev = rec["stability"][0]["evidence"]
    assert ev["pole_count_used"] == 2 and ev["winding_numbers"] == [pytest.approx(0.0, abs=1e-6)]
    assert "declared" not in rec["stability"][0]["detail"] and "declared_poles_at_one" not in ev
    table = res.stdout.splitlines()
    assert table[0].startswith("plant") and "closed loop (motor)" in table[0]
    u1 = next(line for line in table if line.startswith("u1 "))
    assert u1.endswith("stable") and f"{rec['plants'][0]['phase_margin_deg']:.1f} @" in u1
    assert f"wrote {out}" in res.stdout


def test_unstable_loop_is_failed_and_its_margins_are_not_stability_margins(units, tmp_path):
    den, num = _lead()
    assert P.closed_loop_radius(2, Controller.from_polynomials(den, -num[None], P.TS)) > 1  # the truth
    ctrl = _write_controller(tmp_path / "flipped.json", den, [-num], ["motor"])
    out = tmp_path / "a.json"
    # a failed check exits 1, as in design; the table, the checks and the JSON are there all the same
    res = _analyze(["--frd", *units[1], "--controller", ctrl, "--json", out], status=1)
    assert res.stderr.startswith("frdsynth: error: the controller failed verification: stability u1 [motor] "
                                 "(winding number) (") and len(res.stderr.splitlines()) == 1
    rec = _strict(out)
    for p in rec["plants"]:
        assert p["stability"] == {"motor": "failed"} and p["margins_are_stability_margins"] is False
    assert all(s["status"] == "failed" and s["passed"] is False for s in rec["stability"])
    rows = [line for line in res.stdout.splitlines() if line.startswith(("u1 ", "u2 "))]
    assert len(rows) == 2 and all("UNSTABLE; loop unstable: these are no stability margins" in r for r in rows)
    assert "check: FAIL" in res.stdout and "an unstable closed loop" in res.stdout


def test_too_little_low_frequency_data_is_unverified(tmp_path):
    # one point below 4x the lowest frequency: the pole count at z = 1 cannot be read from the data
    freq = np.concatenate([[2.0], np.geomspace(30.0, P.NYQUIST_HZ, 1500)])
    files = P.write_units(tmp_path / "sparse", 2, freq)
    den, num = _lead()
    ctrl = _write_controller(tmp_path / "lead.json", den, [num], ["motor"])
    out = tmp_path / "a.json"
    res = _analyze(["--frd", *files, "--controller", ctrl, "--json", out], status=3)
    assert res.stderr.startswith("frdsynth: unverified: the controller could not be verified: stability u1 [motor]")
    rec = _strict(out)
    assert [p["stability"] for p in rec["plants"]] == [{"motor": "unverified"}] * 2
    assert all(p["margins_are_stability_margins"] is None for p in rec["plants"])
    assert "cannot tell the number of poles at z = 1" in rec["stability"][0]["detail"]
    assert "stability unverified: these may be no stability margins" in res.stdout


def test_state_space_controller_and_channels_by_name(units, tmp_path):
    """The controller file's state-space form gives the same analysis; channels are matched by name: a
    controller channel named otherwise than the data's is refused unless --map-channels maps it (and
    the mapping is said)."""
    den, num = _lead()
    poly = _write_controller(tmp_path / "poly.json", den, [num], ["motor"])
    A, B, C, D = Controller.from_polynomials(den, num[None], P.TS).ss()
    ss = tmp_path / "ss.json"
    ss.write_text(json.dumps({"format": "frdsynth.controller/1", "Ts": P.TS,
                              "drive": {"A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": D.tolist()}}))
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    _analyze(["--frd", *units[1], "--controller", poly, "--json", a])
    res = _analyze(["--frd", *units[1], "--controller", ss, "--json", b], status=2)
    assert res.stderr == ("frdsynth: error: the controller's channel 'drive' is none of the data's (motor); channels "
                          "are matched by name: map them with --map-channels (e.g. drive=motor) if that is what you "
                          "mean\n")
    assert not b.exists()
    res = _analyze(["--frd", *units[1], "--controller", ss, "--map-channels", "drive=motor", "--json", b])
    assert res.stdout.splitlines()[0] == "note: controller channels applied to the data's: drive -> motor"
    ra, rb = _strict(a), _strict(b)
    for pa, pb in zip(ra["plants"], rb["plants"]):
        assert pb["stability"] == pa["stability"] == {"motor": "passed"}
        for key in ("gain_margin_db", "phase_margin_deg", "disk_margin", "peak_sensitivity_db"):
            assert pb[key] == pytest.approx(pa[key], rel=1e-9)


def test_bad_inputs_in_one_line(units, tmp_path):
    den, num = _lead()
    two = _write_controller(tmp_path / "two.json", den, [num, num], ["vcm", "pzt"])
    res = _analyze(["--frd", *units[1], "--controller", two], status=2)
    assert res.stderr == ("frdsynth: error: the controller has 2 channel(s) (vcm, pzt), the data 1 (motor)\n")
    slow = tmp_path / "slow.json"
    slow.write_text(json.dumps({"format": "frdsynth.controller/1", "Ts": 2 * P.TS, "den": [1.0], "num": [[1.0]]}))
    res = _analyze(["--frd", *units[1], "--controller", slow, "--ts", P.TS], status=2)
    assert res.stderr == f"frdsynth: error: the controller's Ts {2 * P.TS:g} s differs from the data's {P.TS:g} s\n"
    res = _analyze(["--frd", units[1][0], units[1][0], "--controller", two], status=2)
    assert "the same file is given twice" in res.stderr and len(res.stderr.splitlines()) == 1
    one = _write_controller(tmp_path / "one.json", den, [num], ["motor"])
    for mapping, message in (("motor", "'motor' is not CTRL=DATA (e.g. vcm=motor)"),
                             ("vcm=motor", "the controller has no channel 'vcm' (it has motor)"),
                             ("motor=a,motor=b", "'motor=b' maps a channel a second time")):
        res = _analyze(["--frd", *units[1], "--controller", one, "--map-channels", mapping], status=2)
        assert res.stderr == f"frdsynth: error: --map-channels: {message}\n"


# ---------------------------------------------------------------------------------------------- two channels
def _dual_truth(den, num_vcm, gain_pzt) -> dict:
    """Largest closed-loop eigenvalue radius per unit and actuator subset, from the discrete models:
    vcm = the rigid-body stage, pzt = 0.2 x the stiff stage, K_pzt = gain_pzt (a constant)."""
    out = {}
    for u in range(len(P.UNITS)):
        Gv = control.ss(*P.discrete_ss(2, u), P.TS)
        Gp = 0.2 * control.ss(*P.discrete_ss(0, u), P.TS)
        Kv = control.ss(control.tf(num_vcm, den, P.TS))
        loops = {"vcm+pzt": Gv * Kv + Gp * gain_pzt, "vcm": Gv * Kv, "pzt": Gp * gain_pzt}
        out[f"u{u + 1}"] = {k: float(np.max(np.abs(control.feedback(L, 1).poles()))) for k, L in loops.items()}
    return out


@pytest.mark.parametrize("gain_pzt", [0.3, -4.0])
def test_two_channels_each_subset_against_eigenvalues(tmp_path, gain_pzt):
    resp = np.stack([np.stack([P.response(2, u, FREQ_HZ), 0.2 * P.response(0, u, FREQ_HZ)])
                     for u in range(len(P.UNITS))])
    data = tmp_path / "dual.npz"
    write_npz(FRD(2 * np.pi * FREQ_HZ, resp, P.TS, ("u1", "u2"), ("vcm", "pzt")), data)
    den, num = _lead()
    ctrl = _write_controller(tmp_path / "dual.json", den, [num, gain_pzt * den], ["vcm", "pzt"])
    out = tmp_path / "a.json"
    # an actuator alone that is unstable is a failed check too
    res = _analyze(["--frd", data, "--controller", ctrl, "--json", out], status=0 if gain_pzt > 0 else 1)
    truth = _dual_truth(den, num, gain_pzt)
    rec = _strict(out)
    expected_words = set()
    for p in rec["plants"]:
        assert list(p["stability"]) == ["vcm+pzt", "vcm", "pzt"]
        for subset, status in p["stability"].items():
            radius = truth[p["plant"]][subset]
            assert abs(radius - 1) > 1e-3  # the truth is clear-cut
            assert status == ("passed" if radius < 1 else "failed"), (p["plant"], subset, radius)
            expected_words.add(status)
    assert "closed loop (vcm+pzt, vcm alone, pzt alone)" in res.stdout.splitlines()[0]
    counts = {(s["plant"], tuple(s["channels"])): s["evidence"]["pole_count_used"] for s in rec["stability"]}
    assert counts[("u1", ("vcm", "pzt"))] == 2 and counts[("u1", ("vcm",))] == 2 and counts[("u1", ("pzt",))] == 0
    assert expected_words == ({"passed"} if gain_pzt > 0 else {"passed", "failed"})


# ---------------------------------------------------------------------------------------------- figures
def test_plots_png_and_svg(units, tmp_path):
    den, num = _lead()
    ctrl = _write_controller(tmp_path / "lead.json", den, [num], ["motor"])
    plots = tmp_path / "plots"
    res = _analyze(["--frd", *units[1], "--controller", ctrl, "--plots", plots])
    names = sorted(p.name for p in plots.iterdir())
    assert names == sorted(f"{n}.{s}" for n in ("loop_bode", "sensitivity", "nyquist") for s in ("png", "svg"))
    for n in ("loop_bode", "sensitivity", "nyquist"):
        assert (plots / f"{n}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert "<svg" in (plots / f"{n}.svg").read_text()[:2000]
    assert f"wrote 6 figures to {plots}" in res.stdout

