"""Beyond the measured band (issue: designs exploited the band below the first bin and above the last),
judged by the generating models of ``examples/lab_plant/make_records.py``, never by the package's checks.

The lab family: the three operating points' exact responses on the PRBS bins k/(511 Ts) (0.098-24.95 Hz,
the first bin at the plants' corner, the last one short of Nyquist), exact or with a small noise and its
std. With ``spec_bandwidth.toml`` (|W1 S| < 1, W1 = 0.5 (s + w_b)/(s + 1e-5), |U| <= 5, min ||S/s||_2,
order 4 with an integrator):

* w_b = 5: the design either ends verified with a controller whose |W1 S| and |U| hold on the models from
  1e-4 Hz to the last bin, whose closed loop has no near-cancelled integrator (the models' step response
  within 2 % of 1 after 20 s) and stable eigenvalues, or ends unverified/failed naming the band below the
  data; it never passes with |W1 S| > 1 on the models below the band (the previous revision's design did:
  1.09 at 0.05 Hz, 155 at 1e-4 Hz, a zero at z = 0.999958 beside the integrator);
* w_b = 1: the previous revision returned a controller pole at z = -1.3 (the design grid ended at the last
  bin, 0.05 Hz short of Nyquist, where the controller's pole crossed the circle unseen); now the design
  grid reaches Nyquist and the loop is stable on the models.

The check itself: the previous revision's w_b = 5 controller (its integrator cancelled below the first
bin) fails the W1 S check below the data; a bound that breaks below the data only by a factor the
extrapolation could be wrong by is unverified, never passed; the lower bound that decides "failed" holds
for sampled plants within 20 dB of the extrapolation; the extrapolation itself is within its 2 std of the
models down to 1e-4 Hz.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from _examples import EXAMPLES, load_example, loop_radius, reference_step
from frdsynth.controller import Controller
from frdsynth.frd import FRD
from frdsynth.io.spec_toml import parse_spec
from frdsynth.maps import Evaluator
from frdsynth.parametrization import INTEGRATOR, Parametrization, theta_of
from frdsynth.pipeline import PlantSource, design
from frdsynth.spec import HinfConstraint, Spec, Weight
from frdsynth.verify import CheckStatus, estimate_poles_at_one, verify_design
from frdsynth.verify.below import GAIN_DOUBT, certain_level
from frdsynth.verify.extrapolation import extrapolate

SPEC_FILE = EXAMPLES / "lab_plant" / "spec_bandwidth.toml"
PERIOD = 511
NOISE_REL, NOISE_ABS = 2e-3, 5e-4  # std of the noisy variant: 0.2 % of |G| plus a floor (17 % of |G| at 20 Hz)
BELOW_HZ = np.geomspace(1e-4, 0.0978, 2000)
# the previous revision's w_b = 5 design on the committed records (README: "integrator cancelled below the
# first bin"): verified on the 255 points, a zero at z = 0.999958 beside its integrator
CANCELLED = Controller.from_polynomials(
    [1.0, -1.6795786739346825, -0.20076850753777742, 1.5067580461245655, -0.6264108646521055],
    [[4.040713407903692, -7.952880492001222, 0.5304832945288309, 7.123409406682558, -3.7417034624247805]],
    0.02, ("u",))


def _gen():
    return load_example("lab_plant", "make_records.py")


def lab_frd(noise: bool, seed: int = 3) -> FRD:
    gen = _gen()
    f = np.arange(1, PERIOD // 2 + 1) / (PERIOD * gen.TS)
    G = np.stack([gen.frequency_response(op, f) for op in gen.POINTS])[:, None, :]
    if not noise:
        return FRD(2 * np.pi * f, G, gen.TS, tuple(op.name for op in gen.POINTS), ("u",))
    std = NOISE_REL * np.abs(G) + NOISE_ABS
    rng = np.random.default_rng(seed)
    G = G + std * (rng.standard_normal(G.shape) + 1j * rng.standard_normal(G.shape)) / np.sqrt(2)
    return FRD(2 * np.pi * f, G, gen.TS, tuple(op.name for op in gen.POINTS), ("u",), std=std)


def _spec_file(w_b: float):
    text = SPEC_FILE.read_text().replace("num = [0.5, 2.5]", f"num = [0.5, {0.5 * w_b}]")
    return parse_spec(tomllib.loads(text), src="spec_bandwidth.toml")


def _design(frd: FRD, w_b: float):
    sf = _spec_file(w_b)
    param = Parametrization(4, frd.channel_names, frd.Ts, fixed_den=INTEGRATOR)
    return design(PlantSource.measured(frd), sf.spec, param, spectra=lambda om: sf.spectra(om, frd.n_plants),
                  iterations=sf.options["iterations"])


def _model_levels(K: Controller, w_b: float, freq_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """max over ``freq_hz`` of |W1 S| and |U|/5 per operating point on the models (the spec's numbers)."""
    gen = _gen()
    s = 2j * np.pi * freq_hz
    W1 = np.abs(0.5 * (s + w_b) / (s + 1e-5))
    Kf = K.freq_response(2 * np.pi * freq_hz)[0]
    w1, u = [], []
    for op in gen.POINTS:
        S = 1 / (1 + gen.frequency_response(op, freq_hz) * Kf)
        w1.append(np.max(W1 * np.abs(S)))
        u.append(np.max(np.abs(Kf * S)) / 5)
    return np.array(w1), np.array(u)


def _named_below(checks) -> bool:
    return any("below the data" in c.detail and c.status is not CheckStatus.PASSED for c in checks)


@pytest.mark.parametrize("noise", [False, True], ids=["exact", "noisy"])
def test_bandwidth_design_holds_below_the_data_or_says_so(noise):
    frd = lab_frd(noise)
    d = _design(frd, 5.0)
    K = d.controller
    gen = _gen()
    w1_below, u_below = _model_levels(K, 5.0, BELOW_HZ)
    w1_band, u_band = _model_levels(K, 5.0, np.geomspace(frd.freq_hz[0], frd.freq_hz[-1], 20_000))
    # never a pass with the bound broken on the models below the band
    if np.any(w1_below >= 1) or np.any(u_below >= 1):
        assert not d.verification.passed and _named_below(d.verification.checks), w1_below
        return
    if not d.verification.passed:
        assert _named_below(d.verification.checks) or not all(c.passed for c in d.verification.checks)
        return
    assert np.all(w1_band < 1) and np.all(u_band < 1), (w1_band, u_band)
    for op in gen.POINTS:
        b, a = gen.discrete(op)
        assert loop_radius(b, a, K) < 1, op.name
        y = reference_step(b, a, K, int(round(20 / gen.TS)))
        assert abs(y[-1] - 1) < 0.02, (op.name, y[-1])
    # the H-infinity checks say how far down the bound holds on the extrapolated plant (extra evidence)
    hinf = [c for c in d.verification.checks if c.constraint in ("W1 S", "|U| <= 5")]
    assert all("holds on the extrapolated plant down to" in c.detail for c in hinf)
    # the extrapolated points are design points but never measured ones
    res = d.synthesis
    assert res.extrapolated_omega.size > 0 and np.all(np.isin(res.design_omega, frd.omega))
    assert d.settings["design_points"] == res.design_omega.size
    assert all(c.evidence["design_points"] == res.design_omega.size for c in hinf)


def test_low_bandwidth_design_is_stable_on_the_models():
    """w_b = 1: the previous revision's design grid ended at the last bin (24.95 Hz), and a controller pole
    walked step by step to z = -0.998 and across the circle to -1.3 between it and Nyquist (25 Hz)."""
    frd = lab_frd(True)
    d = _design(frd, 1.0)
    K = d.controller
    gen = _gen()
    poles = np.roots(K.den)
    assert np.all(np.abs(poles[np.abs(poles - 1) > 1e-9]) < 1), poles
    for op in gen.POINTS:
        assert loop_radius(*gen.discrete(op), K) < 1, op.name
    stability = [c for c in d.verification.checks if c.kind is not None and c.kind.value == "stability-winding"]
    assert stability and all(c.status is not CheckStatus.FAILED for c in stability)


def _verify(K: Controller, spec: Spec, frd: FRD):
    param = Parametrization(4, frd.channel_names, frd.Ts, fixed_den=INTEGRATOR)
    return verify_design(theta_of(K, param), spec, param, frd=frd, design_omega=frd.omega[::4],
                         poles=estimate_poles_at_one(frd))


def _lab_spec(*extra: HinfConstraint) -> Spec:
    return Spec(hinf=(HinfConstraint("S", Weight.tf([0.5, 2.5], [1.0, 1e-5]), name="W1 S"),
                      HinfConstraint("U", Weight.bound(5.0), channel="u", name="|U| <= 5"), *extra), margin=0.01)


def test_a_cancelled_integrator_fails_below_the_data():
    frd = lab_frd(True)
    w1, _ = _model_levels(CANCELLED, 5.0, BELOW_HZ)
    assert np.all(w1 > 10)  # the truth: far above the bound below the first bin
    ver = _verify(CANCELLED, _lab_spec(), frd)
    w1s = next(c for c in ver.checks if c.constraint == "W1 S")
    assert w1s.status is CheckStatus.FAILED, w1s.detail
    assert "below the data" in w1s.detail and "extrapolat" in w1s.detail
    below = w1s.evidence["below_data"]
    assert below["max_level"] > 10 and below["certain_level"] >= 1 and below["band_hz"][1] < frd.freq_hz[0]


def test_a_bound_broken_below_the_data_by_less_than_the_doubt_is_unverified():
    """A weight twice W1 below 0.002 Hz (1 above 0.1 Hz): the designed controller meets W1 S with some room
    below the data, not twice; the models break it there, and the check must say unverified (not failed:
    a plant 20 dB stronger below its data would meet it), never passed."""
    frd = lab_frd(True)
    K = _design(frd, 5.0).controller
    boost = HinfConstraint("S", Weight.tf(np.polymul([0.5, 2.5], [1.0, 0.02]), np.polymul([1.0, 1e-5], [1.0, 0.01])),
                           name="2 W1 S below 0.002 Hz")
    gen = _gen()
    Wb = boost.weight.magnitude(2 * np.pi * BELOW_HZ)
    Kf = K.freq_response(2 * np.pi * BELOW_HZ)[0]
    truth = max(np.max(Wb / np.abs(1 + gen.frequency_response(op, BELOW_HZ) * Kf)) for op in gen.POINTS)
    assert 1 < truth < GAIN_DOUBT / 2, truth
    check = next(c for c in _verify(K, _lab_spec(boost), frd).checks if c.constraint == boost.name)
    assert check.status is CheckStatus.UNVERIFIED, check.detail
    assert "below the data" in check.detail and "not confirmed" in check.detail


def test_the_certain_level_bounds_every_plant_within_the_gain_doubt():
    """certain_level is a lower bound of |W M| for S, U and T over plants whose gain lies within 20 dB of the
    extrapolation at any phase: sampled plants (gain factors in [1/10, 10], random phases) never go below."""
    frd = lab_frd(False)
    ext = extrapolate(frd, estimate_poles_at_one(frd))
    efrd = ext.frd(ext.below_omega())
    param = Parametrization(4, ("u",), frd.Ts, fixed_den=INTEGRATOR)
    theta = theta_of(CANCELLED, param)
    rng = np.random.default_rng(0)
    for c in (HinfConstraint("S", Weight.tf([0.5, 2.5], [1.0, 1e-5])),
              HinfConstraint("U", Weight.bound(5.0), channel="u"), HinfConstraint("T", Weight.constant(2.0))):
        spec = Spec(hinf=(c,))
        low = certain_level(Evaluator(efrd, spec, param), theta, c)
        for _ in range(20):
            shape = efrd.response.shape
            factor = GAIN_DOUBT ** rng.uniform(-1, 1, shape) * np.exp(2j * np.pi * rng.uniform(size=shape))
            sampled = FRD(efrd.omega, efrd.response * factor, efrd.Ts, efrd.plant_names, efrd.channel_names)
            level = Evaluator(sampled, spec, param).level(theta, c)
            assert np.all(level >= low * (1 - 1e-9)), c.map


@pytest.mark.parametrize("noise", [False, True], ids=["exact", "noisy"])
def test_the_extrapolation_is_the_models_within_its_std(noise):
    frd = lab_frd(noise)
    ext = extrapolate(frd, estimate_poles_at_one(frd))
    om = 2 * np.pi * BELOW_HZ[BELOW_HZ < frd.freq_hz[0]]
    efrd = ext.frd(om)
    assert np.all(efrd.is_extrapolated) and efrd.std is not None
    truth = np.stack([_gen().frequency_response(op, om / (2 * np.pi)) for op in _gen().POINTS])[:, None]
    assert np.all(np.abs(efrd.response - truth) <= 2 * efrd.std), np.max(np.abs(efrd.response / truth - 1))
    # above the data: the plant negligible up to Nyquist, with a disk of the top points' largest gain
    top = ext.above_omega()
    assert top.size and top[-1] == pytest.approx(np.pi / frd.Ts) and top[0] > frd.omega[-1]
    atop = ext.frd(top)
    assert np.all(atop.response == 0) and np.all(atop.std >= np.abs(frd.response[..., -1:]))


def test_merged_frd_keeps_the_flags_and_the_measured_points():
    frd = lab_frd(True)
    ext = extrapolate(frd, estimate_poles_at_one(frd))
    both = frd.at(np.arange(0, 255, 5)).merged(ext.frd(np.union1d(ext.below_omega(stride=4), ext.above_omega())))
    assert both.n_extrapolated == 15 + 4 and np.all(np.diff(both.omega) > 0)
    assert np.array_equal(both.without_extrapolated().omega, frd.omega[::5])
    assert np.array_equal(both.without_extrapolated().response, frd.response[..., ::5])
    sub = both.at(np.arange(10, 30))
    assert sub.n_extrapolated == int(both.is_extrapolated[10:30].sum())
    with pytest.raises(ValueError):
        ext.frd(frd.omega[:3])  # inside the measured band: no extrapolation
