"""Non-periodic excitation (:mod:`frdsynth.identify.welch`): H1 and the coherence equal scipy's Welch
spectra, the std from the coherence is calibrated (the complex value's, not |G|'s alone), the estimate
lies within its stated 3 std of the model, and the overlap's equivalent segment count is Welch's."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

import _identify_plants as P
from frdsynth.errors import ValidationError
from frdsynth.identify import IdentifySettings, identify
from frdsynth.identify import welch as W


def test_equivalent_segments_of_hann_at_half_overlap():
    """Welch (1967): rho = 1/6 for the Hann window at 50 % overlap, so n_eff = K/(1 + 2 (1 - 1/K)/36)."""
    for K in (2, 15, 200):
        assert W.equivalent_segments(K, 1024) == pytest.approx(K / (1 + 2 * (1 - 1 / K) / 36), rel=1e-3)
    assert W.equivalent_segments(1, 1024) == 1


def test_default_segment_leaves_at_least_15_segments():
    for n in (1000, 40_000, 123_457):
        L = W.default_segment(n)
        assert L & (L - 1) == 0 and W.segments(n, L) >= W.TARGET_SEGMENTS > W.segments(n, 2 * L)


def _noise_record(G, seed, n=40_000, noise=0.1):
    rng = np.random.default_rng(seed)
    return P.open_loop(G, rng.standard_normal(n), noise, rng)


def test_h1_and_coherence_are_scipys():
    """Same window (periodic Hann), segment, overlap and detrending as scipy.signal.csd/coherence:
    G = P_uy/P_uu and gamma^2 = |P_uy|^2/(P_uu P_yy) to rounding."""
    rec = _noise_record(P.plant(), 0)
    res = identify([rec], IdentifySettings(segment=1024))
    u, y = rec.input("u"), rec.y
    kw = dict(fs=1 / P.TS, nperseg=1024, noverlap=512)
    f, Puy = signal.csd(u, y, **kw)
    _, Puu = signal.welch(u, **kw)
    _, coh = signal.coherence(u, y, **kw)
    np.testing.assert_allclose(res.frd.freq_hz, f[1:])
    np.testing.assert_allclose(res.frd.response[0, 0], (Puy / Puu)[1:], rtol=1e-9)
    np.testing.assert_allclose(res.coherence[0, 0], coh[1:], rtol=1e-9)


def test_random_excitation_estimate_is_within_its_3_sigma_and_the_std_is_calibrated():
    """White-noise input, 40 000 samples, output noise of 10 % of the input's RMS, default segment (4096
    samples, 18 segments, n_d = 16.1). Per seed >= 90 % within 3 std. |error|^2/std^2 follows about
    F(2, 2 n_d), of mean 1.07; the mean over 5 x 2048 points has a standard error near 0.015, so
    [0.9, 1.25] holds unless the std is wrong (Bendat & Piersol's std of |G| used as the complex std
    would give 2.1)."""
    G = P.plant(damping=0.2)
    ratios = []
    for seed in P.SEEDS:
        res = identify([_noise_record(G, seed)])
        e = res.estimates[0]
        assert (res.method, e.segment, e.segments) == ("welch", 4096, 18)
        assert e.n_d == pytest.approx(W.equivalent_segments(18, 4096) * 17 / 18)
        z = P.z_scores(res.frd, G)
        assert np.mean(z <= P.WITHIN) >= P.SHARE, seed
        ratios.append(z**2)
    assert 0.9 <= np.mean(ratios) <= 1.25


def test_too_few_segments_are_refused():
    rec = _noise_record(P.plant(), 0, n=1000)
    with pytest.raises(ValidationError, match=r"sim: 1000 samples give 2 segment\(s\) of 512 at 50 % overlap; the "
                                              r"Welch estimate needs at least 4"):
        identify([rec], IdentifySettings(segment=512))
