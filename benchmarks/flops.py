"""Analytic FLOP counts of one denoiser forward (2 per multiply-add: the matmuls and the attention products),
for the speed benchmarks' % of the matmul ceiling. Benchmark code, so it lives here and not in the model files;
``tests/test_models_*`` check each count against torch's FLOP counter."""

from __future__ import annotations

from torch import nn


def forward_flops(model: nn.Module, n: int, batch: int = 1, cached_text: bool = False) -> int:
    """One forward of ``model``: ``n`` is DiP's text tokens (``cached_text`` leaves out the text K/V that DiP
    computes once per prompt) or MDM's frames."""
    if model.arch == "dip":
        d, f, t = model.d_model, model.ff_dim, model.prefix_len + model.chunk_len
        self_attn = 2 * t * d * 4 * d
        cross = 2 * t * d * 2 * d + 2 * 1 * d * 2 * d
        text_kv = 0 if cached_text else 2 * n * d * 2 * d
        per_layer = self_attn + cross + text_kv + 2 * 2 * t * d * f
        io = 2 * t * model.feature_dim * d + 2 * model.chunk_len * d * model.feature_dim + 2 * 2 * d * d
        text_proj = 0 if cached_text else 2 * n * model.text_dim * d
        return batch * (model.layers * per_layer + io + text_proj) + attention_flops(model, n, batch)
    if cached_text:
        raise ValueError("forward_flops: cached_text is DiP's (MDM has no text K/V to cache)")
    d, f, t = model.d_model, model.ff_dim, n + 1
    per_layer = 2 * t * d * 4 * d + 2 * 2 * t * d * f
    io = 2 * n * d * model.feature_dim * 2 + 2 * model.text_dim * d + 2 * 2 * d * d
    return batch * (model.layers * per_layer + io) + attention_flops(model, n, batch)


def attention_flops(model: nn.Module, n: int, batch: int = 1) -> int:
    """The part of ``forward_flops`` in the attention products (QKᵀ and ·V; DiP's self- and cross-attention)."""
    if model.arch == "dip":
        d, t, m = model.d_model, model.prefix_len + model.chunk_len, n + 1
        return batch * model.layers * (2 * 2 * t * t * d + 2 * 2 * t * m * d)
    t = n + 1
    return batch * model.layers * 2 * 2 * t * t * model.d_model
