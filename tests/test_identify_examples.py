"""The committed records of ``examples/lab_plant`` and ``examples/closed_loop``: they are what their
generators write, and ``frdsynth identify`` on them finds the generating models within its stated 3 std
on >= 90 % of the points; the lab records have the period-to-period spread of the real case they stand
for; ``frdsynth design --frd`` reads the identified FRD with its std."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

import _identify_plants as P
from _examples import EXAMPLES, load_example
from frdsynth.cli import main
from frdsynth.identify import SignalNames, read_records
from frdsynth.io.frd_files import read_frd, write_npz

LAB = sorted((EXAMPLES / "lab_plant").glob("op*.mat"))
SERVO = EXAMPLES / "closed_loop" / "servo.mat"


def _generator(example: str):
    return load_example(example, "make_records.py")


def _identify(tmp_path, *args) -> tuple:
    out = tmp_path / "frd.npz"
    res = CliRunner().invoke(main, ["identify", *map(str, args), "--out", str(out)])
    assert res.exit_code == 0, res.output
    return read_frd(out), res.output


def test_lab_records_are_the_generated_ones():
    gen = _generator("lab_plant")
    assert [p.stem for p in LAB] == [op.name for op in gen.POINTS]
    assert all(p.stat().st_size < 50_000 for p in LAB)
    rng = np.random.default_rng(gen.SEED)
    for rec, op in zip(read_records(LAB), gen.POINTS):
        u, y = gen.record(op, rng)
        assert rec.Ts == gen.TS
        np.testing.assert_array_equal(rec.input("u"), u)
        np.testing.assert_array_equal(rec.y, y)


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    return _identify(tmp_path_factory.mktemp("lab"), *LAB)


def test_lab_identification_finds_the_models(lab):
    gen = _generator("lab_plant")
    frd, output = lab
    assert frd.plant_names == ("op1", "op2", "op3") and frd.omega.size == 255
    assert "period 511 samples (10.22 s, found), 4 periods averaged after dropping 1" in output
    for i, op in enumerate(gen.POINTS):
        z = np.abs(frd.response[i, 0] - gen.frequency_response(op, frd.freq_hz)) / frd.std[i, 0]
        assert np.mean(z <= P.WITHIN) >= P.SHARE, op.name


def test_lab_spread_is_that_of_the_real_case(lab):
    """REAL-DATA.md section 4: the period-to-period spread std(G_m)/|G| = sqrt(M) std/|G| (M = 4) is below
    1 % at low frequency (below 0.3 Hz, the lowest 3 bins) and 20-160 % above 10 Hz (medians over
    10-12 Hz and 22-25 Hz: a single bin's spread, from 4 periods, varies by about +-40 %)."""
    frd, _ = lab
    f = frd.freq_hz
    spread = 2 * frd.std[:, 0] / np.abs(frd.response[:, 0])
    assert np.all(spread[:, f < 0.3] < 0.01)
    assert np.all(np.median(spread[:, (f > 10) & (f < 12)], axis=1) >= 0.2)
    assert np.all(np.median(spread[:, f > 22], axis=1) <= 1.6)


def test_design_reads_the_identified_frd_with_its_std(lab, tmp_path):
    """Any status but 2 (bad input) means the FRD was read; the design keeps its std in DIR/frd.npz."""
    spec = tmp_path / "spec.toml"
    spec.write_text('[design]\norder = 2\niterations = 1\nintegrator = true\n\n[[hinf]]\nmap = "S"\nbound_db = 6\n\n'
                    '[spectra.d]\nflat = 1.0\n\n[[objective]]\nmap = "S"\nspectrum = "d"\n')
    frd, _ = lab
    source = tmp_path / "lab.npz"
    write_npz(frd, source)
    res = CliRunner().invoke(main, ["design", "--frd", str(source), "--spec", str(spec), "--out", str(tmp_path / "d"),
                                    "--no-report"])
    assert res.exit_code in (0, 1, 3), res.output
    np.testing.assert_array_equal(read_frd(tmp_path / "d" / "frd.npz").std, frd.std)


def test_closed_loop_record_is_the_generated_one_and_the_loop_the_models():
    """The record is what the generator writes, and the generator's loop formulas (u = S r - K S v,
    y = G S r + S v) agree with python-control's feedback of its plant and controller."""
    import control

    gen = _generator("closed_loop")
    (rec,) = read_records([SERVO], names=SignalNames(reference="r"))
    u, y, r = gen.record(np.random.default_rng(gen.SEED))
    np.testing.assert_array_equal(rec.input("u"), u)
    np.testing.assert_array_equal(rec.y, y)
    np.testing.assert_array_equal(rec.r, r)
    assert SERVO.stat().st_size < 200_000
    # powers of z^-1 of equal length are also the polynomials in z that python-control takes
    G, K = (control.tf(np.r_[b, np.zeros(a.size - b.size)], a, gen.TS) for b, a in (gen.plant(), gen.controller()))
    v = np.random.default_rng(1).standard_normal(r.size)
    S = control.feedback(control.tf([1.0], [1.0], gen.TS), G * K)
    u2, y2 = gen.closed_loop(r, v)
    # python-control's products of polynomials with a double root at z = 1 keep about 7 digits
    np.testing.assert_allclose(u2, P.simulate(S, r) - P.simulate(K * S, v), rtol=0, atol=1e-6 * np.max(np.abs(u2)))
    np.testing.assert_allclose(y2, P.simulate(G * S, r) + P.simulate(S, v), rtol=0, atol=1e-6 * np.max(np.abs(y2)))


def test_closed_loop_identification_through_r(tmp_path):
    gen = _generator("closed_loop")
    frd, output = _identify(tmp_path, SERVO, "--reference", "r")
    assert "through the reference: periodic, period 1023 samples (1.023 s, found), 7 periods" in output
    z = np.abs(frd.response[0, 0] - gen.frequency_response(frd.freq_hz)) / frd.std[0, 0]
    assert np.mean(z <= P.WITHIN) >= P.SHARE
    _, direct = _identify(tmp_path, SERVO)
    assert "note: " in direct and "holds a reference 'r' that is not used" in direct
