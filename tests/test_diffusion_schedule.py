"""Schedule invariants, respacing, forward-noising statistics and the masked x0 loss."""

import math

import pytest
import torch

from trustmotion.diffusion.schedule import (
    cosine_alpha_bar,
    cosine_schedule,
    masked_l2,
    q_posterior,
    q_sample,
    respace,
    spaced_timesteps,
)
from trustmotion.errors import TrustmotionError


def test_cosine_alpha_bar_is_monotone_and_matches_the_formula():
    s = cosine_schedule(1000)
    ac = s.alphas_cumprod
    assert s.num_steps == 1000 and torch.all(ac[1:] < ac[:-1])
    assert 0 < float(ac[-1]) < 1e-4 and float(ac[0]) > 0.9999
    assert float(s.betas.max()) <= 0.999 and float(s.betas.min()) > 0
    # before clipping kicks in, ᾱ_i = f(i+1)/f(0) with f the cos² formula (t = i + 1 after step i)
    i = torch.arange(0, 900)
    expected = cosine_alpha_bar(i + 1, 1000) / cosine_alpha_bar(0.0, 1000)
    assert torch.allclose(ac[:900], expected, rtol=1e-10, atol=0)
    # the documented closed form at one point
    t = 500
    f = lambda u: math.cos(((u / 1000) + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
    assert math.isclose(float(ac[t - 1]), f(t) / f(0), rel_tol=1e-9)


@pytest.mark.parametrize("n", [1, 10, 50, 1000])
def test_respaced_alpha_bar_is_the_subset_of_the_full_one(n):
    full = cosine_schedule(1000)
    sub = respace(full, n)
    assert sub.num_steps == n and sub.num_train_steps == 1000
    assert torch.allclose(sub.alphas_cumprod, full.alphas_cumprod[sub.timesteps], rtol=1e-7, atol=0)
    assert torch.all(sub.betas > 0) and torch.all(sub.betas < 1)
    assert int(sub.timesteps[-1]) == 999
    if n > 1:
        assert int(sub.timesteps[0]) == 0 and torch.all(sub.timesteps[1:] > sub.timesteps[:-1])


def test_respace_explicit_steps_and_errors():
    full = cosine_schedule(100)
    sub = respace(full, [99, 0, 40, 40])
    assert sub.timesteps.tolist() == [0, 40, 99]
    assert torch.allclose(sub.alphas_cumprod, full.alphas_cumprod[[0, 40, 99]])
    with pytest.raises(TrustmotionError):
        respace(full, [100])
    with pytest.raises(TrustmotionError):
        spaced_timesteps(100, 0)
    assert spaced_timesteps(1000, 10) == [0, 111, 222, 333, 444, 555, 666, 777, 888, 999]


def test_q_sample_statistics():
    s = cosine_schedule(1000)
    g = torch.Generator().manual_seed(0)
    x0 = torch.full((20000, 1, 1), 1.5)
    for i in (0, 300, 700, 999):
        idx = torch.full((x0.shape[0],), i)
        xt = q_sample(s, x0, idx, torch.randn(x0.shape, generator=g))
        ac = float(s.alphas_cumprod[i])
        assert abs(float(xt.mean()) - math.sqrt(ac) * 1.5) < 0.03
        assert abs(float(xt.var()) - (1 - ac)) < 0.03 * max(1 - ac, 0.01) + 1e-4


def test_posterior_matches_bayes_and_ends_at_x0():
    s = cosine_schedule(1000)
    i = 400
    a, a_prev, beta = (float(s.alphas_cumprod[i]), float(s.alphas_cumprod_prev[i]), float(s.betas[i]))
    x0, xt = torch.tensor([[[0.7]]]), torch.tensor([[[-0.2]]])
    mean, var, _ = q_posterior(s, x0, xt, torch.tensor([i]))
    # product of N(x; sqrt(ᾱ_prev) x0, 1 − ᾱ_prev) and N(x_t; sqrt(1 − β) x, β)
    prec = 1 / (1 - a_prev) + (1 - beta) / beta
    mu = (math.sqrt(a_prev) * 0.7 / (1 - a_prev) + math.sqrt(1 - beta) * -0.2 / beta) / prec
    assert math.isclose(float(var), 1 / prec, rel_tol=1e-5) and math.isclose(float(mean), mu, rel_tol=1e-5)
    mean0, var0, _ = q_posterior(s, x0, xt, torch.tensor([0]))
    assert float(var0) == 0 and math.isclose(float(mean0), 0.7, rel_tol=1e-6)
    assert a < a_prev


def test_masked_l2_ignores_padding_and_averages_per_sample():
    g = torch.Generator().manual_seed(1)
    pred, target = torch.randn(3, 10, 5, generator=g), torch.randn(3, 10, 5, generator=g)
    mask = torch.arange(10)[None] < torch.tensor([10, 4, 7])[:, None]
    base = masked_l2(pred, target, mask)
    pred2, target2 = pred.clone(), target.clone()
    pred2[~mask] = 1e6
    target2[~mask] = -3.0
    assert torch.equal(masked_l2(pred2, target2, mask), base)
    manual = torch.stack([((pred[k, : n] - target[k, : n]) ** 2).mean() for k, n in enumerate([10, 4, 7])]).mean()
    assert torch.allclose(base, manual)
    assert torch.allclose(masked_l2(pred, target), ((pred - target) ** 2).mean())
