"""Closed loop (:mod:`frdsynth.identify`): with the excitation r added at the plant input, the estimate
through r is within its stated 3 std of the plant, while the direct Y/U is biased towards -1/K where the
noise fed back through the controller dominates the input; periodic excitation locked to r likewise."""

from __future__ import annotations

import numpy as np

import _identify_plants as P
from frdsynth.identify import IdentifySettings, identify
from frdsynth.identify.excitation import prbs

NOISE = 3.0  # output noise RMS, the excitation's RMS is 1: K (an integrator) makes it dominate u at low f


def _loop():
    G, K = P.plant(), P.pi_controller()
    S = 1 / (1 + G * K)
    assert np.all(np.abs(S.poles()) < 1)  # K stabilises G
    return G, K


def test_welch_through_r_is_unbiased_where_y_over_u_is_drawn_to_minus_one_over_k():
    """White r, 100 000 samples, segments of 1024 (194 segments, n_d about 183). Where the fed-back noise
    dominates the input (|K| RMS(v) > 2 RMS(r): the 7 bins below 0.8 Hz), the direct estimate is outside
    its stated 3 std on most points and nearer -1/K than G; through r, >= 90 % of all points lie within
    3 std for every seed, and of those 7 x 5 bins too (pooled: a bin's 1-in-100 miss is 14 % of 7)."""
    G, K = _loop()
    settings = IdentifySettings(segment=1024)
    hits = []
    for seed in P.SEEDS:
        rng = np.random.default_rng(seed)
        r = rng.standard_normal(100_000)
        through = identify([P.closed_loop(G, K, r, NOISE, np.random.default_rng(seed + 100))], settings)
        direct = identify([P.closed_loop(G, K, r, NOISE, np.random.default_rng(seed + 100), reference=False)],
                          settings)
        assert through.estimates[0].closed_loop and not direct.estimates[0].closed_loop
        assert np.mean(P.z_scores(through.frd, G) <= P.WITHIN) >= P.SHARE, seed
        f = direct.frd.freq_hz
        fed_back = np.abs(P.response(K, f)) * NOISE > 2.0
        assert fed_back.sum() >= 4
        z = P.z_scores(direct.frd, G)[fed_back]
        assert np.mean(z > P.WITHIN) > 0.5, seed
        est, g, k = direct.frd.response[0, 0][fed_back], P.response(G, f)[fed_back], P.response(K, f)[fed_back]
        assert np.mean(np.abs(est + 1 / k) < np.abs(est - g)) > 0.5, seed
        hits.extend(P.z_scores(through.frd, G)[fed_back] <= P.WITHIN)
    assert np.mean(hits) >= P.SHARE


def test_periodic_excitation_locked_to_r():
    """A PRBS r of 255 samples x 8 (drop 1): the average over periods locked to r is within its 3 std;
    the input u, noisy from the fed-back noise, does not repeat, so only r gives the period."""
    G, K = _loop()
    for seed in P.SEEDS:
        r = np.tile(prbs(255), 8)
        rec = P.closed_loop(G, K, r, 0.3, np.random.default_rng(seed))
        res = identify([rec])
        e = res.estimates[0]
        assert (res.method, e.period, e.periods, e.closed_loop) == ("periodic", 255, 7, True)
        assert np.mean(P.z_scores(res.frd, G) <= P.WITHIN) >= P.SHARE, seed


def test_a_reference_that_is_not_used_is_noted():
    G, K = _loop()
    rec = P.closed_loop(G, K, np.random.default_rng(0).standard_normal(20_000), NOISE, np.random.default_rng(1),
                        reference=False)
    (note,) = identify([rec]).notes
    assert note.startswith("loop holds a reference 'r' that is not used: if the loop was closed, the estimate "
                           "from Y/U is biased towards -1/K") and note.endswith("(give --reference r)")
