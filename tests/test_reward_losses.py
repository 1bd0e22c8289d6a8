"""Reward losses: near-duplicate negative filtering, InfoNCE, KL, masked reconstruction."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from trustmotion.reward.losses import (
    duplicate_negatives,
    info_nce,
    kl_divergence,
    masked_smooth_l1,
    threshold_to_cosine,
)
from trustmotion.reward.model import Distribution


def unit(angle_deg: float) -> torch.Tensor:
    a = math.radians(angle_deg)
    return torch.tensor([math.cos(a), math.sin(a), 0.0])


def test_threshold_scale_conversion():
    assert threshold_to_cosine(0.9) == 0.8  # ReAlign's 0.9 on the [0, 1] scale
    assert abs(threshold_to_cosine(0.8) - 0.6) < 1e-12  # TMR's 0.8


def test_near_duplicate_captions_are_masked_as_negatives():
    # cos(0°, 30°) = 0.866 -> 0.933 on the [0,1] scale (> 0.9: duplicate);
    # cos(0°, 45°) = 0.707 -> 0.854 (kept); cos(30°, 45°) = 0.966 -> 0.983 (duplicate)
    pooled = torch.stack([unit(0), unit(30), unit(45), unit(180)]) * torch.tensor([[1.0], [2.0], [0.5], [1.0]])
    drop = duplicate_negatives(pooled, 0.9)
    expected = torch.zeros(4, 4, dtype=torch.bool)
    expected[0, 1] = expected[1, 0] = expected[1, 2] = expected[2, 1] = True
    assert torch.equal(drop, expected)
    assert not drop.diagonal().any()
    # a lower threshold (TMR's 0.8 -> cos 0.6) also removes the 45° pair
    assert drop.sum() < duplicate_negatives(pooled, 0.8).sum()
    # same sample keys remove pairs even when captions differ
    by_key = duplicate_negatives(pooled, 0.9, ["a", "b", "c", "a"])
    assert by_key[0, 3] and by_key[3, 0] and not by_key[0, 2]


def test_info_nce_ignores_masked_negatives():
    torch.manual_seed(0)
    t, m = torch.randn(4, 8), torch.randn(4, 8)
    exclude = torch.zeros(4, 4, dtype=torch.bool)
    exclude[0, 1] = exclude[1, 0] = True
    loss = info_nce(t, m, exclude, temperature=0.1)
    logits = F.normalize(t, dim=-1) @ F.normalize(m, dim=-1).T / 0.1
    keep = ~exclude
    rows = [-(logits[i, i] - torch.logsumexp(logits[i][keep[i]], 0)) for i in range(4)]
    cols = [-(logits[i, i] - torch.logsumexp(logits[:, i][keep[:, i]], 0)) for i in range(4)]
    torch.testing.assert_close(loss, 0.5 * (torch.stack(rows).mean() + torch.stack(cols).mean()))
    # moving the excluded negative (motion 1) toward text 0 does not change text 0's term
    m2 = m.clone()
    m2[1] = t[0]
    row0 = lambda mm: -(F.log_softmax((F.normalize(t, dim=-1) @ F.normalize(mm, dim=-1).T / 0.1)  # noqa: E731
                                      .masked_fill(exclude, float("-inf"))[0], 0)[0])
    torch.testing.assert_close(row0(m), row0(m2))
    # without exclusion the same move makes the loss worse
    assert info_nce(t, m2, None) > info_nce(t, m, None)
    # perfect alignment with far-apart pairs gives a small loss
    eye = torch.eye(4, 8)
    assert info_nce(eye, eye, None, 0.1) < 1e-3


def test_kl_divergence():
    mu, lv = torch.randn(3, 5), torch.randn(3, 5)
    q = Distribution(mu, lv)
    assert kl_divergence(q, q).abs() < 1e-6
    assert kl_divergence(Distribution(torch.zeros(2, 4), torch.zeros(2, 4))).abs() < 1e-7
    # closed form in one dimension: KL(N(1, e^0) || N(0, e^{log 4})) = 0.5 (log 4 + (1 + 1)/4 - 1)
    one = kl_divergence(Distribution(torch.ones(1, 1), torch.zeros(1, 1)),
                        Distribution(torch.zeros(1, 1), torch.full((1, 1), math.log(4.0))))
    assert abs(float(one) - 0.5 * (math.log(4.0) + 0.5 - 1.0)) < 1e-6
    assert kl_divergence(q) > 0


def test_masked_smooth_l1_uses_valid_frames_only():
    target = torch.zeros(2, 5, 3)
    pred = torch.zeros(2, 5, 3)
    pred[0, 3:] = 100.0  # padding of sample 0
    pred[1, :] = 0.5
    mask = torch.tensor([[1, 1, 1, 0, 0], [1, 1, 1, 1, 1]], dtype=torch.bool)
    # valid elements: 9 of sample 0 (loss 0) and 15 of sample 1 (0.5·0.5² = 0.125 each)
    assert abs(float(masked_smooth_l1(pred, target, mask)) - 15 * 0.125 / 24) < 1e-7
