"""Classifier-free guidance: a denoiser wrapper, and condition dropout for training.

The unconditional model is the conditional one with ``cond["uncond"]`` (B,) bool set: our denoisers
then replace the text by their null condition (a zeroed text embedding, as MDM does).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from trustmotion.diffusion.samplers import Denoiser


def double_condition(cond: dict[str, Any]) -> dict[str, Any]:
    """Every batch-first tensor repeated twice; ``uncond`` False for the first half, True for the second."""
    out: dict[str, Any] = {}
    batch, device = None, None
    for key, value in cond.items():
        if isinstance(value, Tensor):
            out[key] = torch.cat([value, value])
            batch, device = value.shape[0], value.device
        else:
            out[key] = value
    if batch is None:
        raise ValueError("double_condition: cond holds no tensor to infer the batch size from")
    base = cond.get("uncond")
    first = torch.zeros(batch, dtype=torch.bool, device=device) if base is None else base.to(device, torch.bool)
    out["uncond"] = torch.cat([first, torch.ones(batch, dtype=torch.bool, device=device)])
    return out


class ClassifierFreeGuidance:
    """``uncond + s·(cond − uncond)`` from one batched forward over both halves.

    The doubled condition is built once per ``cond`` object and reused across steps (samplers pass the
    same dict every step), so a denoiser that caches per condition (DiP's text K/V) keeps its cache.
    """

    def __init__(self, denoise: Denoiser, scale: float) -> None:
        self.denoise = denoise
        self.scale = float(scale)
        self._source: Any = None
        self._doubled: dict[str, Any] | None = None

    def __call__(self, x: Tensor, t: Tensor, cond: dict[str, Any]) -> Tensor:
        if self.scale == 1.0:
            return self.denoise(x, t, cond)
        if cond is not self._source:
            self._source, self._doubled = cond, double_condition(cond)
        out = self.denoise(torch.cat([x, x]), torch.cat([t, t]), self._doubled)
        c, u = out.chunk(2)
        return u + self.scale * (c - u)


def cfg_denoiser(denoise: Denoiser, scale: float) -> Denoiser:
    """Wrap ``denoise`` with classifier-free guidance of strength ``scale`` (1 = no guidance)."""
    return ClassifierFreeGuidance(denoise, scale)


def drop_condition(batch: int, p: float = 0.1, generator: torch.Generator | None = None) -> Tensor:
    """Training-time condition dropout: a (B,) bool tensor, True where the text is dropped (prob. ``p``)."""
    return torch.rand(batch, generator=generator) < p
