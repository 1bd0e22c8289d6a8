"""Samplers against an exact Gaussian denoiser, determinism, hooks, callbacks, masks."""

import math

import torch

from trustmotion.diffusion.samplers import make_sampler, sample_ddim, sample_ddpm
from trustmotion.diffusion.schedule import cosine_schedule, respace

MU, SIGMA = 1.5, 0.5
FULL = cosine_schedule(1000)


def gaussian_denoiser(x, t, cond):
    """E[x0 | x_t] for data ~ N(MU, SIGMA²): the exact x0 predictor of that distribution."""
    ac = FULL.alphas_cumprod[t].to(x.dtype).reshape(-1, *([1] * (x.ndim - 1)))
    gain = ac.sqrt() * SIGMA**2 / (ac * SIGMA**2 + 1 - ac)
    return MU + gain * (x - ac.sqrt() * MU)


def test_ddpm_and_ddim_sample_the_data_distribution():
    # DDPM's posterior variance ignores the x0 uncertainty, which only vanishes with many steps
    # (50 steps give std 0.465 here), so DDPM runs on 200 steps; DDIM's ODE is exact at 50.
    g = torch.Generator().manual_seed(0)
    runs = ((sample_ddpm, 200, {}), (sample_ddim, 50, {"eta": 0.0}), (sample_ddim, 200, {"eta": 1.0}))
    for sampler, steps, kwargs in runs:
        x = sampler(gaussian_denoiser, (8000, 1, 1), respace(FULL, steps), None, generator=g, **kwargs)
        assert abs(float(x.mean()) - MU) < 0.03, sampler
        assert abs(float(x.std()) - SIGMA) < 0.03, (sampler, float(x.std()))


def test_ddim_eta0_is_deterministic_and_ddpm_depends_on_the_generator():
    sched = respace(FULL, 10)
    x_init = torch.randn(4, 6, 3, generator=torch.Generator().manual_seed(3))
    a = sample_ddim(gaussian_denoiser, x_init.shape, sched, None, x_init=x_init,
                    generator=torch.Generator().manual_seed(1))
    b = sample_ddim(gaussian_denoiser, x_init.shape, sched, None, x_init=x_init,
                    generator=torch.Generator().manual_seed(2))
    assert torch.equal(a, b)
    c = sample_ddpm(gaussian_denoiser, x_init.shape, sched, None, x_init=x_init,
                    generator=torch.Generator().manual_seed(1))
    d = sample_ddpm(gaussian_denoiser, x_init.shape, sched, None, x_init=x_init,
                    generator=torch.Generator().manual_seed(2))
    e = sample_ddpm(gaussian_denoiser, x_init.shape, sched, None, x_init=x_init,
                    generator=torch.Generator().manual_seed(1))
    assert not torch.equal(c, d) and torch.equal(c, e)


def test_denoiser_sees_training_timesteps():
    seen = []

    def spy(x, t, cond):
        seen.append(t.tolist())
        return torch.zeros_like(x)

    sched = respace(FULL, 5)
    sample_ddpm(spy, (2, 3, 1), sched, None)
    assert seen == [[999, 999], [749, 749], [500, 500], [250, 250], [0, 0]]


def test_step_hook_runs_each_step_its_change_takes_effect_and_it_can_use_autograd():
    sched = respace(FULL, 8)
    x_init = torch.randn(2, 5, 3, generator=torch.Generator().manual_seed(0))
    calls = []

    def hook(x, t, i, x0):
        calls.append(i)
        with torch.enable_grad():  # reward-gradient style: grad of a function of a detached copy
            y = x.detach().requires_grad_(True)
            (g,) = torch.autograd.grad((y**2).sum(), y)
        assert torch.equal(g, 2 * x)
        return x + 10.0 if i == 0 else x

    base = sample_ddim(gaussian_denoiser, x_init.shape, sched, None, x_init=x_init)
    hooked = sample_ddim(gaussian_denoiser, x_init.shape, sched, None, x_init=x_init, step_hook=hook)
    assert calls == list(range(7, -1, -1))
    assert torch.allclose(hooked, base + 10.0)
    # a change at an early step propagates through the remaining steps
    shifted = sample_ddim(gaussian_denoiser, x_init.shape, sched, None, x_init=x_init,
                          step_hook=lambda x, t, i, x0: x + 1.0 if i == 7 else x)
    assert not torch.allclose(shifted, base)


def test_callback_and_mask():
    sched = respace(FULL, 4)
    progress = []
    mask = torch.tensor([[True] * 5 + [False] * 3, [True] * 8])
    got = {}

    def denoise(x, t, cond):
        got["mask"] = cond["mask"]
        return torch.ones_like(x)

    x = sample_ddpm(denoise, (2, 8, 3), sched, {"pooled": torch.zeros(2, 4)}, mask=mask,
                    callback=lambda k, n: progress.append((k, n)))
    assert progress == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert torch.equal(got["mask"], mask)
    assert torch.all(x[0, 5:] == 0) and torch.allclose(x[0, :5], torch.ones(5, 3))


def test_make_sampler_binds_schedule_and_steps():
    sampler = make_sampler("ddim", FULL, steps=20, eta=0.0)
    assert sampler.schedule.num_steps == 20
    x_init = torch.randn(3, 2, 2, generator=torch.Generator().manual_seed(5))
    x = sampler(gaussian_denoiser, x_init.shape, None, x_init=x_init)
    ref = sample_ddim(gaussian_denoiser, x_init.shape, respace(FULL, 20), None, x_init=x_init)
    assert torch.equal(x, ref)
    assert math.isfinite(float(x.sum()))
