"""all-MiniLM-L6-v2 as a plain PyTorch module (a 6-layer, 384-d BERT encoder).

Written out here instead of loaded through ``transformers`` because importing and building the
transformers model took ~2.3 s of every CLI start (issue 7's cold start); this module builds in
milliseconds and reads the same ``model.safetensors`` with the same parameter names, so its outputs
match the reference (tests/test_text_encoder.py checks it against sentence-transformers).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn


class BertLayer(nn.Module):
    """Post-norm BERT block; submodule names follow the checkpoint (``attention.self.query`` ...)."""

    def __init__(self, dim: int, heads: int, ff: int, eps: float, dropout: float):
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.attention = nn.Module()
        self.attention.self = nn.Module()
        self.attention.self.query = nn.Linear(dim, dim)
        self.attention.self.key = nn.Linear(dim, dim)
        self.attention.self.value = nn.Linear(dim, dim)
        self.attention.output = nn.Module()
        self.attention.output.dense = nn.Linear(dim, dim)
        self.attention.output.LayerNorm = nn.LayerNorm(dim, eps=eps)
        self.intermediate = nn.Module()
        self.intermediate.dense = nn.Linear(dim, ff)
        self.output = nn.Module()
        self.output.dense = nn.Linear(ff, dim)
        self.output.LayerNorm = nn.LayerNorm(dim, eps=eps)

    def forward(self, x: torch.Tensor, key_bias: torch.Tensor, return_attention: bool
                ) -> tuple[torch.Tensor, torch.Tensor | None]:  # fmt: skip
        b, length, dim = x.shape
        sa = self.attention.self

        def split(t: torch.Tensor) -> torch.Tensor:
            return t.view(b, length, self.heads, dim // self.heads).transpose(1, 2)

        q, k, v = split(sa.query(x)), split(sa.key(x)), split(sa.value(x))
        p_drop = self.dropout if self.training else 0.0
        probs = None
        if return_attention:
            scores = q @ k.transpose(-1, -2) / math.sqrt(dim // self.heads) + key_bias
            probs = scores.softmax(-1)
            ctx = F.dropout(probs, p_drop, self.training) @ v
        else:
            ctx = F.scaled_dot_product_attention(q, k, v, attn_mask=key_bias, dropout_p=p_drop)
        ctx = ctx.transpose(1, 2).reshape(b, length, dim)
        out = self.attention.output
        x = out.LayerNorm(x + F.dropout(out.dense(ctx), p_drop, self.training))
        h = self.output.dense(F.gelu(self.intermediate.dense(x)))  # exact (erf) GELU, as BERT
        return self.output.LayerNorm(x + F.dropout(h, p_drop, self.training)), probs


class MiniLM(nn.Module):
    """BERT encoder without pooler: token ids and mask → last hidden states (and attention maps)."""

    def __init__(self, config: dict):
        super().__init__()
        dim, eps = int(config["hidden_size"]), float(config["layer_norm_eps"])
        self.embeddings = nn.Module()
        self.embeddings.word_embeddings = nn.Embedding(int(config["vocab_size"]), dim)
        self.embeddings.position_embeddings = nn.Embedding(int(config["max_position_embeddings"]), dim)
        self.embeddings.token_type_embeddings = nn.Embedding(int(config["type_vocab_size"]), dim)
        self.embeddings.LayerNorm = nn.LayerNorm(dim, eps=eps)
        self.dropout = float(config["hidden_dropout_prob"])
        self.encoder = nn.Module()
        self.encoder.layer = nn.ModuleList(
            BertLayer(dim, int(config["num_attention_heads"]), int(config["intermediate_size"]), eps, self.dropout)
            for _ in range(int(config["num_hidden_layers"]))
        )

    def forward(self, input_ids: torch.Tensor, mask: torch.Tensor, return_attention: bool = False
                ) -> tuple[torch.Tensor, tuple[torch.Tensor, ...] | None]:  # fmt: skip
        e = self.embeddings
        positions = torch.arange(input_ids.shape[1], device=input_ids.device)
        x = e.word_embeddings(input_ids) + e.position_embeddings(positions) + e.token_type_embeddings.weight[0]
        x = F.dropout(e.LayerNorm(x), self.dropout if self.training else 0.0, self.training)
        # additive key mask (B, 1, 1, L): padding keys get the dtype's most negative value, as BERT does
        key_bias = torch.zeros(mask.shape, dtype=x.dtype, device=x.device)
        key_bias = key_bias.masked_fill(~mask, torch.finfo(x.dtype).min)[:, None, None, :]
        maps = []
        for layer in self.encoder.layer:
            x, probs = layer(x, key_bias, return_attention)
            maps.append(probs)
        return x, tuple(maps) if return_attention else None


def load_minilm(folder: str | Path) -> MiniLM:
    """Build the network from ``config.json`` and load ``model.safetensors`` (pooler weights unused)."""
    from safetensors.torch import load_file

    folder = Path(folder)
    config = json.loads((folder / "config.json").read_text())
    model = MiniLM(config)
    state = {k: v for k, v in load_file(str(folder / "model.safetensors")).items()
             if not k.startswith("pooler.") and k != "embeddings.position_ids"}  # fmt: skip
    model.load_state_dict(state, strict=True)
    return model
