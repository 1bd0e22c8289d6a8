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
    """``y = act(x Wᵀ + b) [+ residual]`` in bf16 with ``W`` pre-packed; ``weight`` is in oneDNN's layout
    (only its dtype and shape mean anything outside this module). ``act`` is ``"none"`` or ``"gelu"``
    (exact); both it and the residual sum run as oneDNN post-ops on the fp32 accumulator, saving a pass
    over the output each (and one bf16 rounding)."""

    def __init__(self, linear: nn.Linear, rows_hint: int = 128, act: str = "none", fuse_add: bool = False) -> None:
        super().__init__()
        if act not in ("none", "gelu"):
            raise ValueError(f"PackedLinear: act must be 'none' or 'gelu', got {act!r}")
        self.in_features, self.out_features, self.act = linear.in_features, linear.out_features, act
        self.fuses_add = fuse_add  # attention.linear_add then passes the residual in
        w = linear.weight.detach().to(torch.bfloat16)
        self.weight = torch.ops.mkldnn._reorder_linear_weight(w, rows_hint)
        self.bias = None if linear.bias is None else linear.bias.detach().to(torch.bfloat16)

    def forward(self, x: Tensor, residual: Tensor | None = None) -> Tensor:
        if x.dtype != torch.bfloat16:
            raise TypeError(f"PackedLinear takes bf16 input, got {x.dtype}")
        if residual is not None and self.act == "none":
            other = residual.to(torch.bfloat16).expand(*x.shape[:-1], self.out_features).contiguous()
            return torch.ops.mkldnn._linear_pointwise.binary(x, other, self.weight, self.bias, "add")
        y = torch.ops.mkldnn._linear_pointwise(x, self.weight, self.bias, self.act, [],
                                               "none" if self.act == "gelu" else "")
        return y if residual is None else y + residual  # no single oneDNN op for an activation and a sum

    def extra_repr(self) -> str:
        act = ", gelu" if self.act == "gelu" else ""
        return f"in_features={self.in_features}, out_features={self.out_features}, bf16 packed{act}"


def pack_linears(model: nn.Module, rows_hint: int = 128, fuse: bool = False) -> int:
    """Replace every ``nn.Linear`` of a bf16 inference copy by a ``PackedLinear`` in place; returns how many.

    ``fuse``: feed-forward GELUs and residual sums become post-ops of the products before them. Off by
    default: on this CPU it measured no faster than packing alone (benchmarks/RESULTS.md, switches) and it
    changes the rounding of the bf16 path that the evaluation protocol measured.

    Does nothing (returns 0) where ``packing_supported()`` is false or the model is not on the CPU (oneDNN
    is the CPU's library), so callers can always call it.
    """
    first = next(model.parameters(), None)
    if not packing_supported() or (first is not None and first.device.type != "cpu"):
        return 0
    from trustmotion.models.attention import FeedForward

    model.eval().requires_grad_(False)
    n = 0
    for ff in [m for m in model.modules() if isinstance(m, FeedForward)] if fuse else []:
        if isinstance(ff.act, nn.GELU) and ff.act.approximate == "none":  # fc1 and its GELU: one product
            ff.fc1, ff.act = PackedLinear(ff.fc1, rows_hint, act="gelu", fuse_add=True), nn.Identity()
            n += 1
    for parent in list(model.modules()):
        for name, child in list(parent.named_children()):
            if isinstance(child, nn.Linear):
                setattr(parent, name, PackedLinear(child, rows_hint, fuse_add=fuse))
                n += 1
    return n


__all__ = ["PackedLinear", "pack_linears", "packing_supported"]
