"""Samplers: plain loops over a denoiser callable ``denoise(x_t, t, cond) -> x0_hat``.

``t`` handed to the denoiser is the training-schedule timestep (B,) long, so respaced schedules work
with any model. ``cond`` is passed through unchanged (a dict of tensors for our models); when a frame
``mask`` (B, T) is given it is also put into ``cond["mask"]`` (unless already there) and padded frames of
x are held at 0, so they never carry noise into the output.

Hooks:
- ``step_hook(x, t, i, x0_hat) -> x`` runs after every step (``i`` counts down to 0) and may return a
  modified x (reward-gradient guidance). With a hook the loop runs under ``torch.no_grad()`` instead of
  ``torch.inference_mode()`` so the tensors it receives can enter autograd; the hook turns grad on
  itself, e.g. ``with torch.enable_grad(): y = x.detach().requires_grad_(); g = grad(r(y), y)``.
- ``callback(k, n)`` reports progress: ``k`` steps of ``n`` done.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from trustmotion.diffusion.schedule import Schedule, predict_eps, q_posterior, respace
from trustmotion.errors import TrustmotionError

Denoiser = Callable[[Tensor, Tensor, Any], Tensor]
StepHook = Callable[[Tensor, Tensor, int, Tensor], Tensor]
Callback = Callable[[int, int], None]


@dataclass(frozen=True)
class NoiseGroups:
    """Noise for a batch that stacks independent requests (a service's dynamic batch): group ``g`` has
    ``rows[g]`` consecutive rows drawn by ``generators[g]`` with ``frames[g]`` frames (None: the batch's),
    exactly as that request sampled alone would draw them, then zero-padded to the batch's frames. A request's
    motion then does not depend on what it was batched with (up to float rounding)."""

    generators: tuple[torch.Generator, ...]
    rows: tuple[int, ...]
    frames: tuple[int | None, ...]

    def __post_init__(self) -> None:
        if not (len(self.generators) == len(self.rows) == len(self.frames)) or not self.rows:
            raise TrustmotionError("NoiseGroups: need one generator, row count and frame count per group")

    def draw(self, shape: tuple[int, ...], device: torch.device) -> Tensor:
        if sum(self.rows) != shape[0]:
            raise TrustmotionError(f"NoiseGroups: groups cover {sum(self.rows)} rows, the batch has {shape[0]}")
        parts = []
        for gen, rows, frames in zip(self.generators, self.rows, self.frames, strict=True):
            n = shape[1] if frames is None else min(int(frames), shape[1])
            x = torch.randn((rows, n, *shape[2:]), generator=gen, device=gen.device).to(device)
            if n < shape[1]:
                x = torch.cat([x, x.new_zeros((rows, shape[1] - n, *shape[2:]))], 1)
            parts.append(x)
        return torch.cat(parts, 0)


Noise = torch.Generator | NoiseGroups


def _randn(shape: tuple[int, ...], generator: Noise | None, device: torch.device) -> Tensor:
    """Noise drawn by ``generator`` on its own device, then moved: a CPU generator's seed gives the same
    noise whatever device the model runs on (a generator on the model's device avoids the copy)."""
    if isinstance(generator, NoiseGroups):
        return generator.draw(shape, device)
    src = generator.device if generator is not None else device
    return torch.randn(shape, generator=generator, device=src).to(device)


def _device_of(cond: Any, mask: Tensor | None, x_init: Tensor | None) -> torch.device:
    """Where sampling runs: the initial sample's device, else the condition's (its first tensor), else CPU."""
    if x_init is not None:
        return x_init.device
    values = cond.values() if isinstance(cond, dict) else [cond]
    tensors = [v for v in values if isinstance(v, Tensor)]
    first = next((v for v in tensors if v.is_floating_point()), tensors[0] if tensors else mask)
    return first.device if first is not None else torch.device("cpu")


def _prepare(cond: Any, mask: Tensor | None) -> Any:
    if mask is not None and isinstance(cond, dict) and "mask" not in cond:
        cond = {**cond, "mask": mask}
    return cond


def _apply_mask(x: Tensor, mask: Tensor | None) -> Tensor:
    return x if mask is None else x * mask.to(x.dtype).unsqueeze(-1)


def _loop(
    step: Callable[[Tensor, int, Tensor, Tensor], Tensor],
    denoise: Denoiser,
    shape: tuple[int, ...],
    schedule: Schedule,
    cond: Any,
    mask: Tensor | None,
    generator: Noise | None,
    step_hook: StepHook | None,
    callback: Callback | None,
    x_init: Tensor | None,
) -> Tensor:
    n = schedule.num_steps
    ctx = torch.no_grad() if step_hook is not None else torch.inference_mode()
    with ctx:
        device = _device_of(cond, mask, x_init)
        x = _randn(tuple(shape), generator, device) if x_init is None else x_init.clone()
        mask = None if mask is None else mask.to(device)
        x = _apply_mask(x, mask)
        cond = _prepare(cond, mask)
        batch = x.shape[0]
        for k, i in enumerate(range(n - 1, -1, -1)):
            t = torch.full((batch,), int(schedule.timesteps[i]), dtype=torch.long, device=device)
            idx = torch.full((batch,), i, dtype=torch.long, device=device)
            x0 = denoise(x, t, cond).to(x.dtype)
            x = _apply_mask(step(x, i, idx, x0), mask)
            if step_hook is not None:
                x = _apply_mask(step_hook(x, t, i, x0), mask)
            if callback is not None:
                callback(k + 1, n)
    return x


def sample_ddpm(
    denoise: Denoiser,
    shape: tuple[int, ...],
    schedule: Schedule,
    cond: Any,
    *,
    mask: Tensor | None = None,
    generator: Noise | None = None,
    step_hook: StepHook | None = None,
    callback: Callback | None = None,
    x_init: Tensor | None = None,
) -> Tensor:
    """Ancestral sampling: x_{i-1} ~ q(x_{i-1} | x_i, x0_hat) with the clipped posterior variance."""

    def step(x: Tensor, i: int, idx: Tensor, x0: Tensor) -> Tensor:
        mean, _, log_var = q_posterior(schedule, x0, x, idx)
        if i == 0:
            return mean
        return mean + torch.exp(0.5 * log_var) * _randn(tuple(x.shape), generator, x.device)

    return _loop(step, denoise, shape, schedule, cond, mask, generator, step_hook, callback, x_init)


def sample_ddim(
    denoise: Denoiser,
    shape: tuple[int, ...],
    schedule: Schedule,
    cond: Any,
    *,
    eta: float = 0.0,
    mask: Tensor | None = None,
    generator: Noise | None = None,
    step_hook: StepHook | None = None,
    callback: Callback | None = None,
    x_init: Tensor | None = None,
) -> Tensor:
    """DDIM (Song et al.): deterministic for ``eta = 0``; ``eta = 1`` matches DDPM's variance."""
    ac = schedule.alphas_cumprod
    ac_prev = schedule.alphas_cumprod_prev

    def step(x: Tensor, i: int, idx: Tensor, x0: Tensor) -> Tensor:
        eps = predict_eps(schedule, x, idx, x0)
        a, a_prev = float(ac[i]), float(ac_prev[i])
        sigma = eta * ((1 - a_prev) / (1 - a)) ** 0.5 * (1 - a / a_prev) ** 0.5
        out = a_prev**0.5 * x0 + max(1 - a_prev - sigma**2, 0.0) ** 0.5 * eps
        if sigma > 0 and i > 0:
            out = out + sigma * _randn(tuple(x.shape), generator, x.device)
        return out

    return _loop(step, denoise, shape, schedule, cond, mask, generator, step_hook, callback, x_init)


def chain_hooks(*hooks: StepHook | None) -> StepHook | None:
    """One step hook running ``hooks`` in order, each on the x the one before returned (None ones skipped):
    guidance first and constraints last, so what a constraint puts back stays put."""
    given = [h for h in hooks if h is not None]
    if len(given) <= 1:
        return given[0] if given else None

    def chained(x: Tensor, t: Tensor, i: int, x0_hat: Tensor) -> Tensor:
        for h in given:
            x = h(x, t, i, x0_hat)
        return x

    return chained


SAMPLERS = {"ddpm": sample_ddpm, "ddim": sample_ddim}


def make_sampler(name: str, schedule: Schedule, steps: int | None = None, **kwargs: Any) -> Callable[..., Tensor]:
    """A sampler with its schedule bound: ``sampler(denoise, shape, cond, **more) -> x``.

    ``steps`` respaces the training ``schedule`` first; extra keyword arguments (``eta``, hooks) are bound.
    """
    if name not in SAMPLERS:
        raise TrustmotionError(f"sampler must be one of {sorted(SAMPLERS)}, got {name!r}")
    sched = respace(schedule, steps) if steps is not None and steps != schedule.num_steps else schedule

    def sampler(denoise: Denoiser, shape: tuple[int, ...], cond: Any, **more: Any) -> Tensor:
        return SAMPLERS[name](denoise, shape, sched, cond, **{**kwargs, **more})

    sampler.schedule = sched  # type: ignore[attr-defined]
    return sampler


__all__ = ["sample_ddpm", "sample_ddim", "make_sampler", "chain_hooks", "SAMPLERS", "Denoiser", "StepHook", "Callback"]
