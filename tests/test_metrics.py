"""Evaluation metrics (Guo et al. 2022 / T2M-GPT protocol) against values computed by hand."""
import math

import numpy as np
import pytest

from eval import metrics
from motiongen.core.errors import MotionGenError

# Four motions on a square, four texts placed so their own motion ranks 1, 1, 2, 3 in the batch:
#   t2 = (0, 4): m0 at 4, m2 (own) at 6, m1 at 10.77, m3 at 11.66        -> rank 2
#   t3 = (2, 7): m2 at 3.61, m0 at 7.28, m3 (own) at 8.54, m1 at 10.63   -> rank 3
MOTIONS = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0]])
TEXTS = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 4.0], [2.0, 7.0]])


def test_euclidean_distance_matrix():
    d = metrics.euclidean_distance_matrix(TEXTS, MOTIONS)
    np.testing.assert_allclose(d[3], [math.sqrt(53), math.sqrt(113), math.sqrt(13), math.sqrt(73)])
    assert (metrics.euclidean_distance_matrix(MOTIONS, MOTIONS).diagonal() == 0).all()  # no NaN from rounding


def test_r_precision_not_saturated():
    assert metrics.r_precision(TEXTS, MOTIONS, batch_size=4) == pytest.approx([0.5, 0.75, 1.0])
    assert metrics.r_precision(TEXTS, MOTIONS, batch_size=4, top_k=1) == pytest.approx([0.5])
    assert metrics.mm_dist(TEXTS, MOTIONS, batch_size=4) == pytest.approx((0 + 0 + 6 + math.sqrt(73)) / 4)
    # Batches of 2 ([0,1], [2,3]): only t3 misses at top-1 (m2 is nearer than its own m3).
    assert metrics.r_precision(TEXTS, MOTIONS, batch_size=2, top_k=2) == pytest.approx([0.75, 1.0])


def test_r_precision_drops_incomplete_last_batch():
    texts = np.concatenate([TEXTS, [[100.0, 100.0], [-50.0, 3.0]]])
    motions = np.concatenate([MOTIONS, [[-7.0, 0.0], [40.0, 40.0]]])
    assert metrics.r_precision(texts, motions, batch_size=4) == pytest.approx([0.5, 0.75, 1.0])
    assert metrics.mm_dist(texts, motions, batch_size=4) == pytest.approx(metrics.mm_dist(TEXTS, MOTIONS, 4))
    top, mm = metrics.matching_stats(texts, motions, batch_size=4)
    assert top == pytest.approx([0.5, 0.75, 1.0]) and mm == pytest.approx((6 + math.sqrt(73)) / 4)


def test_r_precision_default_batch_of_32():
    rng = np.random.default_rng(0)
    motions = rng.normal(size=(70, 8))
    texts = motions + rng.normal(size=(70, 8)) * 0.01  # each text next to its own motion
    assert metrics.r_precision(texts, motions) == pytest.approx([1.0, 1.0, 1.0])
    # Shuffled pairing: chance level is k/32 on average, far below 1.
    top = metrics.r_precision(texts, motions[rng.permutation(70)])
    assert top[2] < 0.5 and top[0] <= top[1] <= top[2]


def test_fid_hand_values():
    # 1-D: means 1 and 3, variances (ddof=1) 2 and 8: 4 + 2 + 8 - 2*sqrt(16) = 6.
    assert metrics.fid(np.array([[0.0], [2.0]]), np.array([[1.0], [5.0]])) == pytest.approx(6.0)
    rng = np.random.default_rng(1)
    x = rng.normal(size=(400, 5))
    assert metrics.fid(x, x) == pytest.approx(0.0, abs=1e-8)
    shift = np.array([0.5, -1.0, 0.0, 2.0, 0.3])
    # Same covariance, moved mean: exactly the squared mean shift.
    assert metrics.fid(x + shift, x) == pytest.approx(float(shift @ shift), rel=1e-6)
    # Independent draws from two shifted Gaussians: approximately the squared shift.
    y = rng.normal(size=(20000, 5)) + shift
    z = rng.normal(size=(20000, 5))
    assert metrics.fid(y, z) == pytest.approx(float(shift @ shift), abs=0.05)
    # More dimensions than samples (singular covariances) still gives a finite value.
    few = rng.normal(size=(4, 10))
    assert abs(metrics.fid(few, few)) < 1e-3


def test_frechet_distance_from_statistics():
    mu, cov = metrics.activation_statistics(np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]]))
    np.testing.assert_allclose(mu, [2 / 3, 2 / 3])
    assert metrics.frechet_distance(mu, cov, mu + [3.0, 4.0], cov) == pytest.approx(25.0)


def test_diversity():
    assert metrics.diversity(np.ones((50, 4))) == 0.0
    # One-hot rows: distinct rows are sqrt(2) apart; with N >> times almost every pair is distinct.
    onehot = np.eye(2000)
    assert metrics.diversity(onehot, times=300) == pytest.approx(math.sqrt(2), rel=0.02)
    # The sampling protocol: two independent draws of `times` indices without replacement.
    rng = np.random.default_rng(2)
    emb = rng.normal(size=(40, 3))
    r = np.random.default_rng(7)
    a, b = r.choice(40, 30, replace=False), r.choice(40, 30, replace=False)
    expected = np.linalg.norm(emb[a] - emb[b], axis=1).mean()
    assert metrics.diversity(emb, times=30, seed=7) == pytest.approx(expected)
    # Fewer motions than times + 1: N - 1 pairs.
    r = np.random.default_rng(0)
    a, b = r.choice(40, 39, replace=False), r.choice(40, 39, replace=False)
    assert metrics.diversity(emb) == pytest.approx(np.linalg.norm(emb[a] - emb[b], axis=1).mean())
    assert metrics.diversity(emb, seed=3) == metrics.diversity(emb, seed=3)


def test_multimodality():
    K = 12
    same = np.zeros((3, K, 4))
    assert metrics.multimodality(same) == 0.0
    # Text i's generations are one-hot rows scaled by a_i: distinct ones are a_i*sqrt(2) apart, and the
    # pair draw is shared by all texts, so the result is linear in mean(a).
    base = np.broadcast_to(np.eye(K), (3, K, K))
    ones = metrics.multimodality(base * 1.0, times=10, seed=5)
    scaled = metrics.multimodality(base * np.array([1.0, 2.0, 6.0])[:, None, None], times=10, seed=5)
    assert scaled == pytest.approx(3.0 * ones)
    r = np.random.default_rng(5)
    a, b = r.choice(K, 10, replace=False), r.choice(K, 10, replace=False)
    assert ones == pytest.approx(math.sqrt(2) * np.mean(a != b))
    # K <= times: K - 1 pairs.
    assert metrics.multimodality(np.eye(2)[None] * 3.0, times=10) in (0.0, pytest.approx(3 * math.sqrt(2)))


def test_mean_ci():
    mean, ci = metrics.mean_ci([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5
    assert ci == pytest.approx(1.96 * math.sqrt(1.25) / 2)  # std ddof=0
    m, c = metrics.mean_ci(np.array([[0.5, 0.7, 0.8], [0.5, 0.9, 1.0]]))
    np.testing.assert_allclose(m, [0.5, 0.8, 0.9])
    np.testing.assert_allclose(c, [0.0, 1.96 * 0.1 / math.sqrt(2), 1.96 * 0.1 / math.sqrt(2)])
    assert metrics.mean_ci([3.0]) == (3.0, 0.0)


def test_bad_inputs_rejected():
    good = np.zeros((40, 4))
    cases = [
        (lambda: metrics.fid(np.zeros(10), good), "shape"),
        (lambda: metrics.fid(good, np.zeros((40, 5))), "dimensions differ"),
        (lambda: metrics.fid(np.zeros((1, 4)), good), "at least 2"),
        (lambda: metrics.fid(np.full((5, 4), np.nan), good), "NaN"),
        (lambda: metrics.r_precision(good, np.zeros((40, 3))), "same shape"),
        (lambda: metrics.r_precision(good[:10], good[:10]), "at least batch_size=32"),
        (lambda: metrics.r_precision(good, good, batch_size=2, top_k=3), "top_k"),
        (lambda: metrics.mm_dist(good, good, batch_size=0), "batch_size"),
        (lambda: metrics.mm_dist(np.zeros((40, 4, 1)), good), "shape"),
        (lambda: metrics.diversity(np.zeros((1, 4))), "at least 2"),
        (lambda: metrics.diversity(good, times=0), "times"),
        (lambda: metrics.multimodality(good), "shape"),
        (lambda: metrics.multimodality(np.zeros((3, 1, 4))), "at least 2 generations"),
        (lambda: metrics.mean_ci([]), "at least one"),
        (lambda: metrics.mean_ci([1.0, float("inf")]), "NaN or inf"),
        (lambda: metrics.diversity([["a", "b"]]), "numeric"),
    ]
    for fn, msg in cases:
        with pytest.raises(MotionGenError, match=msg):
            fn()


def test_wilson_interval_known_values():
    m = metrics.wilson(0, 10)
    assert (m["mean"], m["lo"], m["k"], m["n"]) == (0.0, 0.0, 0, 10)
    assert m["hi"] == pytest.approx(0.2775, abs=1e-4)
    m = metrics.wilson(5, 10)
    assert m["mean"] == 0.5 and m["lo"] == pytest.approx(0.2366, abs=1e-4) and m["hi"] == pytest.approx(0.7634, abs=1e-4)
    m = metrics.wilson(10, 10)  # mirror image of 0/10
    assert m["hi"] == 1.0 and m["lo"] == pytest.approx(1 - 0.2775, abs=1e-4)
    m = metrics.wilson(1, 1)
    assert m["lo"] == pytest.approx(0.2065, abs=1e-4)
    assert metrics.wilson(0, 0) is None
    with pytest.raises(MotionGenError):
        metrics.wilson(3, 2)


def test_bootstrap_mean_over_sequences():
    # pooled over the values (not a mean of per-sequence means), the interval from resampling whole sequences
    m = metrics.bootstrap_mean([[1.0, 3.0], [5.0], []])
    assert m["mean"] == pytest.approx(3.0) and m["n"] == 3 and m["groups"] == 2
    assert 1.0 <= m["lo"] <= m["mean"] <= m["hi"] <= 5.0
    c = metrics.bootstrap_mean([[2.0], [2.0, 2.0], [2.0]])
    assert c["lo"] == c["hi"] == c["mean"] == 2.0
    one = metrics.bootstrap_mean([[4.0, 6.0]])  # computed once: no interval
    assert one["mean"] == 5.0 and one["lo"] is None and one["hi"] is None
    assert metrics.bootstrap_mean([[], []]) is None
    # many independent single values: about the normal interval mean ± 1.96 sd / sqrt(n)
    x = np.random.default_rng(1).normal(size=400)
    b = metrics.bootstrap_mean([[v] for v in x])
    half = 1.96 * x.std() / np.sqrt(len(x))
    assert (b["hi"] - b["lo"]) / 2 == pytest.approx(half, rel=0.15)
    assert metrics.bootstrap_mean([[v] for v in x]) == b  # seeded
