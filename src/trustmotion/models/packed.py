"""Inference-only linear layers whose bf16 weights are pre-packed once in oneDNN's blocked layout.

``F.linear`` on bf16 CPU tensors re-lays-out the weight for oneDNN on every call; at generation's small
row counts (batch 1 × guidance × 60 frames) that reordering costs about as much as the product itself.
Packing once (what ``torch.compile``'s freezing pass does, without compiling) made the bf16 products of
the paper-size DiP 1.3–1.9× faster on this CPU. Both are oneDNN's bf16 products with fp32 sums: on one
thread bit-identical, on several the blocked layout may split the sums differently (bf16-rounding-sized
differences, which a diffusion rollout then carries forward like any other seed-level change).

On a CPU without bf16 arithmetic (no AVX512-BF16 or AMX) oneDNN emulates the bf16 product at a fifth of the
fp32 rate (69 against 386 GFLOP/s on an Ice Lake-class Xeon, benchmarks/RESULTS.md). There the same product is
taken as an fp32 product of the same bf16 values (``products="fp32"``, the default on such CPUs): a product of
two bf16 numbers is exact in fp32 and oneDNN sums in fp32 too, so the output is the same bf16 number up to the
order of the fp32 sums (bit-identical in 99.98–100% of the outputs at the generators' shapes), 3–4× faster.

Packed models cannot be trained, saved or changed: they are made from a bf16 *copy* of a model
(``ModelDenoiser`` / ``Generator`` with ``precision="bf16"``), so the original keeps its weights.
"""

from __future__ import annotations

import functools

import torch
import torch.nn.functional as F
from torch import Tensor, nn

PRODUCTS = ("onednn", "fp32")  # how a PackedLinear takes its bf16 product (module doc)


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


@functools.cache
def default_products() -> str:
    """``"onednn"`` where this CPU has bf16 arithmetic, else ``"fp32"`` (the same numbers, faster there)."""
    from trustmotion.runtime import native_bf16

    return "onednn" if native_bf16(torch.device("cpu")) else "fp32"


class PackedLinear(nn.Module):
    """``y = act(x Wᵀ + b) [+ residual]`` in bf16 with ``W`` pre-packed; ``weight`` is in oneDNN's layout,
    or plain bf16 with ``products="fp32"`` (only its dtype and shape mean anything outside this module).
    ``act`` is ``"none"`` or ``"gelu"`` (exact); both it and the residual sum run as oneDNN post-ops on the
    fp32 accumulator, saving a pass over the output each (and one bf16 rounding). ``products``: ``"onednn"``
    (the packed bf16 kernel) or ``"fp32"`` (an fp32 product of the bf16 values, with the same roundings; the
    module doc says when); default ``default_products()``."""

    def __init__(self, linear: nn.Linear, rows_hint: int = 128, act: str = "none", fuse_add: bool = False,
                 products: str | None = None) -> None:  # fmt: skip
        super().__init__()
        if act not in ("none", "gelu"):
            raise ValueError(f"PackedLinear: act must be 'none' or 'gelu', got {act!r}")
        self.products = default_products() if products is None else products
        if self.products not in PRODUCTS:
            raise ValueError(f"PackedLinear: products must be one of {', '.join(PRODUCTS)}, got {products!r}")
        self.in_features, self.out_features, self.act = linear.in_features, linear.out_features, act
        self.fuses_add = fuse_add  # attention.linear_add then passes the residual in
        w = linear.weight.detach().to(torch.bfloat16)
        self.bias = None if linear.bias is None else linear.bias.detach().to(torch.bfloat16)
        if self.products == "fp32":  # bf16 values held in fp32 once, not converted per call
            self.weight, self.weight32 = w, w.float()
            self.bias32 = None if self.bias is None else self.bias.float()
        else:
            self.weight = torch.ops.mkldnn._reorder_linear_weight(w, rows_hint)

    def forward(self, x: Tensor, residual: Tensor | None = None) -> Tensor:
        if x.dtype != torch.bfloat16:
            raise TypeError(f"PackedLinear takes bf16 input, got {x.dtype}")
        if self.products == "fp32":  # oneDNN's roundings: one of the fp32 sum (after its post-ops)
            y = F.linear(x.float(), self.weight32, self.bias32)
            if self.act == "gelu":
                y = F.gelu(y)
            elif residual is not None:
                return (y + residual.float()).to(torch.bfloat16)
            y = y.to(torch.bfloat16)
            return y if residual is None else y + residual
        if residual is not None and self.act == "none":
            other = residual.to(torch.bfloat16).expand(*x.shape[:-1], self.out_features).contiguous()
            return torch.ops.mkldnn._linear_pointwise.binary(x, other, self.weight, self.bias, "add")
        y = torch.ops.mkldnn._linear_pointwise(x, self.weight, self.bias, self.act, [],
                                               "none" if self.act == "gelu" else "")
        return y if residual is None else y + residual  # no single oneDNN op for an activation and a sum

    def extra_repr(self) -> str:
        act = ", gelu" if self.act == "gelu" else ""
        kind = "bf16 packed" if self.products == "onednn" else "bf16 as fp32 products"
        return f"in_features={self.in_features}, out_features={self.out_features}, {kind}{act}"


def pack_linears(model: nn.Module, rows_hint: int = 128, fuse: bool = False, products: str | None = None) -> int:
    """Replace every ``nn.Linear`` of a bf16 inference copy by a ``PackedLinear`` in place; returns how many.

    ``fuse``: feed-forward GELUs and residual sums become post-ops of the products before them. Off by
    default: on this CPU it measured no faster than packing alone (benchmarks/RESULTS.md, switches) and it
    changes the rounding of the bf16 path that the evaluation protocol measured.

    ``products``: as PackedLinear's (default ``default_products()``).

    Does nothing (returns 0) where the model is not on the CPU (oneDNN is the CPU's library) or oneDNN's
    products are asked for and ``packing_supported()`` is false, so callers can always call it.
    """
    first = next(model.parameters(), None)
    products = default_products() if products is None else products
    if (products == "onednn" and not packing_supported()) or (first is not None and first.device.type != "cpu"):
        return 0
    from trustmotion.models.attention import FeedForward

    model.eval().requires_grad_(False)
    n = 0
    for ff in [m for m in model.modules() if isinstance(m, FeedForward)] if fuse else []:
        if isinstance(ff.act, nn.GELU) and ff.act.approximate == "none":  # fc1 and its GELU: one product
            ff.fc1, ff.act = PackedLinear(ff.fc1, rows_hint, "gelu", True, products), nn.Identity()
            n += 1
    for parent in list(model.modules()):
        for name, child in list(parent.named_children()):
            if isinstance(child, nn.Linear):
                setattr(parent, name, PackedLinear(child, rows_hint, fuse_add=fuse, products=products))
                n += 1
    return n


__all__ = ["PRODUCTS", "PackedLinear", "default_products", "pack_linears", "packing_supported"]
