"""The closed-loop step response from an FRD on the bins of one period (:mod:`frdsynth.step_response`),
against the step response of known discrete loops: a generated plant and controller closed by
python-control's ``feedback`` and simulated through its own polynomials (``_identify_plants``).

The estimate folds the impulse response's part beyond one period into the period and nothing else, so its
error is at most the sum of |h[n]| for n >= N, computed here from the model's impulse response (20 periods
of it: the rest is below 1e-30); without an integrator the extrapolated T(DC) adds at most its own error.
The band of the draws holds the given percentiles at each sample, so a 5-95 % band holds the true response
at 90 % of the samples on average over measurements (measured over 200: 0.90, 0.90 and 0.92 at 2, 5
and 20 % noise).
"""

from __future__ import annotations

import re

import control
import numpy as np
import pytest

import _identify_plants as P
from frdsynth.errors import ValidationError
from frdsynth.step_response import grid_period, step_response

ROUNDING = 1e-12  # the FFT's rounding on steps of size 1 over a thousand samples


def _bins(N: int) -> np.ndarray:
    """The bins k/(N TS), k = 1 ... N//2, in Hz."""
    return np.arange(1, N // 2 + 1) / (N * P.TS)


def _loop(K):
    G = P.plant()
    T = control.feedback(G * K, 1)
    assert np.max(np.abs(T.poles())) < 1  # K stabilises G
    return G, T


def _truth(T, N: int) -> tuple[np.ndarray, float]:
    """The model's step response over N samples and the folded part's bound sum_{n >= N} |h[n]|."""
    h = P.simulate(T, np.r_[1.0, np.zeros(20 * N - 1)])
    return np.cumsum(h[:N]), float(np.sum(np.abs(h[N:])))


def _estimate(G, K, f, **kw):
    return step_response(2 * np.pi * f, P.response(G, f)[None, None], P.response(K, f)[None], P.TS, **kw)


@pytest.mark.parametrize("N", [255, 1023, 1024])
def test_estimate_is_the_step_response_up_to_the_folded_tail(N):
    """PI controller (an integrator: T(DC) = 1); the closed loop's slowest pole, 0.98, settles to 7e-3 in
    255 samples and to 5e-9 in 1023: the error is the folded tail, within its bound."""
    K = P.pi_controller()
    G, T = _loop(K)
    truth, folded = _truth(T, N)
    est = _estimate(G, K, _bins(N), integrator=True)
    assert est.period == N and est.t[1] == pytest.approx(P.TS) and est.band is None and est.draws == 0
    np.testing.assert_array_equal(est.dc, [1.0])
    assert np.max(np.abs(est.step[0] - truth)) <= folded + ROUNDING
    if N == 255:
        assert folded > 1e-3  # the case where the bound matters: not settled, and the tail says so
        assert est.tail_change[0] > 1e-3
    else:
        assert folded < 1e-8 and abs(est.tail_change[0]) < 1e-6  # the loop itself still moves by 5e-7 there
        settle = est.settling_time(0.02)[0]
        assert np.all(np.abs(truth[est.t >= settle] - 1) <= 0.02 + 1e-8)
        assert np.abs(truth[est.t < settle][-1] - 1) > 0.02 - 1e-8
        value, when = est.peak
        assert value[0] == pytest.approx(truth.max(), abs=1e-8) and when[0] == est.t[np.argmax(truth)]


def test_without_an_integrator_the_dc_value_is_extrapolated():
    """A proportional controller: T(DC) = G(1) K / (1 + G(1) K) = 1/3 is extrapolated from the lowest 3
    bins by a + c omega^2; its error is the omega^4 term (measured 4e-6 at N = 255), and a DC error d moves
    the step response by at most d (d/N per sample)."""
    K = control.tf([0.5], [1.0], P.TS)
    G, T = _loop(K)
    N = 255
    truth, folded = _truth(T, N)
    est = _estimate(G, K, _bins(N), integrator=False)
    dc_error = abs(est.dc[0] - T(1).real)
    assert dc_error < 1e-4
    assert np.max(np.abs(est.step[0] - truth)) <= folded + dc_error + ROUNDING


def test_the_band_holds_the_true_response_as_its_percentiles_say():
    """Measured responses G + std (a + j b)/sqrt(2) with std = 5 % of |G| + 1e-3 (the disks of an identified
    FRD), 100 measurements: the 5-95 % band of 200 draws around each holds the true step response at 90 % of
    the samples on average (measured 0.909 for these seeds, 0.902 over 300; one measurement's share has a
    standard deviation of 0.12, so 0.85 is four standard errors of the mean below); the loop settles within
    the period (folded tail 5e-9), so the band covers what the measurement noise does."""
    K = P.pi_controller()
    G, T = _loop(K)
    N = 1023
    truth, folded = _truth(T, N)
    f = _bins(N)
    Gf, Kf = P.response(G, f), P.response(K, f)
    std = 0.05 * np.abs(Gf) + 1e-3
    share = []
    for seed in range(100):
        rng = np.random.default_rng(seed)
        measured = Gf + std * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) / np.sqrt(2)
        est = step_response(2 * np.pi * f, measured[None, None], Kf[None], P.TS, integrator=True,
                            std=std[None, None], seed=seed + 1000)
        lo, hi = est.band[:, 0]
        assert est.draws == 200 and est.percentiles == (5.0, 95.0) and np.all(lo <= hi)
        share.append(np.mean((truth >= lo - folded) & (truth <= hi + folded)))
    assert np.mean(share) >= 0.85


def test_draws_are_seeded_and_per_plant():
    K = P.pi_controller()
    G, _ = _loop(K)
    f = _bins(255)
    Gf = np.stack([P.response(G, f), 1.1 * P.response(G, f)])[:, None]
    std = np.full(Gf.shape, 0.01)
    a, b = (step_response(2 * np.pi * f, Gf, P.response(K, f)[None], P.TS, integrator=True, std=std) for _ in range(2))
    np.testing.assert_array_equal(a.band, b.band)
    assert a.band.shape == (2, 2, 255) and not np.allclose(a.step[0], a.step[1])


@pytest.mark.parametrize("freq_hz, words", [
    (np.geomspace(1, 50, 100), "not 1/(N Ts) for a whole number"),
    (np.delete(_bins(255), 40), "bin 42, not 41"),
    (_bins(255)[1:], "does not start at the first bin"),
    (_bins(255)[:100], "100 bins of a period of N = 255 samples, which has 127"),
])
def test_other_grids_are_refused_with_the_reason(freq_hz, words):
    with pytest.raises(ValidationError, match=re.escape(words)):
        grid_period(2 * np.pi * freq_hz, P.TS)


def test_grid_period_of_the_flexible_stage_and_of_a_prbs():
    assert grid_period(2 * np.pi * np.arange(1, 5001) * 1.0, 1e-4) == 10000  # 1 Hz up to Nyquist at 10 kHz
    assert grid_period(2 * np.pi * _bins(511), P.TS) == 511
