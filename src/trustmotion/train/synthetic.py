"""A tiny synthetic corpus and a stand-in text encoder, for smoke runs and tests without real data.

``synthetic_samples`` makes smooth motions (one sinusoid per feature, a different frequency/phase per
sample) with one caption each; ``HashTextEncoder`` maps each text to fixed random features seeded by
the text's bytes, with the encoder's output contract (``pooled``, ``tokens``, ``mask``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor


@dataclass
class SyntheticSample:
    id: str
    features: np.ndarray
    captions: list[str]

    @property
    def length(self) -> int:
        return int(self.features.shape[0])


def synthetic_samples(n: int, length: int = 80, dim: int = 263, seed: int = 0) -> list[SyntheticSample]:
    rng = np.random.default_rng(seed)
    t = np.arange(length, dtype=np.float32)[:, None]
    out = []
    for k in range(n):
        freq = rng.uniform(0.05, 0.3, size=dim).astype(np.float32)
        phase = rng.uniform(0, 2 * np.pi, size=dim).astype(np.float32)
        amp = rng.uniform(0.5, 2.0, size=dim).astype(np.float32)
        feats = amp * np.sin(freq * t + phase) + rng.normal(0, 0.5, size=dim).astype(np.float32)
        out.append(SyntheticSample(f"syn{k:04d}", feats.astype(np.float32), [f"synthetic motion number {k}"]))
    return out


def statistics(samples: list[SyntheticSample]) -> tuple[np.ndarray, np.ndarray]:
    allf = np.concatenate([s.features for s in samples])
    return allf.mean(0), allf.std(0) + 1e-3


@dataclass
class HashEncoding:
    pooled: Tensor  # (B, dim)
    tokens: Tensor  # (B, L, dim)
    mask: Tensor  # (B, L) bool


class HashTextEncoder:
    """Deterministic per-text random features: one token per word plus two, like [CLS] ... [SEP]."""

    def __init__(self, dim: int = 384) -> None:
        self.dim = dim
        self.calls: list[list[str]] = []

    def _vec(self, text: str, slot: int) -> Tensor:
        seed = int.from_bytes(hashlib.sha256(f"{slot}:{text}".encode()).digest()[:8], "little")
        return torch.randn(self.dim, generator=torch.Generator().manual_seed(seed))

    def encode(self, texts: list[str]) -> HashEncoding:
        self.calls.append(list(texts))
        lengths = [len(t.split()) + 2 for t in texts]
        n = max(lengths)
        tokens = torch.zeros(len(texts), n, self.dim)
        for b, text in enumerate(texts):
            for j in range(lengths[b]):
                tokens[b, j] = self._vec(text, j)
        mask = torch.arange(n)[None, :] < torch.tensor(lengths)[:, None]
        pooled = torch.stack([self._vec(t, -1) for t in texts])
        return HashEncoding(pooled=pooled, tokens=tokens, mask=mask)

    __call__ = encode
