"""DiP, CLoSD's Diffusion Planner: an autoregressive transformer decoder that predicts x0 of a chunk.

Self-attention runs (not causally) over [clean prefix (P frames) ; x_t (C frames)]; cross-attention reads a
memory [timestep token ; Linear(text tokens)] with the text padding mask (CLoSD's "concat" timestep mode).
Prefix outputs are dropped: the model returns (B, C, 263). ``cond`` is a dict:
- ``prefix`` (B, P, 263) clean normalised frames preceding the chunk;
- ``tokens`` (B, L, 384) text token features and ``token_mask`` (B, L) bool, True = real token;
- ``pooled`` (B, 384), the sentence embedding: read only by a model built with ``sentence_token``;
- ``words_off`` (B,) bool, optional, with ``sentence_token``: those rows read the sentence slot alone, not their
  word tokens (training's word dropout; a model built with ``word_tokens=False`` does so for every row);
- ``uncond`` (B,) bool, optional: null condition (zeroed text, only one memory slot kept, so the
  unconditional output does not depend on the caption's length);
- ``text_kv``, optional: per-layer text K/V from ``prepare`` (computed once per prompt, reused per step).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn

from trustmotion.errors import TrustmotionError
from trustmotion.models.attention import DecoderBlock
from trustmotion.models.embeddings import PositionalEncoding, TimestepEmbedding


class DiP(nn.Module):
    arch = "dip"

    def __init__(
        self,
        feature_dim: int = 263,
        text_dim: int = 384,
        d_model: int = 512,
        layers: int = 8,
        heads: int = 4,
        ff: int = 1024,
        dropout: float = 0.1,
        prefix_len: int = 20,
        chunk_len: int = 40,
        norm_first: bool = False,
        sentence_token: bool = False,
        word_tokens: bool = True,
    ) -> None:
        super().__init__()
        self.feature_dim, self.text_dim, self.d_model = feature_dim, text_dim, d_model
        self.layers, self.ff_dim, self.prefix_len, self.chunk_len = layers, ff, prefix_len, chunk_len
        self.input = nn.Linear(feature_dim, d_model)
        self.text = nn.Linear(text_dim, d_model)
        # optional: the pooled sentence embedding as one more memory slot before the word tokens, so the whole
        # sentence's meaning is one key to attend to, not only spread over its words (issue 26)
        self.sentence = nn.Linear(text_dim, d_model) if sentence_token else None
        if not (word_tokens or sentence_token):
            raise TrustmotionError("DiP without word tokens needs the sentence slot (sentence_token: true)")
        # word_tokens False: the memory is the sentence slot alone, for wording the word tokens were not trained on
        self.word_tokens = word_tokens
        self.time = TimestepEmbedding(d_model)
        self.pos = PositionalEncoding(d_model, prefix_len + chunk_len, dropout)
        self.blocks = nn.ModuleList(DecoderBlock(d_model, heads, ff, dropout, norm_first) for _ in range(layers))
        self.final_norm = nn.LayerNorm(d_model) if norm_first else nn.Identity()
        self.output = nn.Linear(d_model, feature_dim)

    def text_memory(self, cond: dict[str, Any]) -> tuple[list[tuple[Tensor, Tensor]], Tensor]:
        """Per-layer (K, V) of the projected text tokens and their key mask (B, L)."""
        tokens, mask = cond["tokens"], cond["token_mask"].to(torch.bool)
        uncond = cond.get("uncond")
        if uncond is not None:
            drop = uncond.to(device=tokens.device, dtype=torch.bool)
            tokens = tokens * (~drop).to(tokens.dtype)[:, None, None]
            only_first = torch.zeros_like(mask)
            only_first[:, 0] = True
            mask = torch.where(drop[:, None], only_first, mask)
        if self.sentence is None:
            memory = self.text(tokens)
        else:
            if "pooled" not in cond:
                raise TrustmotionError("DiP with a sentence slot needs cond['pooled'], the sentence embedding")
            pooled = cond["pooled"].to(tokens.dtype)
            if uncond is not None:  # the null condition keeps its first slot, now the (zeroed) sentence's
                pooled = pooled * (~drop).to(pooled.dtype)[:, None]
                mask = torch.where(drop[:, None], torch.zeros_like(mask), mask)
            slot = self.sentence(pooled)[:, None]
            if not self.word_tokens:
                kv = [blk.cross_attn.key_values(slot) for blk in self.blocks]
                return kv, mask.new_ones(mask.shape[0], 1)
            if cond.get("words_off") is not None:
                mask = mask & ~cond["words_off"].to(device=mask.device, dtype=torch.bool)[:, None]
            memory = torch.cat([slot, self.text(tokens)], dim=1)
            mask = torch.cat([mask.new_ones(mask.shape[0], 1), mask], dim=1)
        return [blk.cross_attn.key_values(memory) for blk in self.blocks], mask

    def prepare(self, cond: dict[str, Any]) -> dict[str, Any]:
        """``cond`` with the text K/V precomputed, to reuse across the steps of one sampling run."""
        kv, mask = self.text_memory(cond)
        return {**cond, "text_kv": (kv, mask)}

    def forward(self, x: Tensor, t: Tensor, cond: dict[str, Any]) -> Tensor:
        b, n, _ = x.shape
        prefix = cond["prefix"]
        if n != self.chunk_len or prefix.shape[1] != self.prefix_len:
            raise TrustmotionError(
                f"DiP: expected a prefix of {self.prefix_len} and a chunk of {self.chunk_len} frames, "
                f"got {prefix.shape[1]} and {n}"
            )
        text_kv, text_mask = cond["text_kv"] if "text_kv" in cond else self.text_memory(cond)
        time_token = self.time(t)[:, None]  # (B, 1, d): the extra memory slot before the text
        memory_mask = torch.cat([text_mask.new_ones(b, 1), text_mask], dim=1)
        h = self.pos(self.input(torch.cat([prefix.to(x.dtype), x], dim=1)))
        for block, (k_text, v_text) in zip(self.blocks, text_kv, strict=True):
            k_t, v_t = block.cross_attn.key_values(time_token)
            kv = (torch.cat([k_t, k_text.to(k_t.dtype)], 2), torch.cat([v_t, v_text.to(v_t.dtype)], 2))
            h = block(h, kv, memory_mask)
        return self.output(self.final_norm(h[:, self.prefix_len :]))
