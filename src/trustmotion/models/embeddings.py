"""Sinusoidal position/timestep embeddings (as in MDM's PositionalEncoding and TimestepEmbedder)."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


def sinusoidal(positions: Tensor, dim: int) -> Tensor:
    """(N,) positions -> (N, dim): sin on even channels, cos on odd ones, wavelengths up to 10000·2π."""
    if dim % 2:
        raise ValueError(f"sinusoidal embedding needs an even dim, got {dim}")
    freqs = torch.exp(torch.arange(0, dim, 2, dtype=torch.float32) * (-math.log(10000.0) / dim))
    angles = positions.to(torch.float32)[:, None] * freqs[None, :].to(positions.device)
    out = torch.empty(positions.shape[0], dim, device=positions.device)
    out[:, 0::2], out[:, 1::2] = torch.sin(angles), torch.cos(angles)
    return out


class PositionalEncoding(nn.Module):
    """Adds a fixed sinusoidal table to a (B, L, d) sequence, then dropout."""

    def __init__(self, d_model: int, max_len: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.register_buffer("table", sinusoidal(torch.arange(max_len), d_model), persistent=False)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        if x.shape[1] > self.table.shape[0]:
            raise ValueError(f"sequence of {x.shape[1]} exceeds the positional table ({self.table.shape[0]})")
        return self.drop(x + self.table[: x.shape[1]].to(x.dtype))


class TimestepEmbedding(nn.Module):
    """Diffusion step t (B,) -> (B, d): sinusoidal features through Linear–SiLU–Linear."""

    def __init__(self, d_model: int) -> None:
        super().__init__()
        self.d_model = d_model
        self.mlp = nn.Sequential(nn.Linear(d_model, d_model), nn.SiLU(), nn.Linear(d_model, d_model))

    def forward(self, t: Tensor) -> Tensor:
        return self.mlp(sinusoidal(t, self.d_model).to(self.mlp[0].weight.dtype))
