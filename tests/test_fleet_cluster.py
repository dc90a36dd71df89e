"""The fleet's distance (fleet/distance.py) and its k-medoids clustering (fleet/cluster.py)."""

import numpy as np
import pytest

from frdsynth.errors import ValidationError
from frdsynth.fleet.cluster import Clustering, cluster, design_members, embedding_2d
from frdsynth.fleet.distance import cross_distance, distance_matrix
from frdsynth.frd import FRD
from frdsynth.hdd import benchmark_frd, design_grid

TS = 1e-4
OMEGA = np.linspace(2 * np.pi * 10, np.pi / TS, 120)  # 10 Hz .. 5 kHz
BAND = (0.0, 1e6)


def _frd(response):
    return FRD(OMEGA, response, TS)


def _random_units(rng, n, channels=2):
    mag = np.exp(rng.normal(0, 1.5, (n, channels, OMEGA.size)))  # magnitudes over decades
    return mag * np.exp(2j * np.pi * rng.random((n, channels, OMEGA.size)))


def _naive(resp, kind):
    n = resp.shape[0]
    D = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            a, b = resp[i], resp[j]
            if kind == "relative":
                D[i, j] = np.max(np.abs(a - b) / np.maximum(np.abs(a), np.abs(b)))
            else:
                A, B = np.sum(np.abs(a) ** 2, 0), np.sum(np.abs(b) ** 2, 0)
                c = np.sum(a * b.conj(), 0)
                num = np.sum(np.abs(a - b) ** 2, 0) + A * B - np.abs(c) ** 2
                D[i, j] = np.sqrt(np.max(np.maximum(num, 0) / ((1 + A) * (1 + B))))
    np.fill_diagonal(D, 0)
    return D


@pytest.mark.parametrize("kind", ["chordal", "relative"])
def test_distance_is_a_metric_and_matches_the_definition(kind):
    rng = np.random.default_rng(1)
    resp = _random_units(rng, 40)
    D = distance_matrix(_frd(resp), band_hz=BAND, kind=kind)
    np.testing.assert_allclose(D, _naive(resp, kind), rtol=1e-12, atol=1e-15)  # the tiles cover all pairs
    assert np.array_equal(D, D.T) and np.all(np.diag(D) == 0)
    assert D.max() <= (1.0 if kind == "chordal" else 2.0) + 1e-12
    slack = D[:, :, None] + D[None, :, :] - D[:, None, :]  # d(i,j) + d(j,k) - d(i,k)
    assert slack.min() >= -1e-12
    np.testing.assert_allclose(cross_distance(_frd(resp[:7]), _frd(resp), band_hz=BAND, kind=kind), D[:7],
                               rtol=1e-12, atol=1e-15)


def test_closed_form_pairs():
    rng = np.random.default_rng(2)
    ga = _random_units(rng, 1, channels=1)[0]
    eps = 0.1
    resp = np.stack([ga, (1 + eps) * ga])
    # relative: |eps G| / |(1 + eps) G| at every frequency
    assert distance_matrix(_frd(resp), band_hz=BAND, kind="relative")[0, 1] == pytest.approx(eps / (1 + eps),
                                                                                              rel=1e-13)
    # chordal of x and (1 + eps) x: eps |x| / sqrt((1 + |x|^2)(1 + (1 + eps)^2 |x|^2)), largest at
    # |x| = 1/sqrt(1 + eps): eps / (2 + eps)
    flat = np.stack([np.full(OMEGA.size, 1 / np.sqrt(1 + eps)), np.full(OMEGA.size, np.sqrt(1 + eps))])
    assert distance_matrix(_frd(flat), band_hz=BAND)[0, 1] == pytest.approx(eps / (2 + eps), rel=1e-13)
    # two channels: the chordal distance sees the row vector, not each channel alone
    two = np.zeros((2, 2, OMEGA.size), complex)
    two[0, 0], two[1, 1] = 1.0, 1.0  # orthogonal unit rows: 1 - |1 + 0|^2 / 4 = 3/4
    assert distance_matrix(_frd(two), band_hz=BAND)[0, 1] == pytest.approx(np.sqrt(0.75), rel=1e-14)


def test_scaling_and_band():
    rng = np.random.default_rng(3)
    resp = _random_units(rng, 6)
    D = distance_matrix(_frd(resp), band_hz=BAND, kind="relative")
    np.testing.assert_allclose(distance_matrix(_frd(resp * (3e-7 - 2e-7j)), band_hz=BAND, kind="relative"), D,
                               rtol=1e-12)
    s = np.array([10.0, 0.1])
    np.testing.assert_allclose(distance_matrix(_frd(resp * s[:, None]), band_hz=BAND),
                               distance_matrix(_frd(resp), band_hz=BAND, scale=s), rtol=1e-12)
    band = (100.0, 1000.0)
    outside = (OMEGA / (2 * np.pi) < 100) | (OMEGA / (2 * np.pi) > 1000)
    changed = resp.copy()
    changed[:, :, outside] *= 5.0
    np.testing.assert_array_equal(distance_matrix(_frd(changed), band_hz=band), distance_matrix(_frd(resp), band_hz=band))
    with pytest.raises(ValidationError, match="no frequency"):
        distance_matrix(_frd(resp), band_hz=(6000.0, 7000.0))
    with pytest.raises(ValidationError, match="band_hz"):
        distance_matrix(_frd(resp), band_hz=(1000.0, 100.0))
    with pytest.raises(ValidationError, match="kind"):
        distance_matrix(_frd(resp), kind="euclid")
    with pytest.raises(ValidationError, match="scale"):
        distance_matrix(_frd(resp), scale=[1.0])


def test_benchmark_cases_group_by_temperature():
    # the PZT gain (5 %) moves a case far less than the temperature (4-6 % on every resonance)
    D = distance_matrix(benchmark_frd(design_grid(300)))
    cl = cluster(D, 3, 0)
    groups = {tuple(int(i) for i in cl.members(c)) for c in range(3)}
    assert groups == {(0, 3, 6), (1, 4, 7), (2, 5, 8)}  # LT, RT, HT
    assert D[0, 3] < 0.1 < D[0, 1]


def _blobs(rng, sizes, spread=0.2):
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]])[: len(sizes)]
    pts = np.vstack([c + spread * rng.standard_normal((s, 2)) for c, s in zip(centres, sizes)])
    truth = np.repeat(np.arange(len(sizes)), sizes)
    perm = rng.permutation(truth.size)
    pts, truth = pts[perm], truth[perm]
    return np.linalg.norm(pts[:, None] - pts[None], axis=2), truth


def test_cluster_recovers_separated_groups_deterministically():
    rng = np.random.default_rng(4)
    D, truth = _blobs(rng, [30, 20, 25, 15])
    cl = cluster(D, 4, seed=7)
    assert isinstance(cl, Clustering) and cl.k == 4
    # the same partition up to the numbering
    assert len({(a, b) for a, b in zip(truth, cl.labels)}) == 4
    assert sorted(cl.sizes.tolist()) == [15, 20, 25, 30] and cl.sizes.sum() == D.shape[0]
    assert np.all(np.diff(cl.medoids) > 0) and np.all(cl.labels[cl.medoids] == np.arange(4))
    assert cl.loss == pytest.approx(sum(D[i, cl.medoids[cl.labels[i]]] for i in range(D.shape[0])))
    for seed in (7, 8):
        again = cluster(D, 4, seed=seed)
        assert np.array_equal(again.labels, cl.labels) and np.array_equal(again.medoids, cl.medoids)
    for c in range(4):  # each medoid is its cluster's 1-medoid
        m = cl.members(c)
        assert cl.medoids[c] == m[np.argmin(D[np.ix_(m, m)].sum(axis=1))]


def test_cluster_edge_cases_and_validation():
    rng = np.random.default_rng(5)
    D, _ = _blobs(rng, [6, 5])
    one = cluster(D, 1, 0)
    assert one.medoids.tolist() == [int(np.argmin(D.sum(axis=1)))] and np.all(one.labels == 0)
    for k in (11, 50):
        each = cluster(D, k, 0)
        assert each.k == 11 and each.labels.tolist() == list(range(11)) and each.loss == 0
    assert cluster(np.zeros((1, 1)), 3, 0).k == 1
    bad = D.copy()
    bad[0, 1] += 1.0
    for M, words in ((bad, "symmetric"), (-D, "negative"), (D[:3], "square"), (D + 1, "diagonal"),
                     (np.where(D > 5, np.nan, D), "NaN")):
        with pytest.raises(ValidationError, match=words):
            cluster(M, 2, 0)
    for k in (0, 2.5, True):
        with pytest.raises(ValidationError, match="k must be"):
            cluster(D, k, 0)
    with pytest.raises(ValidationError, match="seed"):
        cluster(D, 2, -1)


def test_design_members_farthest_point_rule():
    x = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 10.0, 5.0, 6.0, 7.0, 8.0])  # one cluster on a line
    D = np.abs(x[:, None] - x[None])
    cl = cluster(D, 1, 0)
    medoid = int(cl.medoids[0])
    assert x[medoid] == 4.0
    # the medoid 4 (tied with 5: the smaller index), then the farthest: 10, then 0, then the one farthest
    # from {0, 4, 10}: 7 (3 from 4 and 10), then 2 (2 from 0 and 4), then all are 1 away: the first, 1
    picks = design_members(D, cl, 0, max_members=6)
    assert x[picks].tolist() == [4.0, 10.0, 0.0, 7.0, 2.0, 1.0]
    everyone = design_members(D, cl, 0, max_members=50)
    assert sorted(everyone.tolist()) == list(range(10)) and everyone[0] == medoid
    assert design_members(D, cl, 0, max_members=1).tolist() == [medoid]
    dup = np.zeros((4, 4))  # identical units: no unit twice
    assert sorted(design_members(dup, cluster(dup, 1, 0), 0, max_members=3).tolist()) == [0, 1, 2]
    with pytest.raises(ValidationError, match="cluster"):
        design_members(D, cl, 1)
    with pytest.raises(ValidationError, match="max_members"):
        design_members(D, cl, 0, max_members=0)


def test_embedding_recovers_planar_configurations():
    rng = np.random.default_rng(6)
    D, _ = _blobs(rng, [8, 7, 9])
    X = embedding_2d(D)
    assert X.shape == (24, 2)
    np.testing.assert_allclose(np.linalg.norm(X[:, None] - X[None], axis=2), D, atol=1e-9)
    assert embedding_2d(np.zeros((1, 1))).shape == (1, 2)
