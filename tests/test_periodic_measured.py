"""Learning gains for a periodic disturbance from measured data: designed from the FRD, checked on the
truth (the generating discrete model, run with the law), unverified between measured points."""

import numpy as np
import pytest

import _plants as P
from frdsynth.controller import Controller
from frdsynth.errors import ValidationError
from frdsynth.frd import FRD
from frdsynth.periodic.law import LiftedLoop, run_table
from frdsynth.periodic.measured import design_periodic, parse_harmonics, periodic_harmonics
from frdsynth.spec import H2Term, HinfConstraint, Spec, Weight
from frdsynth.verify import CheckStatus

PERIOD = 50  # 200 Hz at Ts = 1e-4: harmonics every 200 Hz
KIND = 0  # the stiff stage: stable with a plain gain


def _frd(freq_hz):
    resp = np.stack([P.response(KIND, u, freq_hz)[None, :] for u in range(len(P.UNITS))])
    return FRD(2 * np.pi * freq_hz, resp, P.TS, ("u1", "u2"), ("motor",))


def _controller():
    k = 0.5 / abs(P.response(KIND, 0, np.array([1.0]))[0])  # loop gain 0.5 at low frequency
    ctrl = Controller.from_polynomials([1.0], [[k]], P.TS, ("motor",))
    assert P.closed_loop_radius(KIND, ctrl) < 1
    return ctrl


def _spec():
    return Spec(hinf=(HinfConstraint("S", Weight.bound(2.0)),), objective=(H2Term("S", "d"),), poles_at_one=0)


def _true_loop(unit, ctrl):
    Ag, Bg, Cg, _ = P.discrete_ss(KIND, unit)
    Ak, Bk, Ck, Dk = ctrl.ss()
    A = np.block([[Ag - Bg @ Dk @ Cg, Bg @ Ck], [-Bk @ Cg, Ak]])
    B = np.vstack([Bg @ Dk, Bk])
    C = np.hstack([Cg, np.zeros((1, Ak.shape[0]))])
    return A, B, C


def test_gains_from_measured_points_converge_on_the_true_model():
    ctrl = _controller()
    frd = _frd(P.grid("lin", 500))  # 10 Hz steps: every harmonic of 200 Hz is measured
    pl = design_periodic(frd, ctrl, _spec(), PERIOD, rho=0.5)
    # the factor holds on the design's own points in the quasi-static model: never a pass on its own
    assert pl.check.status is CheckStatus.UNVERIFIED and "quasi-static" in pl.check.detail
    assert pl.check.evidence["max_factor"] < 0.95  # rho_max
    assert pl.law.harmonics.size > 15  # of 24
    rng = np.random.default_rng(3)
    d = rng.standard_normal(PERIOD)  # a pure periodic disturbance at the loop's input
    keep = np.zeros(PERIOD, bool)
    keep[pl.law.harmonics] = keep[PERIOD - pl.law.harmonics] = True
    target = np.fft.ifft(np.where(keep, np.fft.fft(d), 0)).real
    for unit in range(len(P.UNITS)):
        A, B, C = _true_loop(unit, ctrl)
        lifted = LiftedLoop.build(A, B, C, 0.0, PERIOD)
        assert lifted.convergence_radius(pl.law) < 1
        table = run_table(lifted, pl.law, np.tile(d, 80))
        np.testing.assert_allclose(table[-PERIOD:], target, atol=1e-6 * np.abs(target).max())


def test_harmonics_between_measured_points_are_unverified():
    ctrl = _controller()
    frd = _frd(P.grid("log", 400))
    pl = design_periodic(frd, ctrl, _spec(), PERIOD, rho=0.5)
    assert pl.check.status is CheckStatus.UNVERIFIED
    assert "interpolated" in pl.check.detail


def test_harmonics_are_known_before_any_design():
    """What a table would learn, from the data alone: the harmonics in the band and which are measured."""
    on = _frd(P.grid("lin", 500))  # 10 Hz steps: every harmonic of 200 Hz is a measured frequency
    plan = periodic_harmonics(on, PERIOD)
    top = (PERIOD + 1) // 2 - 1
    f = plan.numbers / (PERIOD * P.TS)
    assert plan.numbers.tolist() == [h for h in range(1, top + 1) if on.freq_hz[0] <= h / (PERIOD * P.TS)]
    assert plan.measured.all() and plan.off_grid == [] and plan.off_grid_words() == ""
    np.testing.assert_allclose(plan.G, on.response[:, :, np.searchsorted(on.freq_hz, f - 1e-6)], rtol=1e-12)
    off = _frd(P.grid("log", 400))
    plan = periodic_harmonics(off, PERIOD, [1, 2, 3])
    assert not plan.measured.any() and plan.off_grid == [1, 2, 3]
    assert plan.off_grid_words() == ("3 harmonic(s) (e.g. 1 at 200 Hz) lie between measured points (measure at "
                                     "f_h = h / (N Ts))")


def test_bad_periodic_requests():
    ctrl, frd = _controller(), _frd(P.grid("lin", 500))
    with pytest.raises(ValidationError, match="above 24"):
        design_periodic(frd, ctrl, _spec(), PERIOD, harmonics=[30])
    with pytest.raises(ValidationError, match=r"a period of 3\.\.65536 samples \(got 2\)"):
        design_periodic(frd, ctrl, _spec(), 2)
    assert parse_harmonics("1-3,7") == [1, 2, 3, 7]
    with pytest.raises(ValidationError, match=r"only harmonic 1 \(3333 Hz\) of a 3-sample period lies in the measured"):
        design_periodic(_frd(P.grid("log", 400)), ctrl, _spec(), 3)  # was: omega must be a 1-D array of at least 2
    with pytest.raises(ValidationError, match="range"):
        parse_harmonics("3-1")




def test_cli_periodic_writes_the_table_and_says_unverified(tmp_path):
    import json

    from click.testing import CliRunner

    from frdsynth.cli import main

    files = P.write_units(tmp_path / "u", KIND, P.grid("lin", 1000), noise=0.0)  # 5 Hz steps
    spec = tmp_path / "spec.toml"
    spec.write_text(P.stage_spec(0))
    args = ["design", *[a for f in files for a in ("--frd", str(f))], "--spec", str(spec), "--ts", str(P.TS),
            "--out", str(tmp_path / "out"), "--no-report", "--periodic", str(PERIOD), "--harmonics", "1-10"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 3, res.output  # the feedback verified, the learning cannot be
    assert "check: UNVERIFIED periodic learning converges" in res.output
    ctrl = json.loads((tmp_path / "out" / "controller.unverified.json").read_text())
    assert ctrl["rro_learning"]["period"] == PERIOD and ctrl["rro_learning"]["harmonics"] == list(range(1, 11))
    rec = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert rec["status"] == "unverified" and rec["extensions"]["periodic"]["law"]["period"] == PERIOD
    bad = CliRunner().invoke(main, args[:-4] + ["--harmonics", "1-3"])
    assert bad.exit_code == 2 and "--harmonics needs --periodic" in bad.output
