"""The exact multi-rate simulation against SPEC section 9 and a plain fast-rate reference loop."""

import numpy as np
import pytest

from frdsynth.controller import Controller
from frdsynth.errors import UnstableError, ValidationError
from frdsynth.hdd import CASES, TS, example_controller, load_rro, result_to_json, simulate
from frdsynth.hdd import params as P
from frdsynth.hdd.disturbances import builtin_rro, df_filter_ss, df_noise, dp_signal
from frdsynth.hdd.lifting import lifted_paths
from frdsynth.hdd.lti import simulate_reference
from frdsynth.hdd.simulate import closed_loop_traces, vcm_df_response
from frdsynth.hdd.stability import controller_ss, slow_closed_loop

from _hdd_shared import json_controller, shared_file

# SPEC section 9: independent re-simulation of the benchmark, four digits
REF_3SIGMA = [13.5129, 13.1778, 14.0817, 13.1743, 12.8077, 13.6652, 13.8844, 13.5882, 14.5436]
REF_YCP = [14.312, 13.709, 14.308, 14.547, 13.760, 14.422, 14.121, 13.623, 14.132]


def test_official_rro_and_full_precision_controllers():
    sim = simulate(json_controller(), rro=load_rro(shared_file("Data_RRO.txt")))
    for r, s3, ycp in zip(sim.cases, REF_3SIGMA, REF_YCP):
        assert abs(r.three_sigma_pct - s3) < 0.01, r.case
        assert abs(r.max_abs_ycp_nm - ycp) < 0.01, r.case
    assert sim.worst_three_sigma_pct == pytest.approx(14.5436, abs=1e-3)
    assert sim.worst_max_abs_ycp_nm == pytest.approx(14.547, abs=1e-2)


def test_zpk_controllers_with_official_rro():
    sim = simulate(example_controller(), rro=load_rro(shared_file("Data_RRO.txt")), cases=[1, 4, 9])
    for r in sim.cases:
        assert abs(r.three_sigma_pct - REF_3SIGMA[r.case.number - 1]) < 0.01, r.case
        assert abs(r.max_abs_ycp_nm - REF_YCP[r.case.number - 1]) < 0.01, r.case


def test_builtin_rro_and_zpk_controllers():
    sim = simulate(example_controller())
    for r, s3, ycp in zip(sim.cases, REF_3SIGMA, REF_YCP):
        assert abs(r.three_sigma_pct - s3) < 0.05, r.case
        # The peak depends on the RRO's phases (SPEC section 9: up to +-0.5 nm with other phases);
        # measured with the built-in phases: within 0.61 nm (case 4), most cases within 0.2.
        assert abs(r.max_abs_ycp_nm - ycp) < 0.7, r.case
    js = result_to_json(sim)
    assert [c["case"] for c in js["cases"]] == list(range(1, 10))
    assert js["worst"]["three_sigma_pct"] == max(c["three_sigma_pct"] for c in js["cases"])
    assert set(js["cases"][0]) == {"case", "temperature", "pzt_gain", "three_sigma_pct", "max_abs_ycp_nm"}


def _fast_reference(controller, case, rro, n_fast):
    """The benchmark's loop written out step by step at TS/20 (slow; short horizons only)."""
    Ac, Bc, Cc, Dc = controller_ss(controller)
    vcm, pzt = lifted_paths(case)
    Af, Bf, Cf = df_filter_ss()
    df = simulate_reference(Af, Bf, Cf, np.zeros((1, 1)), df_noise()[:n_fast])[:, 0]
    dp = dp_signal()[:n_fast]
    xc = np.zeros(Ac.shape[0])
    xf = [np.zeros(p.n_filter) for p in (vcm, pzt)]
    xp = [np.zeros(p.Ap_fast.shape[0]) for p in (vcm, pzt)]
    yc = np.empty(n_fast)
    ycp = np.empty(n_fast)
    paths = (vcm, pzt)
    for k in range(-(-n_fast // P.MR_P)):
        yd = sum(p.Cp @ x for p, x in zip(paths, xp))[0] + dp[P.MR_P * k]
        e = rro[k % P.SECTORS] - yd
        u = Cc @ xc + Dc[:, 0] * e
        xc = Ac @ xc + Bc[:, 0] * e
        for h in range(P.MR_F):
            v = []
            for j, p in enumerate(paths):
                v.append((p.fm.C @ xf[j])[0] + p.fm.D[0, 0] * u[j])
                xf[j] = p.fm.A @ xf[j] + p.fm.B[:, 0] * u[j]
            for m in range(P.MR_P // P.MR_F):
                n = P.MR_P * k + (P.MR_P // P.MR_F) * h + m
                if n >= n_fast:
                    break
                out = [(p.Cp @ x)[0] for p, x in zip(paths, xp)]
                yc[n] = out[0] + out[1] + dp[n]
                ycp[n] = out[1]
                xp[0] = vcm.Ap_fast @ xp[0] + vcm.Bp_fast[:, 0] * (v[0] + df[n])
                xp[1] = pzt.Ap_fast @ xp[1] + pzt.Bp_fast[:, 0] * v[1]
    return yc, ycp


@pytest.mark.parametrize("case", [CASES[0], CASES[8]])
def test_superposition_is_exact_on_a_short_horizon(case):
    ctrl = example_controller()
    rro = builtin_rro()
    n_fast = int(round(0.01 / P.TS_FAST)) + 1
    yc_ref, ycp_ref = _fast_reference(ctrl, case, rro, n_fast)
    loop = slow_closed_loop(ctrl, case)
    yc, ycp = closed_loop_traces(loop, rro, vcm_df_response(case.temperature)[:n_fast], dp_signal()[:n_fast])
    scale = np.max(np.abs(yc_ref))
    assert np.max(np.abs(yc - yc_ref)) < 1e-9 * scale
    assert np.max(np.abs(ycp - ycp_ref)) < 1e-9 * scale


def test_unstable_controller_raises():
    z, p, k = example_controller().paths[0].zpk()
    bad = Controller.from_zpk([(z, p, -k), example_controller().paths[1].zpk()], TS, ("vcm", "pzt"))
    with pytest.raises(UnstableError, match="unstable"):
        simulate(bad, cases=[2])


def test_wrong_sampling_time_and_rro():
    ctrl = example_controller()
    other = Controller(2 * TS, ctrl.paths, ctrl.channel_names)
    with pytest.raises(ValidationError, match="Ts"):
        simulate(other, cases=[1])
    with pytest.raises(ValidationError, match="420"):
        simulate(ctrl, cases=[1], rro=np.zeros(10))


def test_keep_traces():
    sim = simulate(example_controller(), cases=[5], keep_traces=True)
    r = sim.cases[0]
    assert r.y_c.shape == (P.N_WINDOW_FAST,) and r.y_cp.shape == (P.N_WINDOW_FAST,)
    assert 3 * np.std(r.y_c, ddof=1) / P.TRACK_PITCH * 100 == pytest.approx(r.three_sigma_pct)
    assert sim.time_window[0] == pytest.approx(0.1)
