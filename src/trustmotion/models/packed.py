"""Inference-only linear layers whose bf16 weights are pre-packed once in oneDNN's blocked layout.

``F.linear`` on bf16 CPU tensors re-lays-out the weight for oneDNN on every call; at generation's small
row counts (batch 1 × guidance × 60 frames) that reordering costs about as much as the product itself.
Packing once (what ``torch.compile``'s freezing pass does, without compiling) made the bf16 products of
the paper-size DiP 1.3–1.9× faster on this CPU. Both are oneDNN's bf16 products with fp32 sums: on one
thread bit-identical, on several the blocked layout may split the sums differently (bf16-rounding-sized
differences, which a diffusion rollout then carries forward like any other seed-level change).

Packed models cannot be trained, saved or changed: they are made from a bf16 *copy* of a model
(``ModelDenoiser`` / ``Generator`` with ``precision="bf16"``), so the original keeps its weights.
"""

from __future__ import annotations

import functools

import torch
from torch import Tensor, nn


@functools.cache
def packing_supported() -> bool:
    """oneDNN with bf16 kernels on this CPU (and the private ops this module uses in this torch)."""
    try:
        if not (torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported()):
            return False
        w = torch.ops.mkldnn._reorder_linear_weight(torch.ones(4, 8, dtype=torch.bfloat16), 2)
        y = torch.ops.mkldnn._linear_pointwise(torch.ones(2, 8, dtype=torch.bfloat16), w, None, "none", [], "")
        return bool(torch.all(y == 8))
    except (AttributeError, RuntimeError):
        return False


class PackedLinear(nn.Module):
    """``y = x Wᵀ + b`` in bf16 with ``W`` pre-packed; ``weight`` is in oneDNN's layout (only its dtype and
    shape mean anything outside this module)."""

    def __init__(self, linear: nn.Linear, rows_hint: int = 128) -> None:
        super().__init__()
        self.in_features, self.out_features = linear.in_features, linear.out_features
        w = linear.weight.detach().to(torch.bfloat16)
        self.weight = torch.ops.mkldnn._reorder_linear_weight(w, rows_hint)
        self.bias = None if linear.bias is None else linear.bias.detach().to(torch.bfloat16)

    def forward(self, x: Tensor) -> Tensor:
        if x.dtype != torch.bfloat16:
            raise TypeError(f"PackedLinear takes bf16 input, got {x.dtype}")
        return torch.ops.mkldnn._linear_pointwise(x, self.weight, self.bias, "none", [], "")

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, out_features={self.out_features}, bf16 packed"


def pack_linears(model: nn.Module, rows_hint: int = 128) -> int:
    """Replace every ``nn.Linear`` of a bf16 inference copy by a ``PackedLinear`` in place; returns how many.

    Does nothing (returns 0) where ``packing_supported()`` is false, so callers can always call it.
    """
    if not packing_supported():
        return 0
    model.eval().requires_grad_(False)
    n = 0
    for parent in list(model.modules()):
        for name, child in list(parent.named_children()):
            if isinstance(child, nn.Linear):
                setattr(parent, name, PackedLinear(child, rows_hint))
                n += 1
    return n


__all__ = ["PackedLinear", "pack_linears", "packing_supported"]
