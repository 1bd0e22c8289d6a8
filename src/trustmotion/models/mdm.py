"""MDM (Tevet et al. 2023): a transformer encoder over [condition token ; frames] that predicts x0.

Layout is batch-first: x (B, T, 263) normalised features. ``cond`` is a dict:
- ``pooled`` (B, 384): pooled sentence embedding of the caption;
- ``mask`` (B, T) bool, True on real frames (padding is masked as keys in every attention layer, MDM's
  ``--mask_frames`` behaviour, and padded outputs are zeroed);
- ``uncond`` (B,) bool, optional: use the null condition (zeroed text embedding, as MDM does) — set by
  condition dropout in training and by the classifier-free-guidance wrapper when sampling.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn

from trustmotion.errors import TrustmotionError
from trustmotion.models.attention import EncoderBlock
from trustmotion.models.embeddings import PositionalEncoding, TimestepEmbedding


def keep_text(cond: dict[str, Any], batch: int, device: torch.device) -> Tensor | None:
    """(B, 1) float multiplier, 0 where ``cond["uncond"]`` is set; None when nothing is dropped."""
    uncond = cond.get("uncond")
    if uncond is None:
        return None
    return (~uncond.to(device=device, dtype=torch.bool)).to(torch.float32).reshape(batch, 1)


class MDM(nn.Module):
    arch = "mdm"

    def __init__(
        self,
        feature_dim: int = 263,
        text_dim: int = 384,
        d_model: int = 512,
        layers: int = 8,
        heads: int = 4,
        ff: int = 1024,
        dropout: float = 0.1,
        max_frames: int = 196,
        norm_first: bool = False,
    ) -> None:
        super().__init__()
        self.feature_dim, self.text_dim, self.d_model = feature_dim, text_dim, d_model
        self.layers, self.ff_dim, self.max_frames = layers, ff, max_frames
        self.input = nn.Linear(feature_dim, d_model)
        self.text = nn.Linear(text_dim, d_model)
        self.time = TimestepEmbedding(d_model)
        self.pos = PositionalEncoding(d_model, max_frames + 1, dropout)
        self.blocks = nn.ModuleList(EncoderBlock(d_model, heads, ff, dropout, norm_first) for _ in range(layers))
        self.final_norm = nn.LayerNorm(d_model) if norm_first else nn.Identity()
        self.output = nn.Linear(d_model, feature_dim)

    def condition_token(self, t: Tensor, cond: dict[str, Any], batch: int) -> Tensor:
        pooled = cond["pooled"]
        keep = keep_text(cond, batch, pooled.device)
        if keep is not None:
            pooled = pooled * keep.to(pooled.dtype)
        return self.text(pooled) + self.time(t)

    def forward(self, x: Tensor, t: Tensor, cond: dict[str, Any]) -> Tensor:
        b, n, _ = x.shape
        if n > self.max_frames:
            raise TrustmotionError(f"MDM: {n} frames exceed the model's limit of {self.max_frames}")
        h = torch.cat([self.condition_token(t, cond, b)[:, None], self.input(x)], dim=1)
        h = self.pos(h)
        mask = cond.get("mask")
        key_mask = None
        if mask is not None:
            key_mask = torch.cat([mask.new_ones(b, 1), mask.to(torch.bool)], dim=1)
        for block in self.blocks:
            h = block(h, key_mask)
        out = self.output(self.final_norm(h[:, 1:]))
        if mask is not None:
            out = out * mask.to(out.dtype).unsqueeze(-1)
        return out
