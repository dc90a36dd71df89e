import json

import numpy as np
import pytest
from click.testing import CliRunner

from frdsynth.cli import main
from frdsynth.controller import Controller
from frdsynth.hdd import analyze, example_controller, simulate
from frdsynth.hdd import params as P
from frdsynth.io.controller_json import save_controller


# The example controllers (SPEC section 9) on the 9 cases, as `frdsynth hdd analyze --controller example --json
# analysis.json` printed them (its grid, design_grid(20000), is this test's): per case the crossover (Hz), the
# phase margin (deg), the gain margin (dB), the disk margin alpha, peak |S| (dB) and the H2-predicted 3 sigma of
# the sampled position y_d (% Tp). A pure computation on the benchmark's model and the fixed controllers: a
# change beyond the last digit is a change of the analysis.
EXAMPLE_ANALYSIS = {
    1: (2905.218, 56.9832, 7.0864, 0.65468, 5.9936, 15.1232),
    2: (2897.779, 55.6292, 7.3871, 0.66025, 5.9242, 14.3908),
    3: (2843.489, 53.2002, 8.3071, 0.68695, 5.6227, 15.0948),
    4: (3046.235, 60.9224, 6.6581, 0.61623, 6.3895, 14.8141),
    5: (3036.005, 59.3223, 6.9558, 0.62205, 6.3120, 14.0314),
    6: (2954.366, 57.1595, 8.7066, 0.64999, 5.9722, 14.6949),
    7: (2796.591, 52.4935, 7.5369, 0.69466, 5.6123, 15.4627),
    8: (2792.540, 51.2212, 7.8409, 0.70003, 5.5498, 14.7887),
    9: (2759.878, 48.6992, 7.9252, 0.72562, 5.2819, 15.5381),
}
# half a unit of the last digit printed above
EXAMPLE_TOL = (0.0005, 0.00005, 0.00005, 0.000005, 0.00005, 0.00005)
# the H2 prediction of y_d (the design spectra, METHOD section 7) against its simulation (the fixture's
# simulate(example_controller()), CaseResult.three_sigma_yd_nm): 1.16-1.33 % below it for these controllers
PREDICTION_BELOW_PCT = (1.1, 1.4)
# the prediction of the continuous y_c from the 20 fast instants against the score, 3 sigma(y_c): 1.25-1.45 %
# below it (the same approximations of the design spectra)
PREDICTION_YC_BELOW_PCT = (1.1, 1.6)


@pytest.fixture(scope="module")
def results():
    ctrl = example_controller()
    return analyze(ctrl, n_points=20000), simulate(ctrl)


def test_h2_prediction_matches_simulated_sampled_position(results):
    an, sim = results
    lo, hi = PREDICTION_BELOW_PCT
    for a, r in zip(an, sim.cases):
        simulated_pct = r.three_sigma_yd_nm / (P.TRACK_PITCH * 1e9) * 100
        assert lo < 100 * (1 - a.predicted_three_sigma.total / simulated_pct) < hi, a.case
        p = a.predicted_three_sigma
        assert p.total == pytest.approx(np.sqrt(p.d_p**2 + p.d_f**2 + p.rro**2))
        # the continuous position's prediction from the 20 fast instants, against the score itself
        lo_c, hi_c = PREDICTION_YC_BELOW_PCT
        assert lo_c < 100 * (1 - p.y_c / r.three_sigma_pct) < hi_c, (a.case, p.y_c, r.three_sigma_pct)


def test_margins_and_stability_flags(results):
    an, _ = results
    assert [a.case.number for a in an] == list(EXAMPLE_ANALYSIS)
    for a in an:
        m = a.margins
        got = (m.crossover_hz, m.phase_margin_deg, m.gain_margin_db, m.disk_margin, m.peak_sensitivity_db,
               a.predicted_three_sigma.total)
        for name, value, ref, tol in zip(("fc", "PM", "GM", "disk", "peak |S|", "3σ(y_d)"), got,
                                         EXAMPLE_ANALYSIS[a.case.number], EXAMPLE_TOL):
            assert abs(value - ref) <= tol, (a.case.number, name, value)
        assert m.phase_margin_hz == m.crossover_hz
        assert m.gain_margin_db == min((c.margin for c in m.phase_crossings), key=abs)
        assert m.disk_gain_margin_db == pytest.approx(20 * np.log10((2 + m.disk_margin) / (2 - m.disk_margin)))
        assert m.disk_gain_margin_db < m.gain_margin_db  # the disk allows less than the gain alone
        # the example controllers are stable with both actuators, unstable with the PZT failed (SPEC section 6)
        assert a.stable_dsa and not a.stable_vcm_only
        d = a.as_dict()
        assert set(d["predicted_three_sigma_pct"]) == {"d_p", "d_f", "rro", "total", "y_c"}
        assert d["gain_margin_db"] == m.gain_margin_db and len(d["phase_crossings"]) == len(m.phase_crossings)


def _pzt_gain_controller(factor: float) -> Controller:
    """The example controllers with the PZT path's gain scaled: 2.2 destabilises the DSA loop of case 4
    (only)."""
    return Controller.from_zpk([(P.CDV_ZEROS, P.CDV_POLES, P.CDV_GAIN),
                                (P.CDP_ZEROS, P.CDP_POLES, factor * P.CDP_GAIN)], P.TS, ("vcm", "pzt"))


def _reject_constant(name):
    raise ValueError(f"non-standard JSON constant {name}")


def test_unstable_loop_has_no_prediction(tmp_path):
    K = _pzt_gain_controller(2.2)
    stable, unstable = analyze(K, cases=[1, 4], n_points=2000)
    assert stable.stable_dsa and stable.predicted_three_sigma is not None
    assert not unstable.stable_dsa and unstable.predicted_three_sigma is None
    assert unstable.as_dict()["predicted_three_sigma_pct"] is None
    f = tmp_path / "controller.json"
    save_controller(K, f)
    out = tmp_path / "analysis.json"
    res = CliRunner().invoke(main, ["hdd", "analyze", "--controller", str(f), "--cases", "1,4",
                                    "--json", str(out)])
    # an UNSTABLE loop is a failed check: exit 1 with its one line, after the table and the JSON
    assert res.exit_code == 1, res.output
    assert "the closed loop is unstable: case 1 (VCM only), case 4 (DSA), case 4 (VCM only)" in res.output
    row4 = [line for line in res.output.splitlines() if line.split()[:1] == ["4"]][0]
    assert "UNSTABLE" in row4 and "unstable: no prediction" in row4
    cases = json.loads(out.read_text(), parse_constant=_reject_constant)["cases"]
    assert [c["case"] for c in cases] == [1, 4]
    assert cases[1]["stable_dsa"] is False and cases[1]["predicted_three_sigma_pct"] is None
    assert set(cases[0]["predicted_three_sigma_pct"]) == {"d_p", "d_f", "rro", "total", "y_c"}
