"""Gaussian diffusion bookkeeping: the cosine schedule, forward noising, posteriors, respacing, x0 loss.

Conventions (as in improved-DDPM / MDM): index ``i`` runs over the steps of a schedule (0 = least noise);
``timesteps[i]`` is the step's index in the *training* schedule of ``T`` steps, which is what the denoiser
sees, so a model trained with T = 1000 samples with any respaced subset of those steps.
All tables are float64 (to keep ``1 - ᾱ`` accurate near t = 0) and are cast when gathered.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor

from trustmotion.errors import TrustmotionError


def cosine_alpha_bar(t: Tensor | float, T: int, s: float = 0.008) -> Tensor:
    """ᾱ(t) = cos²(((t/T) + s)/(1 + s) · π/2) (Nichol & Dhariwal), un-normalised: ᾱ(0) is slightly below 1."""
    t = torch.as_tensor(t, dtype=torch.float64)
    return torch.cos(((t / T) + s) / (1 + s) * math.pi / 2) ** 2


@dataclass
class Schedule:
    """A (possibly respaced) discrete noise schedule; every table has one entry per step."""

    betas: Tensor  # (n,) float64
    timesteps: Tensor  # (n,) long: training-schedule index of each step
    num_train_steps: int

    # derived tables, filled in __post_init__
    alphas_cumprod: Tensor = field(init=False, repr=False)
    alphas_cumprod_prev: Tensor = field(init=False, repr=False)
    sqrt_alphas_cumprod: Tensor = field(init=False, repr=False)
    sqrt_one_minus_alphas_cumprod: Tensor = field(init=False, repr=False)
    posterior_variance: Tensor = field(init=False, repr=False)
    posterior_log_variance_clipped: Tensor = field(init=False, repr=False)
    posterior_mean_coef1: Tensor = field(init=False, repr=False)
    posterior_mean_coef2: Tensor = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.betas.ndim != 1 or len(self.betas) != len(self.timesteps) or len(self.betas) == 0:
            raise TrustmotionError("Schedule: betas and timesteps must be 1-D tensors of equal, non-zero length")
        self.betas = self.betas.to(torch.float64)
        alphas = 1.0 - self.betas
        ac = torch.cumprod(alphas, 0)
        ac_prev = torch.cat([ac.new_ones(1), ac[:-1]])
        self.alphas_cumprod = ac
        self.alphas_cumprod_prev = ac_prev
        self.sqrt_alphas_cumprod = ac.sqrt()
        self.sqrt_one_minus_alphas_cumprod = (1.0 - ac).sqrt()
        var = self.betas * (1.0 - ac_prev) / (1.0 - ac)
        self.posterior_variance = var
        # the variance is 0 at step 0; its log is clipped to the next value (as improved-DDPM does)
        self.posterior_log_variance_clipped = (
            torch.log(torch.cat([var[1:2], var[1:]])) if len(var) > 1 else torch.log(self.betas)
        )
        self.posterior_mean_coef1 = self.betas * ac_prev.sqrt() / (1.0 - ac)
        self.posterior_mean_coef2 = (1.0 - ac_prev) * alphas.sqrt() / (1.0 - ac)

    @property
    def num_steps(self) -> int:
        return len(self.betas)


def cosine_schedule(num_steps: int = 1000, max_beta: float = 0.999) -> Schedule:
    """The training schedule: β_i = min(1 − ᾱ((i+1)/T)/ᾱ(i/T), max_beta), i = 0..T-1."""
    if num_steps < 1:
        raise TrustmotionError(f"cosine_schedule: num_steps must be positive, got {num_steps}")
    i = torch.arange(num_steps, dtype=torch.float64)
    betas = (1.0 - cosine_alpha_bar(i + 1, num_steps) / cosine_alpha_bar(i, num_steps)).clamp(max=max_beta)
    return Schedule(betas=betas, timesteps=torch.arange(num_steps), num_train_steps=num_steps)


def spaced_timesteps(num_train_steps: int, num_steps: int) -> list[int]:
    """``num_steps`` training-step indices evenly spread over [0, T-1], both ends included."""
    if not 1 <= num_steps <= num_train_steps:
        raise TrustmotionError(f"steps must be in 1..{num_train_steps}, got {num_steps}")
    if num_steps == 1:
        return [num_train_steps - 1]
    stride = (num_train_steps - 1) / (num_steps - 1)
    return [round(k * stride) for k in range(num_steps)]


def respace(schedule: Schedule, steps: int | Sequence[int]) -> Schedule:
    """Keep a subset of a schedule's steps; the new betas make its ᾱ equal the full ᾱ at those steps.

    ``steps`` is a count (evenly spaced, as improved-DDPM's single section) or explicit step indices of
    ``schedule`` (sorted, unique).
    """
    if isinstance(steps, int):
        keep = spaced_timesteps(schedule.num_steps, steps)
    else:
        keep = sorted({int(s) for s in steps})
        if not keep or keep[0] < 0 or keep[-1] >= schedule.num_steps:
            raise TrustmotionError(f"respace: step indices must lie in 0..{schedule.num_steps - 1}")
    idx = torch.tensor(keep)
    ac = schedule.alphas_cumprod[idx]
    prev = torch.cat([ac.new_ones(1), ac[:-1]])
    return Schedule(
        betas=1.0 - ac / prev, timesteps=schedule.timesteps[idx], num_train_steps=schedule.num_train_steps
    )


def _gather(table: Tensor, i: Tensor, like: Tensor) -> Tensor:
    """table[i] reshaped to broadcast over ``like`` (batch first), in ``like``'s dtype and device."""
    out = table.to(like.device)[i.to(like.device)].to(like.dtype)
    return out.reshape(-1, *([1] * (like.ndim - 1)))


def q_sample(schedule: Schedule, x0: Tensor, i: Tensor, noise: Tensor | None = None) -> Tensor:
    """x_t = sqrt(ᾱ_i)·x0 + sqrt(1 − ᾱ_i)·ε for step indices ``i`` (B,)."""
    if noise is None:
        noise = torch.randn_like(x0)
    return (
        _gather(schedule.sqrt_alphas_cumprod, i, x0) * x0
        + _gather(schedule.sqrt_one_minus_alphas_cumprod, i, x0) * noise
    )


def q_posterior(schedule: Schedule, x0: Tensor, x_t: Tensor, i: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Mean, variance and clipped log-variance of q(x_{i-1} | x_i, x0)."""
    mean = _gather(schedule.posterior_mean_coef1, i, x_t) * x0 + _gather(schedule.posterior_mean_coef2, i, x_t) * x_t
    var = _gather(schedule.posterior_variance, i, x_t)
    log_var = _gather(schedule.posterior_log_variance_clipped, i, x_t)
    return mean, var, log_var


def predict_eps(schedule: Schedule, x_t: Tensor, i: Tensor, x0: Tensor) -> Tensor:
    """The noise implied by an x0 prediction: ε = (x_t − sqrt(ᾱ)·x0) / sqrt(1 − ᾱ)."""
    return (x_t - _gather(schedule.sqrt_alphas_cumprod, i, x_t) * x0) / _gather(
        schedule.sqrt_one_minus_alphas_cumprod, i, x_t
    )


def masked_l2(pred: Tensor, target: Tensor, mask: Tensor | None = None) -> Tensor:
    """Per-sample mean squared error over valid frames, then the batch mean.

    ``pred``/``target`` are (B, T, D); ``mask`` (B, T) is True on real frames. Averaging per sample first
    (as MDM does) makes the loss of a batch split across processes the mean of the parts' losses.
    """
    sq = (pred - target) ** 2
    if mask is None:
        return sq.mean()
    m = mask.to(sq.dtype).unsqueeze(-1)
    per_sample = (sq * m).sum(dim=(1, 2)) / (m.sum(dim=(1, 2)) * sq.shape[-1]).clamp(min=1.0)
    return per_sample.mean()
