"""The position between the samples: the exact fast-instant responses, the FRD's performance outputs that
carry them, the prediction of the score's continuous y_c from them, and the objective on them.

Drive 192 of the default population (seed 1) is the README's example ("The position between the
samples"): designed on the sampled position alone its y_c is 1-2 % Tp above its sampled y_d.
"""

from __future__ import annotations

import numpy as np
import pytest

from frdsynth.errors import ValidationError
from frdsynth.frd import FRD
from frdsynth.hdd import CASES, TS, benchmark_frd
from frdsynth.hdd import params as P
from frdsynth.hdd.analyze import continuous_variance
from frdsynth.hdd.lifting import fast_offsets, fast_output, lifted_paths
from frdsynth.hdd.presets import get_preset, intersample_spec


def _pct(var_nm2):
    return 3 * np.sqrt(var_nm2) / (P.TRACK_PITCH * 1e9) * 100


def test_fast_responses_equal_the_direct_solve():
    """M_fast[m] (zI - A_s)^-1 B_s + N_fast[m] by a dense solve at every point; offset 0 is the sampled
    response."""
    omega = np.geomspace(2 * np.pi * 5, np.pi / TS, 30)
    z = np.exp(1j * omega * TS)
    for path in lifted_paths(CASES[3]):
        n = path.n_states
        X = np.stack([np.linalg.solve(zk * np.eye(n) - path.As, path.Bs[:, 0]) for zk in z], axis=1)
        ref = path.M_fast @ X + path.N_fast
        got = path.fast_responses(omega, range(P.MR_P))
        assert np.max(np.abs(got - ref)) <= 1e-10 * np.max(np.abs(ref))
        np.testing.assert_allclose(got[0], path.freq_response(omega), rtol=1e-10)


def test_benchmark_frd_carries_the_fast_instants_as_outputs():
    assert fast_offsets(10) == (0, 2, 4, 6, 8, 10, 12, 14, 16, 18)
    assert fast_offsets(1) == (0,)
    with pytest.raises(ValidationError, match="divide 20"):
        fast_offsets(3)
    omega = np.linspace(100.0, np.pi / TS, 12)
    frd = benchmark_frd(omega, [1, 5], intersample=4)
    assert sorted(frd.outputs) == ["fast10", "fast15", "fast5"]
    # exp(-j omega tau) times the exact response to y_c(k TS + tau), tau = 5 TS/20
    path = lifted_paths(CASES[4])[1]
    want = np.exp(-1j * omega * 5 * P.TS_FAST) * path.fast_responses(omega, [5])[0]
    np.testing.assert_allclose(frd.outputs["fast5"][1, 1], want, rtol=1e-12)
    assert benchmark_frd(omega, [1]).outputs is None
    # the FRD's views keep them
    sub = frd.select(plants=[1]).at([0, 3, 5])
    np.testing.assert_array_equal(sub.outputs["fast10"], frd.outputs["fast10"][1:, :, [0, 3, 5]])
    between = (omega[:-1] + omega[1:]) / 2
    other = benchmark_frd(between, [1, 5], intersample=4)
    merged = frd.merged(other)
    np.testing.assert_array_equal(merged.outputs["fast5"][:, :, 1::2], other.outputs["fast5"])
    with pytest.raises(ValidationError, match="performance outputs"):
        frd.merged(benchmark_frd(between, [1, 5]))
    with pytest.raises(ValidationError, match="shape"):
        FRD(omega, frd.response, TS, outputs={"z": frd.response[:1]})


def test_intersample_spec_averages_the_objective_over_the_instants():
    spec = get_preset("best").spec
    assert intersample_spec(spec, 1) is spec
    s10 = intersample_spec(spec, 10)
    assert len(s10.objective) == 10 * len(spec.objective)
    for t in spec.objective:
        same = [u for u in s10.objective if (u.map, u.spectrum) == (t.map, t.spectrum)]
        assert sorted(u.output or "" for u in same) == sorted([""] + [fast_output(m) for m in range(2, 20, 2)])
        assert all(u.scale == pytest.approx(t.scale / 10) for u in same)
    assert s10.h2 == spec.h2  # the stroke stays on the sampled PZT output
    # a spec naming an output the data lacks is refused with its name
    from frdsynth.hdd.disturbances import disturbance_spectra
    from frdsynth.maps import Evaluator
    from frdsynth.parametrization import Parametrization

    omega = np.linspace(100.0, np.pi / TS, 12)
    with pytest.raises(ValidationError, match="no output 'fast2'"):
        Evaluator(benchmark_frd(omega), s10, Parametrization(4, ("vcm", "pzt"), TS), disturbance_spectra(omega))


def _per_drive(drive, intersample, tmp_path):
    from frdsynth.fleet.tasks import HddFleetPreset, hdd_design
    from frdsynth.io.controller_json import load_controller

    settings = HddFleetPreset(intersample=intersample).as_dict()
    out = f"x{intersample}"
    r = hdd_design(tmp_path, {"strategy": "per-drive", "cluster": drive.id, "out": out, "split": False,
                              "design_members": [drive.to_dict()], "members": [drive.to_dict()],
                              "settings": settings})
    assert r["status"] == "verified", r
    return load_controller(tmp_path / r["controller"])


@pytest.fixture(scope="module")
def drive192_designs(tmp_path_factory):
    from frdsynth.hdd.population import generate_drive
    from frdsynth.hdd.simulate import simulate

    drive = generate_drive(192, 1)
    root = tmp_path_factory.mktemp("inter")
    out = {}
    for n in (1, 10):
        K = _per_drive(drive, n, root)
        out[n] = (K, simulate(K, cases=[drive]).cases[0])
    return drive, out


def test_the_continuous_prediction_matches_the_simulation(drive192_designs):
    """Designed on the sampled position alone, drive 192's y_c is far above its sampled y_d (the ripple);
    the prediction of y_c from the 20 fast instants' exact responses matches the time-domain simulation
    within 2 % (relative: the design spectra's approximations, d_p and d_f below the slow Nyquist frequency
    only, put the sampled prediction 0.5-1 % below its simulation on every drive measured)."""
    from frdsynth.hdd.analyze import analyze

    drive, out = drive192_designs
    K, sim = out[1]
    yd_pct = sim.three_sigma_yd_nm / (P.TRACK_PITCH * 1e9) * 100
    assert sim.three_sigma_pct > yd_pct * 1.1  # the ripple the test is about is there
    pred = analyze(K, cases=[drive])[0].predicted_three_sigma
    assert pred.y_c == pytest.approx(sim.three_sigma_pct, rel=0.02)
    assert pred.total == pytest.approx(yd_pct, rel=0.02)
    assert _pct(continuous_variance(K, [drive], np.linspace(1.0, np.pi / TS, 20000)[1:]))[0] == pytest.approx(
        pred.y_c, rel=1e-3)


def test_the_objective_on_the_fast_instants_removes_the_ripple(drive192_designs):
    """The same per-drive design with its objective on 10 instants a period: y_c at least 1 % Tp lower
    (measured: 7.7 -> 6.5 % Tp at the fleet preset, order 16), below the 7.0 % target of the fleet's
    per-drive strategy."""
    _, out = drive192_designs
    y1, y10 = out[1][1].three_sigma_pct, out[10][1].three_sigma_pct
    assert y10 <= y1 - 1.0, (y1, y10)
    assert y10 < 7.0
