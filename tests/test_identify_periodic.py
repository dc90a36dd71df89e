"""Periodic excitation (:mod:`frdsynth.identify.periodic`, :mod:`frdsynth.identify.excitation`): the period
found only where the signal repeats, the estimate within its stated 3 std of the model, the std
calibrated, a multisine's excited bins only, and fewer than 2 periods refused."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

import _identify_plants as P
from frdsynth.errors import ValidationError
from frdsynth.identify import IdentifySettings, Record, identify
from frdsynth.identify.excitation import multisine, prbs
from frdsynth.identify.periodic import find_period


@pytest.mark.parametrize("bits", range(2, 15))
def test_prbs_is_maximum_length(bits):
    """Every bin but DC has the power (N + 1) of a maximum-length sequence of +-1 (a shorter cycle
    would leave bins empty), and the sequence is balanced (one more +1 than -1)."""
    N = 2**bits - 1
    x = prbs(N)
    assert x.sum() == 1
    np.testing.assert_allclose(np.abs(np.fft.fft(x)[1:]) ** 2, N + 1, rtol=1e-9)


def test_period_is_found_only_where_the_signal_repeats():
    rng = np.random.default_rng(3)
    assert find_period(np.tile(prbs(127), 4)) == 127
    assert find_period(np.tile(multisine(200, [3, 7, 11], rng=rng), 3)) == 200
    assert find_period(np.tile(prbs(127), 4) + 0.01 * rng.standard_normal(508)) == 127  # 0.01 % of its power
    assert find_period(rng.standard_normal(4000)) is None
    # smooth signals change little over a few samples but never come back: no period
    assert find_period(signal.lfilter([0.01], [1, -0.99], rng.standard_normal(4000))) is None
    t = np.arange(4000) * P.TS
    assert find_period(signal.chirp(t, 0.1, t[-1], 20.0)) is None
    assert find_period(np.concatenate([prbs(127), -prbs(127)[::-1]])) is None  # nothing repeats twice


def _prbs_records(G, seed, *, periods=6, noise=0.02):
    u = np.tile(prbs(255, amplitude=1.0), periods)
    return P.open_loop(G, u, noise, np.random.default_rng(seed))


def test_prbs_estimate_is_within_its_3_sigma_and_the_std_is_calibrated():
    """Open loop, PRBS of 255 samples x 6, from rest (the default drops the first period, which holds the
    transient), noise of 2 % of the input's RMS. Per seed, >= 90 % of the points lie within 3 std of
    the model. With M = 5 periods the ratio |error|^2/std^2 follows F(2, 2(M - 1)), of mean
    (M - 1)/(M - 2) = 4/3: the mean over 5 x 127 points has a standard error of about 0.08, so [1.0, 1.7]
    holds unless the std is wrong (a std of |G| alone, sqrt(2) too small, would give 2.7)."""
    G = P.plant(damping=0.1)
    ratios = []
    for seed in P.SEEDS:
        res = identify([_prbs_records(G, seed)])
        assert res.method == "periodic" and res.estimates[0].period == 255 and res.estimates[0].periods == 5
        assert res.estimates[0].period_source == "found"
        z = P.z_scores(res.frd, G)
        assert np.mean(z <= P.WITHIN) >= P.SHARE, seed
        ratios.append(z**2)
    np.testing.assert_allclose(res.frd.freq_hz, np.arange(1, 128) / (255 * P.TS))
    assert 1.0 <= np.mean(ratios) <= 1.7
    np.testing.assert_array_equal(res.periods, [[5]])


def test_multisine_is_estimated_on_its_excited_bins_only():
    """Lines on every third bin: the FRD holds exactly those (the others carry only noise)."""
    G = P.plant()
    lines = np.arange(2, 150, 3)
    for seed in P.SEEDS:
        rng = np.random.default_rng(seed)
        u = np.tile(multisine(300, lines, rng=rng), 5)
        res = identify([P.open_loop(G, u, 0.01, rng)], IdentifySettings(period=300))
        np.testing.assert_allclose(res.frd.freq_hz, lines / (300 * P.TS))
        assert res.estimates[0].excited.sum() == lines.size
        assert np.mean(P.z_scores(res.frd, G) <= P.WITHIN) >= P.SHARE


def test_fewer_than_two_usable_periods_are_refused():
    rec = _prbs_records(P.plant(), 0, periods=2)
    with pytest.raises(ValidationError, match=r"sim: 2 whole period\(s\) of 255 samples in 510 samples, 1 left after "
                                              r"dropping 1 for the transient; the std needs at least 2"):
        identify([rec], IdentifySettings(period=255))
    assert identify([rec], IdentifySettings(period=255, drop_periods=0)).estimates[0].periods == 2


def test_a_period_that_the_input_does_not_repeat_is_refused():
    rec = _prbs_records(P.plant(), 0)
    with pytest.raises(ValidationError, match=r"--period is 200 samples, but 'u' does not repeat with it"):
        identify([rec], IdentifySettings(period=200))
    assert identify([rec], IdentifySettings(periodic=False)).method == "welch"


def test_noise_on_a_measured_input_averages_out():
    """The input is measured with noise of 5 % of its amplitude (its period still shows: what changes
    from period to period is 0.25 % of its power); G = mean(Y)/mean(U), with both means over the
    periods, stays within its 3 std of the model."""
    G = P.plant(damping=0.1)
    for seed in P.SEEDS:
        rng = np.random.default_rng(seed)
        u = np.tile(prbs(255), 6)
        y = P.simulate(G, u) + 0.02 * rng.standard_normal(u.size)
        measured = u + 0.05 * rng.standard_normal(u.size)
        res = identify([Record("sim", "p", P.TS, measured[:, None], ("u",), y)])
        assert res.estimates[0].period == 255
        assert np.mean(P.z_scores(res.frd, G) <= P.WITHIN) >= P.SHARE, seed
