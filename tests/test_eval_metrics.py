"""Metrics on constructed embeddings with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from trustmotion import metrics as M
from trustmotion.errors import TrustmotionError


def test_fid_identical_sets_is_zero():
    x = np.random.default_rng(0).normal(size=(500, 16))
    assert M.fid(x, x) == pytest.approx(0.0, abs=1e-6)


def test_fid_shifted_gaussian_matches_closed_form():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2000, 8)) @ rng.normal(size=(8, 8))
    delta = rng.normal(size=8)
    # same samples shifted: equal covariances, so FID = |delta|^2 exactly
    assert M.fid(x, x + delta) == pytest.approx(float(delta @ delta), rel=1e-6)


def test_frechet_distance_commuting_covariances_closed_form():
    rng = np.random.default_rng(2)
    q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    a, b = rng.uniform(0.1, 3, 6), rng.uniform(0.1, 3, 6)
    s1, s2 = q @ np.diag(a) @ q.T, q @ np.diag(b) @ q.T
    mu1, mu2 = rng.normal(size=6), rng.normal(size=6)
    expected = np.sum((mu1 - mu2) ** 2) + np.sum((np.sqrt(a) - np.sqrt(b)) ** 2)
    assert M.frechet_distance(mu1, s1, mu2, s2) == pytest.approx(expected, rel=1e-7)


def test_fid_rank_deficient_sets_stay_finite():
    x = np.random.default_rng(3).normal(size=(10, 64))  # fewer samples than dims: singular covariance
    y = x + 0.5
    v = M.fid(x, y)
    assert np.isfinite(v) and v == pytest.approx(64 * 0.25, rel=1e-3)


def test_r_precision_perfect_match_is_one():
    e = np.random.default_rng(4).normal(size=(96, 32))
    assert np.allclose(M.r_precision(e, e), 1.0)


def test_r_precision_random_is_chance():
    rng = np.random.default_rng(5)
    t, m = rng.normal(size=(32 * 300, 16)), rng.normal(size=(32 * 300, 16))
    r = M.r_precision(t, m)
    np.testing.assert_allclose(r, [1 / 32, 2 / 32, 3 / 32], atol=0.01)


def test_r_precision_drops_incomplete_pool_and_needs_one():
    e = np.random.default_rng(6).normal(size=(40, 8))
    m = e.copy()
    m[32:] = 0  # the last 8 are in the dropped pool: they cannot lower the score
    assert np.allclose(M.r_precision(e, m), 1.0)
    with pytest.raises(TrustmotionError):
        M.r_precision(e[:10], e[:10])


def test_r_precision_groups_count_same_group_as_match():
    rng = np.random.default_rng(7)
    centers = rng.normal(size=(4, 8)) * 10
    g = np.tile(np.arange(4), 8)  # 32 items, 4 groups
    t = centers[g]
    m = centers[g] + 0.01 * rng.normal(size=(32, 8))
    assert M.r_precision(t, m, groups=g)[0] == 1.0
    assert M.r_precision(t, m)[0] < 0.5  # without groups the 8 near-duplicates compete


def test_mm_dist():
    t = np.zeros((5, 3))
    m = np.array([[3.0, 4.0, 0.0]] * 5)
    assert M.mm_dist(t, m) == pytest.approx(5.0)


def test_diversity_constructed():
    simplex = np.eye(600) / np.sqrt(2)  # every distinct pair 1 apart
    d = M.diversity(simplex, 300, np.random.default_rng(0))
    assert 0.99 < d <= 1.0
    assert M.diversity(np.ones((400, 4)), 300) == 0.0
    x = np.random.default_rng(8).normal(size=(500, 6))
    a = M.diversity(x, 300, np.random.default_rng(9))
    b = M.diversity(3 * x + 7, 300, np.random.default_rng(9))
    assert b == pytest.approx(3 * a)
    with pytest.raises(TrustmotionError):
        M.diversity(x[:100], 300)


def test_multimodality_constructed():
    simplex = np.eye(30) / np.sqrt(2)
    emb = np.stack([simplex] * 100)
    mm = M.multimodality(emb, 10, np.random.default_rng(0))
    assert mm * 10 == pytest.approx(round(mm * 10)) and mm >= 0.7  # k distinct pairs of 10, distance 1
    shifted = emb + np.random.default_rng(1).normal(size=(100, 1, 30)) * 50  # per-text offsets do not matter
    assert M.multimodality(shifted, 10, np.random.default_rng(0)) == pytest.approx(mm)
    assert M.multimodality(np.ones((5, 30, 4)), 10) == 0.0


def test_attention_jsd_known_values():
    assert M.attention_jsd([0.2, 0.3, 0.5], [0.2, 0.3, 0.5]) == pytest.approx(0.0, abs=1e-12)
    assert M.attention_jsd([1, 0], [0, 1]) == pytest.approx(np.log(2))
    assert M.attention_jsd([1, 0], [0, 1], base=2) == pytest.approx(1.0)
    # p=(1,0), q=(.5,.5), m=(.75,.25): 0.5*ln(4/3) + 0.25*ln(2/3) + 0.25*ln(2)
    assert M.attention_jsd([1, 0], [0.5, 0.5]) == pytest.approx(0.2157615543, rel=1e-8)
    # unnormalised inputs are renormalised; batches along leading axes
    v = M.attention_jsd([[2, 0], [1, 1]], [[0, 5], [1, 1]])
    np.testing.assert_allclose(v, [np.log(2), 0.0], atol=1e-12)


def test_topk_overlap_sato_example():
    # SATO's example: top-2 of (0.1, 0.3, 0.7) is {2, 1}, of (0.5, 0.1, 0.2) is {0, 2}
    assert M.topk_overlap([0.1, 0.3, 0.7], [0.5, 0.1, 0.2], k=2) == 0.5
    assert M.topk_overlap([0.1, 0.3, 0.7], [0.0, 0.4, 0.9], k=2) == 1.0
    assert M.topk_overlap([0.9, 0.1, 0.0], [0.0, 0.1, 0.9], k=1) == 0.0


def test_retrieval_ranks_on_a_permutation():
    # text_i = e_i, motion_i = e_pi(i): a fixed point ranks 1, any other item ranks 2
    perm = np.array([0, 2, 1, 3, 5, 4, 6, 8, 9, 7])  # fixed points 0, 3, 6
    t = np.eye(10)
    m = np.eye(10)[perm]
    r = M.retrieval_metrics(t, m)
    assert r["t2m_R@1"] == pytest.approx(0.3) and r["t2m_R@2"] == 1.0
    assert r["t2m_median_rank"] == 2.0 and r["m2t_median_rank"] == 2.0


def test_retrieval_ranks_known_order_whole_set_and_batches():
    # all texts at 0, motion i at distance i+1: text i's motion has rank i+1; motions see tied texts
    n = 64
    t = np.zeros((n, 1))
    m = np.arange(1, n + 1, dtype=float)[:, None]
    r = M.retrieval_metrics(t, m, metric="euclidean")
    assert r["t2m_median_rank"] == (n + 1) / 2 and r["t2m_R@5"] == pytest.approx(5 / n)
    assert r["m2t_R@1"] == 1.0  # ties are counted in the query's favour
    b = M.retrieval_metrics(t, m - np.repeat([0, 32], 32)[:, None], metric="euclidean", batch_size=32)
    assert b["t2m_median_rank"] == 16.5 and b["t2m_R@10"] == pytest.approx(10 / 32)


def test_mean_ci_is_the_student_t_interval():
    # [1, 2, 3, 4]: s = sqrt(5/3), t(0.975, 3) = 3.182446305 (tables), half-width = t * s / 2
    m, c = M.mean_ci([1, 2, 3, 4])
    assert m == 2.5 and c == pytest.approx(3.182446305 * np.sqrt(5 / 3) / 2, rel=1e-9)
    # two repetitions: t(0.975, 1) = 12.7062047, nine times the old 1.96 * std(ddof=0) / sqrt(2)
    m, c = M.mean_ci([1.0, 2.0])
    assert c == pytest.approx(12.7062047 * np.sqrt(0.5) / np.sqrt(2), rel=1e-7)
    m, c = M.mean_ci([0.7])
    assert m == 0.7 and np.isnan(c)
    with pytest.raises(TrustmotionError, match="no values"):
        M.mean_ci([])


def test_groups_accept_tuples_and_none():
    assert M.group_ids([("a", 1), ("b", 2), ("a", 1), None, None]).tolist() == [0, 1, 0, 2, 3]
    t = np.eye(4)
    m = np.eye(4)[[1, 0, 2, 3]]  # items 0 and 1 swapped, but they share a group
    r = M.retrieval_metrics(t, m, groups=[("x",), ("x",), None, None])
    assert r["t2m_R@1"] == 1.0 and r["m2t_R@1"] == 1.0
    assert M.retrieval_metrics(t, m)["t2m_R@1"] == 0.5


def test_retrieval_report_has_both_protocols():
    rng = np.random.default_rng(11)
    t = rng.normal(size=(96, 16))
    m = t + 0.01 * rng.normal(size=(96, 16))
    rep = M.retrieval_report(t, m)
    assert set(rep) == {"all", "batch32"}
    assert rep["all"]["t2m_R@1"] == 1.0 and rep["batch32"]["m2t_median_rank"] == 1.0
