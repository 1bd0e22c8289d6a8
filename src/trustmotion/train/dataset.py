"""Training windows from HumanML3D-layout samples, with per-caption text-encoding cache.

Every random choice of a batch (which samples, crop offsets, which caption, and the diffusion step,
noise and condition dropout drawn by the loop) comes from a numpy generator seeded by
(seed, stream, step, position in the global batch). A batch therefore depends only on the step, which is
what makes resuming exact and lets N processes each take a slice of the same global batch.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

from trustmotion.errors import TrustmotionError

TRAIN_STREAM, VAL_STREAM = 1, 2


class TextBank:
    """Caption -> (pooled (384,) fp32, tokens (n_real, 384) fp16); each caption is encoded once per run."""

    def __init__(self, encode: Callable[[list[str]], Any]) -> None:
        self.encode = encode
        self._cache: dict[str, tuple[Tensor, Tensor]] = {}
        self.encoded = 0

    def ensure(self, captions: Sequence[str]) -> None:
        todo = sorted({c for c in captions if c not in self._cache})
        if not todo:
            return
        enc = self.encode(todo)
        mask = enc.mask.to(torch.bool)
        for k, caption in enumerate(todo):
            n = int(mask[k].sum())
            # tokens kept in fp16: a corpus of ~12k captions then holds ~150 MB instead of ~300 MB
            self._cache[caption] = (enc.pooled[k].float().clone(), enc.tokens[k, :n].half().clone())
        self.encoded += len(todo)

    def get(self, caption: str) -> tuple[Tensor, Tensor]:
        self.ensure([caption])
        return self._cache[caption]


def plan_batch(
    seed: int, stream: int, step: int, n_items: int, global_batch: int, rank: int = 0, world: int = 1,
    weights: np.ndarray | None = None,
) -> list[tuple[int, np.random.Generator]]:
    """This process's share of global batch ``step``: (item index, its own generator) pairs. ``weights``: the
    items' sampling probabilities (uniform without them, and then the same batches as before they existed)."""
    if global_batch % world:
        raise TrustmotionError(f"batch size {global_batch} is not divisible by {world} processes")
    rng = np.random.default_rng([seed, stream, step])
    if weights is None:
        picks = rng.integers(0, n_items, size=global_batch)
    else:
        if len(weights) != n_items:
            raise TrustmotionError(f"sampling weights: {len(weights)} for {n_items} items")
        picks = rng.choice(n_items, size=global_batch, p=weights)
    per = global_batch // world
    return [(int(picks[j]), np.random.default_rng([seed, stream, step, j]))
            for j in range(rank * per, (rank + 1) * per)]


class MotionWindows:
    """Normalised windows of samples: whole clips cropped to ``max_frames`` (MDM) or
    ``prefix_len + chunk_len`` frames at random offsets (DiP; samples shorter than that but at least one chunk
    long get a still prefix of their first frame, shorter ones are left out).

    ``samples`` follow the corpus contract: ``.id``, ``.features`` (T, 263) un-normalised, ``.captions``.
    ``extra``: per sample, more captions of its content (``data.extra_captions``); a training item takes one of
    them with probability ``extra_prob`` instead of one of its own. Without extras no random draw is added, so
    the batches are the same as before extras existed.
    """

    def __init__(
        self,
        samples: Sequence[Any],
        mean: np.ndarray,
        std: np.ndarray,
        *,
        mode: str,
        text: TextBank,
        max_frames: int = 196,
        prefix_len: int = 20,
        chunk_len: int = 40,
        extra: Sequence[Sequence[str]] | None = None,
        extra_prob: float = 0.0,
        contents: Sequence[str | None] | None = None,
    ) -> None:
        if mode not in ("mdm", "dip"):
            raise TrustmotionError(f"dataset mode must be 'mdm' or 'dip', got {mode!r}")
        self.mode, self.text = mode, text
        if extra is not None and len(extra) != len(samples):
            raise TrustmotionError(f"extra captions: {len(extra)} lists for {len(samples)} samples")
        if contents is not None and len(contents) != len(samples):
            raise TrustmotionError(f"content labels: {len(contents)} for {len(samples)} samples")
        if not 0.0 <= extra_prob <= 1.0:
            raise TrustmotionError(f"extra caption probability must be in [0, 1], got {extra_prob}")
        self.extra_prob = float(extra_prob)
        self.max_frames, self.prefix_len, self.chunk_len = max_frames, prefix_len, chunk_len
        # DiP needs prefix + chunk frames; a shorter clip (>= one chunk) gets its prefix padded with copies
        # of its first frame, a still start like the standing-pose prefix generation begins from
        need = chunk_len if mode == "dip" else 1
        mean = np.asarray(mean, dtype=np.float32)
        std = np.asarray(std, dtype=np.float32)
        self.items: list[tuple[str, np.ndarray, list[str]]] = []
        self.extra: list[list[str]] = []
        self.contents: list[str | None] = []  # per item, its content label (None: unknown)
        self.skipped = 0
        for k, s in enumerate(samples):
            feats = np.asarray(s.features, dtype=np.float32)
            if feats.ndim != 2 or feats.shape[1] != mean.shape[0]:
                raise TrustmotionError(f"sample {s.id}: features must be (T, {mean.shape[0]}), got {feats.shape}")
            if feats.shape[0] < need or not s.captions:
                self.skipped += 1
                continue
            if mode == "dip" and feats.shape[0] < prefix_len + chunk_len:
                pad = prefix_len + chunk_len - feats.shape[0]
                feats = np.concatenate([np.repeat(feats[:1], pad, axis=0), feats])
            self.items.append((s.id, (feats - mean) / std, list(s.captions)))
            self.extra.append(list(extra[k]) if extra is not None else [])
            self.contents.append(contents[k] if contents is not None else None)
        if not self.items:
            raise TrustmotionError(f"no usable samples for {mode} (need >= {need} frames and a caption)")

    def __len__(self) -> int:
        return len(self.items)

    def balanced_weights(self, balance: float) -> np.ndarray | None:
        """Sampling probabilities that weigh each item by count(its content) ** -``balance``: 0 keeps uniform
        sampling (None), 1 gives every content the same share; rare contents are otherwise seen too seldom for
        the generator to learn them."""
        if balance == 0:
            return None
        if not 0 <= balance <= 1:  # NaN too
            raise TrustmotionError(f"content balance must be in [0, 1], got {balance}", param="content_balance")
        if any(c is None for c in self.contents):
            raise TrustmotionError("content balance needs every training sample's content label (the corpus' "
                                   "labels.json); this corpus has none for some samples", param="content_balance")
        counts = Counter(self.contents)
        w = np.array([counts[c] ** -balance for c in self.contents], dtype=np.float64)
        return w / w.sum()

    @property
    def captions(self) -> list[str]:
        return sorted({c for _, _, caps in self.items for c in caps} | {c for e in self.extra for c in e})

    def item(self, index: int, rng: np.random.Generator) -> dict[str, Any]:
        sid, feats, caps = self.items[index]
        window = self.max_frames if self.mode == "mdm" else self.prefix_len + self.chunk_len
        n = min(window, feats.shape[0])
        start = int(rng.integers(0, feats.shape[0] - n + 1))
        extra = self.extra[index]
        if extra and self.extra_prob > 0 and rng.random() < self.extra_prob:
            caption = extra[int(rng.integers(0, len(extra)))]
        else:
            caption = caps[int(rng.integers(0, len(caps)))]
        return {"id": sid, "frames": feats[start : start + n], "caption": caption}

    def collate(self, items: Sequence[dict[str, Any]]) -> dict[str, Any]:
        """``x0`` (B, T, 263) targets, ``mask`` (B, T) for MDM, and the model's ``cond`` dict."""
        self.text.ensure([it["caption"] for it in items])
        encs = [self.text.get(it["caption"]) for it in items]
        if self.mode == "mdm":
            lengths = [it["frames"].shape[0] for it in items]
            n = max(lengths)
            x0 = torch.zeros(len(items), n, items[0]["frames"].shape[1])
            for k, it in enumerate(items):
                x0[k, : lengths[k]] = torch.from_numpy(it["frames"])
            mask = torch.arange(n)[None, :] < torch.tensor(lengths)[:, None]
            cond = {"pooled": torch.stack([e[0] for e in encs]), "mask": mask}
            return {"x0": x0, "mask": mask, "cond": cond, "captions": [it["caption"] for it in items]}
        frames = torch.from_numpy(np.stack([it["frames"] for it in items]))
        n_tok = max(e[1].shape[0] for e in encs)
        tokens = torch.zeros(len(items), n_tok, encs[0][1].shape[1])
        token_mask = torch.zeros(len(items), n_tok, dtype=torch.bool)
        for k, e in enumerate(encs):
            tokens[k, : e[1].shape[0]], token_mask[k, : e[1].shape[0]] = e[1], True
        cond = {"prefix": frames[:, : self.prefix_len], "tokens": tokens, "token_mask": token_mask,
                "pooled": torch.stack([e[0] for e in encs])}  # used by a DiP with a sentence slot
        return {"x0": frames[:, self.prefix_len :], "mask": None, "cond": cond,
                "captions": [it["caption"] for it in items]}
