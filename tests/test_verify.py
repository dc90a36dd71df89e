"""Verification that cannot be fooled: the pole count at z = 1 from the data, independent and fine enough
verification grids, and failures that are failures. Truth is the closed-loop eigenvalues (and a dense
|S|) of the generating models in ``_plants.py``, never the package's own checks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import _plants as P
from frdsynth.cli import main
from frdsynth.io.controller_json import load_controller
from frdsynth.io.frd_files import read_frd
from frdsynth.parametrization import Parametrization
from frdsynth.spec import HinfConstraint, Spec, Weight
from frdsynth.synthesis import synthesize
from frdsynth.verify import (CheckKind, CheckStatus, PoleEstimate, estimate_poles_at_one, independent_points,
                             verify_design)
from frdsynth.verify.poles import ChannelPoles
from frdsynth.workflow import subsample

def _spec(tmp_path, *, poles: int, order: int = 6, extra: str = "", iterations: int = 1,
          margin: float = 0.01) -> str:
    p = tmp_path / f"spec_{poles}_{order}_{iterations}_{margin}.toml"
    p.write_text(P.stage_spec(poles, order=order, iterations=iterations, margin=margin) + extra)
    return str(p)


def _design(files, spec, out, *more):
    args = ["design", *[a for f in files for a in ("--frd", str(f))], "--spec", spec, "--ts", str(P.TS),
            "--out", str(out), "--no-report", *more]
    return CliRunner().invoke(main, args)


# ------------------------------------------------------------------ the pole count from the data
@pytest.mark.parametrize("grid", ["log", "lin"])
@pytest.mark.parametrize("kind", [0, 1, 2])
def test_pole_count_is_read_from_noisy_data(tmp_path, kind, grid):
    files = P.write_units(tmp_path, kind, P.grid(grid, 1500), noise=0.01)
    est = estimate_poles_at_one(read_frd(files, Ts=P.TS))
    assert est.count() == kind, est.describe()


def test_pole_count_undetermined_when_the_data_cannot_tell(tmp_path):
    # the stiff stage measured only from 150 Hz: its 200 Hz suspension mode (second order) sits in the lowest
    # points, where no first-order corner of any count fits them within the noise
    files = P.write_units(tmp_path / "mode", 0, np.geomspace(150.0, P.NYQUIST_HZ, 400))
    est = estimate_poles_at_one(read_frd(files, Ts=P.TS))
    assert est.count() is None and "no low-order model fits the lowest frequencies" in est.reason(), est.reason()
    # a slope in between (-30 dB/decade, as a fractional 1/(j omega)^1.5 shows it): no whole count fits
    from frdsynth.frd import FRD

    om = 2 * np.pi * np.geomspace(5.0, P.NYQUIST_HZ, 300)
    est = estimate_poles_at_one(FRD(om, (1j * om) ** -1.5, P.TS))
    assert est.count() is None and ("no low-order model fits" in est.reason() or "fit comparably" in est.reason()), \
        est.reason()
    # two low-frequency points only
    files = P.write_units(tmp_path / "few", 2, np.concatenate([[5.0, 7.0], np.linspace(100, P.NYQUIST_HZ, 300)]))
    est = estimate_poles_at_one(read_frd(files, Ts=P.TS))
    assert est.count() is None and "too few" in est.reason()


def _low_frequency_plant(r: int, corner: float, f: np.ndarray, *, noise: float, seed: int, with_std: bool):
    """c / (s^r (1 + s/w_c)) with the corner at ``corner`` times the lowest frequency (a stable low-pass plant
    for r = 0, an integrator or a rigid body with a corner above them), sampled at f (Hz) with complex noise
    of relative size ``noise`` (and its std when ``with_std``)."""
    from frdsynth.frd import FRD

    rng = np.random.default_rng(seed)
    s = 2j * np.pi * f
    G = (2 * np.pi * f[0]) ** r / (s**r * (1 + s / (2 * np.pi * corner * f[0])))
    std = noise * np.abs(G)
    G = G + std / np.sqrt(2) * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    return FRD(2 * np.pi * f, G, 0.02, std=std[None, None] if with_std else None)


# the lab plant: a corner at (or near) the lowest point, -20..-30 deg and -5..-10 dB/decade there
@pytest.mark.parametrize("with_std", [True, False])
@pytest.mark.parametrize("r, corner", [(0, 0.5), (0, 1.0), (0, 2.0), (0, 4.0), (1, 3.0), (1, 10.0), (2, 3.0),
                                       (2, 10.0)])
def test_pole_count_with_a_corner_near_the_lowest_frequency(r, corner, with_std):
    f = np.arange(1, 256) / (511 * 0.02)  # a PRBS of period 511 at Ts = 20 ms: 0.098 Hz spacing
    for seed in range(3):
        frd = _low_frequency_plant(r, corner, f, noise=0.01, seed=seed, with_std=with_std)
        est = estimate_poles_at_one(frd)
        assert est.count() == r, (seed, est.reason(), est.describe())


def test_pole_count_cannot_tell_a_corner_the_data_cannot_see():
    # a corner at a fifth of the lowest point: the data show an integrator's slope and phase but flatten
    # below; neither count is confirmed, and the estimate says so instead of guessing
    f = np.arange(1, 256) / (511 * 0.02)
    est = estimate_poles_at_one(_low_frequency_plant(0, 0.2, f, noise=0.01, seed=0, with_std=True))
    assert est.count() is None, est.describe()


@pytest.mark.parametrize("grid", ["log", "lin"])
@pytest.mark.parametrize("kind", [0, 1, 2])
def test_no_declaration_ends_in_a_passed_unstable_loop(tmp_path, kind, grid):
    """Every wrong declaration is refused (exit 2, naming poles_at_one, declared and found); the right one
    designs, and whatever exits 0 is truly stable and truly meets |S| <= 6 dB."""
    files = P.write_units(tmp_path / "data", kind, P.grid(grid, 1500))
    for declared in (0, 1, 2):
        out = tmp_path / f"out{declared}"
        res = _design(files, _spec(tmp_path, poles=declared), out)
        if declared != kind:
            assert res.exit_code == 2, res.output
            assert f"poles_at_one = {declared} is declared, but the data show {kind} pole(s)" in res.output
            assert not out.exists()
            continue
        assert res.exit_code == 0, res.output
        K = load_controller(out / "controller.json")
        assert P.closed_loop_radius(kind, K) < 1.0
        assert P.true_peak_db(kind, K) < 6.0 + 0.05  # dense model |S|; the data's 0.3 % noise ~ 0.03 dB
        metrics = json.loads((out / "metrics.json").read_text())
        stab = [c for c in metrics["verification"]["checks"] if c["kind"] == "stability-winding"]
        assert [c["status"] for c in stab] == ["passed"] and "winding number" in stab[0]["name"]
        assert stab[0]["evidence"]["pole_count_used"] == kind


def test_wrong_count_controller_fails_verification(tmp_path):
    """The issue's case through the API: a design that believes there is no pole at z = 1 (the refusal
    bypassed by handing synthesize a wrong estimate) is unstable with the real plant, and the verification,
    which reads the count from the data, says failed, not passed."""
    files = P.write_units(tmp_path, 2, P.grid("log", 1500))
    full = read_frd(files, Ts=P.TS)
    spec = Spec(hinf=(HinfConstraint("S", Weight.bound(2.0)),), objective=(), poles_at_one=0)
    param = Parametrization(12, full.channel_names, full.Ts)
    wrong = PoleEstimate((ChannelPoles("motor", 0, (0.0,), (0.0,), 10),), 5.0)
    frd = subsample(full, 300)
    res = synthesize(frd, spec, param, iterations=0, poles=wrong)
    assert P.closed_loop_radius(2, res.controller) > 1.0  # the defect: unstable with the real plant
    ver = verify_design(res.theta, spec, param, frd=full, design_omega=res.design_omega)
    stab = ver.of_kind(CheckKind.STABILITY_WINDING)
    assert [c.status for c in stab] == [CheckStatus.FAILED], ver.summary()
    assert stab[0].actuators == ("motor",) and stab[0].name == "stability [motor] (winding number)"
    assert stab[0].evidence["pole_count_used"] == 2 and stab[0].evidence["declared_poles_at_one"] == 0
    assert ver.status is CheckStatus.FAILED


def test_undetermined_count_is_unverified_not_passed(tmp_path):
    files = P.write_units(tmp_path / "data", 0, np.geomspace(150.0, P.NYQUIST_HZ, 1500))
    res = _design(files, _spec(tmp_path, poles=0), tmp_path / "out")
    assert res.exit_code == 3, res.output
    assert "cannot tell the number of poles at z = 1" in res.output
    assert (tmp_path / "out" / "controller.unverified.json").exists()
    assert not (tmp_path / "out" / "controller.json").exists()
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["verification"]["status"] == "unverified" and metrics["verification"]["passed"] is False


# ------------------------------------------------------------------ independent, fine enough grids
def test_design_on_every_point_is_unverified(tmp_path):
    files = P.write_units(tmp_path / "data", 2, P.grid("log", 1500))
    res = _design(files, _spec(tmp_path, poles=2), tmp_path / "out", "--design-points", "1500")
    assert res.exit_code == 3, res.output
    assert "UNVERIFIED |S| <= 6 dB" in res.output and "the design's own points prove nothing" in res.output


def test_coarse_grid_designs_what_the_data_can_verify(tmp_path):
    """400 log-spaced points cannot resolve the 1 % mode at 2.3 kHz (about 90 deg of phase between
    neighbours). The design keeps the loop gain low where the data's phase turns too fast (the
    resolution bounds) and its levels below what the between-points estimates allow, so the data confirm
    it; and the model agrees: stable, and |S| within the bound up to the data's own noise (0.3 % per
    point, not declared: the checks take the data as exact)."""
    files = P.write_units(tmp_path / "data", 2, P.grid("log", 400))
    out = tmp_path / "out"
    res = _design(files, _spec(tmp_path, poles=2, order=12, iterations=2, margin=1e-3), out)
    assert res.exit_code == 0, res.output
    metrics = json.loads((out / "metrics.json").read_text())
    names = [c["name"] for c in metrics["verification"]["checks"]]
    assert any(n.startswith("loop gain |G K| of motor where the data cannot resolve the phase (2") for n in names)
    K = load_controller(out / "controller.json")
    assert P.closed_loop_radius(2, K) < 1.0
    noise_db = 20 * np.log10(1 + 3 * np.sqrt(2) * 0.003)
    assert P.true_peak_db(2, K) < 6.0 + noise_db


def test_coarse_grid_with_its_std_holds_for_the_true_plant(tmp_path):
    """The same data with their std (as ``frdsynth identify`` gives it): the bounds hold for every response
    within 2 std of each point, and the true plant's |S| peak is within the bound."""
    from frdsynth.frd import FRD
    from frdsynth.io.frd_files import write_npz

    f = P.grid("log", 400)
    rng = np.random.default_rng(1)
    G = np.array([P.response(2, u, f) * (1 + 0.003 * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)))
                  for u in range(2)])
    write_npz(FRD(2 * np.pi * f, G[:, None], P.TS, ("u1", "u2"), ("motor",),
                  std=np.sqrt(2) * 0.003 * np.abs(G)[:, None]), tmp_path / "d.npz")
    out = tmp_path / "out"
    res = _design([tmp_path / "d.npz"], _spec(tmp_path, poles=2, order=12, iterations=2, margin=1e-3), out)
    assert res.exit_code == 0, res.output
    assert "for every response within 2 std of the data" in res.output
    K = load_controller(out / "controller.json")
    assert P.closed_loop_radius(2, K) < 1.0 and P.true_peak_db(2, K) < 6.0


def test_dense_measurement_passes_and_holds(tmp_path):
    files = P.write_units(tmp_path / "data", 2, P.grid("log", 3000))
    out = tmp_path / "out"
    res = _design(files, _spec(tmp_path, poles=2, order=12), out)
    assert res.exit_code == 0, res.output
    assert res.output.count("check: pass") >= 2 and "FAIL" not in res.output and "UNVERIFIED" not in res.output
    metrics = json.loads((out / "metrics.json").read_text())
    st = metrics["settings"]
    assert st["design_points"] <= 3000 // 4 + st["refined_points"]
    for c in metrics["verification"]["checks"]:
        assert c["status"] == "passed"
    bound = next(c for c in metrics["verification"]["checks"] if c["name"] == "|S| <= 6 dB")
    assert bound["evidence"]["independent_points"] >= 2 * bound["evidence"]["design_points"]
    K = load_controller(out / "controller.json")
    assert P.closed_loop_radius(2, K) < 1.0 and P.true_peak_db(2, K) < 6.0 + 0.05


def test_independent_points():
    om = np.arange(1.0, 11.0)
    assert independent_points(om, om[::2]) == 5
    assert independent_points(om, om) == 0
    assert independent_points(om, np.array([2.5])) == 10


# ------------------------------------------------------------------ a start at any order
EXAMPLE_FILES = sorted((P.Path(__file__).resolve().parents[1] / "examples" / "flexible_stage").glob("unit[12].csv"))


@pytest.mark.parametrize("order", [4, 8])
def test_low_order_start_from_the_data(tmp_path, order):
    """|S| <= 6 dB alone on two units of the flexible stage: the plain form is infeasible at low order;
    the lead start from the data is stabilising and the design verified, and truly within the bound on
    every measured point (recomputed here from the files)."""
    spec = tmp_path / "s.toml"
    spec.write_text('[design]\niterations = 1\npoles_at_one = 2\n[[hinf]]\nname = "S"\nmap = "S"\nbound_db = 6\n')
    res = _design(EXAMPLE_FILES, str(spec), tmp_path / "out", "--order", str(order), "--ts", "1e-4")
    assert res.exit_code == 0, res.output
    assert "searching a stabilising lead start on the data" in res.output
    from frdsynth.analysis import closed_loop

    frd = read_frd(EXAMPLE_FILES, Ts=1e-4)
    K = load_controller(tmp_path / "out" / "controller.json")
    assert K.order == order
    assert np.max(np.abs(closed_loop(frd, K).S)) < 2.0


def test_initial_controller(tmp_path):
    """--initial: a 4th-order design's controller starts an order-6 design; a controller above the
    design order and one that does not stabilise are refused with one line (exit 2)."""
    spec = tmp_path / "s.toml"
    spec.write_text('[design]\niterations = 1\npoles_at_one = 2\n[[hinf]]\nname = "S"\nmap = "S"\nbound_db = 6\n'
                    '[spectra.d]\nflat = 1.0\n[[objective]]\nmap = "S"\nspectrum = "d"\n')
    first = _design(EXAMPLE_FILES, str(spec), tmp_path / "a", "--order", "4", "--ts", "1e-4")
    assert first.exit_code == 0, first.output
    init = tmp_path / "a" / "controller.json"
    res = _design(EXAMPLE_FILES, str(spec), tmp_path / "b", "--order", "6", "--ts", "1e-4", "--initial", str(init))
    assert res.exit_code == 0, res.output
    assert "start: the given initial controller" in res.output
    res = _design(EXAMPLE_FILES, str(spec), tmp_path / "c", "--order", "3", "--ts", "1e-4", "--initial", str(init))
    assert res.exit_code == 2 and "above the design order 3" in res.output
    bad = json.loads(init.read_text())
    bad["num"] = [[-v for v in bad["num"][0]]]  # positive feedback
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    res = _design(EXAMPLE_FILES, str(spec), tmp_path / "d", "--order", "6", "--ts", "1e-4", "--initial",
                  str(tmp_path / "bad.json"))
    assert res.exit_code == 2 and "does not stabilise" in res.output


# ------------------------------------------------------------------ honest failures
def test_infeasible_h2_bound_names_the_group(tmp_path):
    files = P.write_units(tmp_path / "data", 2, P.grid("log", 1500))
    extra = '\n[[h2]]\nname = "tiny stroke"\nthree_sigma_max = 1e-9\nterms = [{ map = "U", channel = "motor", spectrum = "d" }]\n'
    res = _design(files, _spec(tmp_path, poles=2, extra=extra), tmp_path / "out")
    assert res.exit_code == 1, res.output
    assert "H2 constraint 'tiny stroke' cannot be met" in res.output
    assert "numerical error" not in res.output


def test_failed_design_sets_earlier_outputs_aside(tmp_path):
    files = P.write_units(tmp_path / "data", 2, P.grid("log", 1500))
    out = tmp_path / "out"
    assert _design(files, _spec(tmp_path, poles=2), out).exit_code == 0
    extra = '\n[[h2]]\nname = "tiny stroke"\nthree_sigma_max = 1e-9\nterms = [{ map = "U", channel = "motor", spectrum = "d" }]\n'
    res = _design(files, _spec(tmp_path, poles=2, extra=extra), out)
    assert res.exit_code == 1
    assert not (out / "controller.json").exists() and (out / "controller.json.stale").exists()
    assert "renamed to controller.json.stale" in res.output
