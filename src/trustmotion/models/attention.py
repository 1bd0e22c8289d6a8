"""Transformer blocks written out (nanoGPT-sized), so attention weights can be read and speed switched.

``MultiHeadAttention`` uses ``F.scaled_dot_product_attention`` unless ``record_weights`` is set, in which
case it computes softmax(QKᵀ/√d) explicitly and keeps the weights (B, heads, Lq, Lk) in ``.weights``
(SATO's attention loss reads them). Key masks are bool, True = a real key that may be attended.

``kernel = "auto"`` (``set_attention_kernel``) runs ``batched_attention`` instead of SDPA where this CPU's
SDPA kernel is slow: bf16 inference on the CPU over at most ``SHORT_KEYS`` keys with many (batch × head)
rows, DiP's batched shapes (benchmarks/RESULTS.md, "Attention kernels at the generators' shapes"); GPUs
always take SDPA. A module is "sdpa" until set; the pipeline's Generator sets "auto" (the quality check is
in RESULTS.md too).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

KERNELS = ("sdpa", "auto")
SHORT_KEYS = 64  # "auto": at most this many keys ...
MANY_ROWS = 32  # ... and at least this many batch × head rows (1.4× at 32 rows, 0.95× at 8: RESULTS.md)
VECTOR_KEYS = 16  # fp32 softmax over fewer keys (DiP's text: ~14 tokens) is written out (batched_attention)


def batched_attention(q: Tensor, k: Tensor, v: Tensor, mask: Tensor | None = None) -> Tensor:
    """softmax(QKᵀ/√d)V as two batched products over (B·H) rows: the mask enters the first product as
    -inf, the softmax runs in fp32 (bf16's is slower on this CPU and rounds the weights)."""
    b, h, lq, d = q.shape
    lk = k.shape[2]
    q3, k3, v3 = q.reshape(b * h, lq, d), k.reshape(b * h, lk, d), v.reshape(b * h, lk, d)
    if mask is None:
        scores = torch.bmm(q3, k3.transpose(1, 2)) * (1.0 / math.sqrt(d))
    else:
        add = torch.zeros(mask.shape, dtype=q.dtype, device=q.device).masked_fill(~mask, float("-inf"))
        scores = torch.baddbmm(add.expand(b, h, lq, lk).reshape(b * h, lq, lk), q3, k3.transpose(1, 2),
                               alpha=1.0 / math.sqrt(d))  # fmt: skip
    scores = scores.float()
    if lk < VECTOR_KEYS:  # torch's CPU softmax has no vector path over so few keys: ~6x slower than this
        scores = (scores - scores.amax(-1, keepdim=True)).exp_()
        weights = (scores / scores.sum(-1, keepdim=True)).to(v.dtype)
    else:
        weights = scores.softmax(-1).to(v.dtype)
    return torch.bmm(weights, v3).reshape(b, h, lq, d)


class MultiHeadAttention(nn.Module):
    def __init__(self, d_model: int, heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        if d_model % heads:
            raise ValueError(f"d_model {d_model} is not divisible by heads {heads}")
        self.heads, self.dropout = heads, dropout
        self.q = nn.Linear(d_model, d_model)
        self.kv = nn.Linear(d_model, 2 * d_model)
        self.out = nn.Linear(d_model, d_model)
        self.record_weights = False
        self.weights: Tensor | None = None
        self.kernel = "sdpa"

    def _split(self, x: Tensor) -> Tensor:  # (B, L, d) -> (B, H, L, d/H)
        b, n, d = x.shape
        return x.view(b, n, self.heads, d // self.heads).transpose(1, 2)

    def key_values(self, memory: Tensor) -> tuple[Tensor, Tensor]:
        """Per-head keys and values of ``memory`` (B, L, d); computing them once lets callers cache them."""
        k, v = self.kv(memory).chunk(2, dim=-1)
        return self._split(k), self._split(v)

    def forward(
        self,
        x: Tensor,
        memory: Tensor | None = None,
        key_mask: Tensor | None = None,
        kv: tuple[Tensor, Tensor] | None = None,
        residual: Tensor | None = None,
    ) -> Tensor:
        """``residual``, when given, is added to the output (fused into the last product when packed)."""
        q = self._split(self.q(x))
        k, v = kv if kv is not None else self.key_values(x if memory is None else memory)
        mask = None if key_mask is None else key_mask[:, None, None, :]
        p = self.dropout if self.training else 0.0
        if self.record_weights:
            scores = (q @ k.transpose(-2, -1)) / math.sqrt(q.shape[-1])
            if mask is not None:
                scores = scores.masked_fill(~mask, float("-inf"))
            w = scores.softmax(-1)
            self.weights = w
            y = F.dropout(w, p, self.training) @ v
        elif (self.kernel == "auto" and p == 0.0 and q.dtype == torch.bfloat16 and q.device.type == "cpu"
              and k.shape[2] <= SHORT_KEYS and q.shape[0] * q.shape[1] >= MANY_ROWS):  # fmt: skip
            y = batched_attention(q, k, v, mask)
        else:
            y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=p)
        b, h, n, hd = y.shape
        return linear_add(self.out, y.transpose(1, 2).reshape(b, n, h * hd), residual)


class FeedForward(nn.Module):
    def __init__(self, d_model: int, ff: int, dropout: float) -> None:
        super().__init__()
        self.fc1, self.fc2, self.drop = nn.Linear(d_model, ff), nn.Linear(ff, d_model), nn.Dropout(dropout)
        self.act = nn.GELU()  # exact (erf); models.packed fuses it into fc1 and makes this an Identity

    def forward(self, x: Tensor, residual: Tensor | None = None) -> Tensor:
        return linear_add(self.fc2, self.drop(self.act(self.fc1(x))), residual)


def linear_add(layer: nn.Module, x: Tensor, residual: Tensor | None) -> Tensor:
    """``layer(x) + residual``; a packed layer (models.packed) adds it inside its product as a post-op."""
    if residual is None:
        return layer(x)
    if getattr(layer, "fuses_add", False):
        return layer(x, residual)
    return layer(x) + residual


class Residual(nn.Module):
    """x + drop(f(x)) with a LayerNorm before f (pre-norm) or after the sum (post-norm, as torch's default)."""

    def __init__(self, d_model: int, dropout: float, norm_first: bool) -> None:
        super().__init__()
        self.norm, self.drop, self.norm_first = nn.LayerNorm(d_model), nn.Dropout(dropout), norm_first

    def forward(self, x: Tensor, f, *args, **kwargs) -> Tensor:  # noqa: ANN001 - f is any sub-layer
        if not self.training or self.drop.p == 0:  # no dropout between f and the sum: f adds x itself
            if self.norm_first:
                return f(self.norm(x), *args, residual=x, **kwargs)
            return self.norm(f(x, *args, residual=x, **kwargs))
        if self.norm_first:
            return x + self.drop(f(self.norm(x), *args, **kwargs))
        return self.norm(x + self.drop(f(x, *args, **kwargs)))


class EncoderBlock(nn.Module):
    """Self-attention + feed-forward (MDM)."""

    def __init__(self, d_model: int, heads: int, ff: int, dropout: float, norm_first: bool) -> None:
        super().__init__()
        self.attn, self.ff = MultiHeadAttention(d_model, heads, dropout), FeedForward(d_model, ff, dropout)
        self.r1, self.r2 = Residual(d_model, dropout, norm_first), Residual(d_model, dropout, norm_first)

    def forward(self, x: Tensor, key_mask: Tensor | None = None) -> Tensor:
        x = self.r1(x, self.attn, key_mask=key_mask)
        return self.r2(x, self.ff)


class DecoderBlock(nn.Module):
    """Self-attention, cross-attention to a memory (given as per-head K/V), feed-forward (DiP)."""

    def __init__(self, d_model: int, heads: int, ff: int, dropout: float, norm_first: bool) -> None:
        super().__init__()
        self.self_attn = MultiHeadAttention(d_model, heads, dropout)
        self.cross_attn = MultiHeadAttention(d_model, heads, dropout)
        self.ff = FeedForward(d_model, ff, dropout)
        self.r1, self.r2, self.r3 = (Residual(d_model, dropout, norm_first) for _ in range(3))

    def forward(
        self, x: Tensor, memory_kv: tuple[Tensor, Tensor], memory_mask: Tensor | None, self_mask: Tensor | None = None
    ) -> Tensor:
        x = self.r1(x, self.self_attn, key_mask=self_mask)
        x = self.r2(x, self.cross_attn, key_mask=memory_mask, kv=memory_kv)
        return self.r3(x, self.ff)


def set_record_attention(model: nn.Module, on: bool = True) -> list[MultiHeadAttention]:
    """Switch weight recording on every attention layer of ``model``; returns those layers in order."""
    layers = [m for m in model.modules() if isinstance(m, MultiHeadAttention)]
    for m in layers:
        m.record_weights, m.weights = on, None
    return layers


def set_attention_kernel(model: nn.Module, kernel: str) -> list[MultiHeadAttention]:
    """Choose the attention kernel ("sdpa" or "auto") of every attention layer of ``model``."""
    if kernel not in KERNELS:
        raise ValueError(f"attention kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")
    layers = [m for m in model.modules() if isinstance(m, MultiHeadAttention)]
    for m in layers:
        m.kernel = kernel
    return layers


__all__ = ["MultiHeadAttention", "FeedForward", "linear_add", "EncoderBlock", "DecoderBlock", "set_record_attention",
           "set_attention_kernel", "batched_attention", "KERNELS"]
