"""Retrieval evaluation of a reward model: text→motion and motion→text R@1/2/3/5/10 and median rank,
on the whole set and in batches of 32 (TMR's small-batch protocol), at t = 0 and at noise levels.

Each sample contributes one (caption, motion) pair; the caption and the crop (at most ``max_frames``)
are drawn from a generator seeded by (seed, sample index), and the noise at level t from (seed, t), so a
table is reproducible and every model sees the same noisy motions. t indexes the generator's 1000-step
training schedule; t = 0 is the clean motion. For the batches of 32 the pairs are shuffled once (seeded).
Metrics come from ``trustmotion.metrics.retrieval_metrics`` (cosine similarity).

With ``groups`` (e.g. content + style labels of a corpus whose captions are paraphrases of a few labels),
a retrieved item counts as correct when it shares the query's group; without, only its own pair counts.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from trustmotion.diffusion.schedule import Schedule, cosine_schedule, q_sample
from trustmotion.errors import TrustmotionError
from trustmotion.metrics import RETRIEVAL_KS, retrieval_metrics

DEFAULT_NOISE_LEVELS = (0, 50, 200, 500, 800)
SMALL_BATCH = 32


@dataclass
class EvalPairs:
    ids: list[str]
    motions: list[np.ndarray]  # normalised (T, 263)
    captions: list[str]
    groups: list[Any] | None = None

    def __len__(self) -> int:
        return len(self.ids)


def eval_pairs(samples: Sequence[Any], mean: np.ndarray, std: np.ndarray, *, max_frames: int = 196,
               seed: int = 0, groups: Sequence[Any] | None = None, limit: int | None = None) -> EvalPairs:  # fmt: skip
    """One deterministic (caption, crop) pair per sample (``.id``, ``.features`` un-normalised, ``.captions``)."""
    mean, std = np.asarray(mean, np.float32), np.asarray(std, np.float32)
    picked = [k for k, s in enumerate(samples) if len(s.captions) and len(s.features)]
    if limit is not None:
        picked = picked[:limit]
    ids, motions, caps, grp = [], [], [], []
    for k in picked:
        s = samples[k]
        rng = np.random.default_rng([seed, k])
        n = min(len(s.features), max_frames)
        start = int(rng.integers(0, len(s.features) - n + 1))
        ids.append(s.id)
        motions.append(((np.asarray(s.features[start : start + n], np.float32) - mean) / std).astype(np.float32))
        caps.append(s.captions[int(rng.integers(0, len(s.captions)))].split("#", 1)[0].strip())
        if groups is not None:
            grp.append(groups[k])
    if not ids:
        raise TrustmotionError("retrieval: no samples with a caption")
    return EvalPairs(ids, motions, caps, grp if groups is not None else None)


def _pad(motions: Sequence[np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
    lengths = torch.tensor([len(m) for m in motions])
    x = torch.zeros(len(motions), int(lengths.max()), motions[0].shape[1])
    for k, m in enumerate(motions):
        x[k, : len(m)] = torch.from_numpy(m)
    return x, torch.arange(x.shape[1])[None, :] < lengths[:, None]


def noised(schedule: Schedule, x0: torch.Tensor, t: int, seed: int, offset: int) -> torch.Tensor:
    """x0 at noise level t with noise drawn from (seed, t, offset); t = 0 returns x0 (clean)."""
    if t == 0:
        return x0
    if not 0 <= t < schedule.num_steps:
        raise TrustmotionError(f"noise level {t} is outside 0..{schedule.num_steps - 1}")
    gen = torch.Generator().manual_seed(int(np.random.default_rng([seed, t, offset]).integers(2**62)))
    noise = torch.randn(x0.shape, generator=gen)
    return q_sample(schedule, x0, torch.full((x0.shape[0],), t), noise)


@torch.no_grad()
def embed_pairs(model: Any, pairs: EvalPairs, t: int = 0, *, seed: int = 0, batch_size: int = 64,
                encode: Callable[[list[str]], Any] | None = None,
                schedule: Schedule | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(text (N, d), motion (N, d)) embeddings; the motions noised to level t."""
    if encode is None:
        from trustmotion.text.encoder import load_text_encoder

        encode = load_text_encoder().encode
    schedule = schedule or cosine_schedule(model.cfg.num_train_steps)
    was_training = model.training
    model.eval()
    texts, motions = [], []
    order = np.argsort([len(m) for m in pairs.motions], kind="stable")  # similar lengths share a batch
    for b in range(0, len(pairs), batch_size):
        idx = order[b : b + batch_size]
        x0, mask = _pad([pairs.motions[i] for i in idx])
        x_t = noised(schedule, x0.to(model.device), t, seed, b) * mask.to(model.device).unsqueeze(-1)
        motions.append((idx, model.motion_embed(x_t, mask.to(model.device), t).float().cpu().numpy()))
        texts.append((idx, model.text_embed(encode([pairs.captions[i] for i in idx])).float().cpu().numpy()))
    model.train(was_training)
    d = motions[0][1].shape[1]
    out_t, out_m = np.zeros((len(pairs), d), np.float32), np.zeros((len(pairs), d), np.float32)
    for (idx, e) in texts:
        out_t[idx] = e
    for (idx, e) in motions:
        out_m[idx] = e
    return out_t, out_m


def retrieval_table(model: Any, pairs: EvalPairs, noise_levels: Sequence[int] = DEFAULT_NOISE_LEVELS, *,
                    seed: int = 0, encode: Callable[[list[str]], Any] | None = None,
                    batch_size: int = SMALL_BATCH, progress: bool = False) -> dict[str, Any]:  # fmt: skip
    """``{"n": N, "levels": {t: {"whole": metrics, "batch32": metrics[, "whole_group", "batch32_group"]}}}``."""
    levels = [int(t) for t in noise_levels]
    perm = np.random.default_rng([seed, 7]).permutation(len(pairs))
    out: dict[str, Any] = {"n": len(pairs), "seed": seed, "levels": {}}
    iterator: Sequence[int] = levels
    if progress:
        from tqdm import tqdm

        iterator = tqdm(levels, desc="retrieval", unit="level")
    for t in iterator:
        text, motion = embed_pairs(model, pairs, t, seed=seed, encode=encode)
        row = {"whole": retrieval_metrics(text, motion)}
        if len(pairs) >= batch_size:
            row[f"batch{batch_size}"] = retrieval_metrics(text[perm], motion[perm], batch_size=batch_size)
        if pairs.groups is not None:
            g = np.asarray(pairs.groups, dtype=object)
            row["whole_group"] = retrieval_metrics(text, motion, groups=g)
            if len(pairs) >= batch_size:
                row[f"batch{batch_size}_group"] = retrieval_metrics(text[perm], motion[perm], batch_size=batch_size,
                                                                    groups=g[perm])  # fmt: skip
        out["levels"][t] = row
    return out


def evaluate_checkpoint(ckpt: str | Path, data: str | Path, split: str = "test",
                        noise_levels: Sequence[int] | None = None, *, seed: int = 0, limit: int | None = None,
                        groups: bool = True, progress: bool = False) -> dict[str, Any]:  # fmt: skip
    """``retrieval_table`` of a reward bundle/checkpoint/run on a corpus split (``trustmotion reward eval``),
    with the label-group variant when ``groups`` and the corpus has labels."""
    from trustmotion.data.humanml3d import load_split
    from trustmotion.reward.model import load_reward_model

    model, config = load_reward_model(ckpt)
    if model.mean is None:
        raise TrustmotionError(f"{ckpt}: the reward model carries no normalisation statistics")
    levels = list(noise_levels or DEFAULT_NOISE_LEVELS)
    bad = [t for t in levels if not 0 <= t < model.cfg.num_train_steps]
    if bad:
        raise TrustmotionError(f"noise_levels must lie in 0..{model.cfg.num_train_steps - 1}, got {bad}",
                               param="noise_levels")
    samples = load_split(data, split)
    if limit is not None:
        samples = samples[:limit]
    group_of = label_groups(Path(data), samples) if groups else None
    max_frames = int(config.get("train", {}).get("max_frames", 196))
    pairs = eval_pairs(samples, model.mean.numpy(), model.std.numpy(), max_frames=max_frames, seed=seed,
                       groups=group_of)
    result = retrieval_table(model, pairs, levels, seed=seed, progress=progress)
    result.update(ckpt=str(ckpt), split=split, step_aware=model.cfg.step_aware)
    return result


def label_groups(root: Path, samples: list[Any]) -> list[Any] | None:
    """Per sample, the (content, style) label of its clip from labels.json; None when the corpus has none."""
    from trustmotion.data.humanml3d import load_labels

    labels = load_labels(root)
    if not labels:
        return None
    out: list[Any] = []
    for s in samples:
        lab = labels.get(getattr(s, "clip_id", s.id)) or {}
        content = lab.get("content")
        out.append(f"{content}|{lab.get('style')}" if content is not None else f"id:{s.id}")
    return out


def format_table(result: dict[str, Any], ks: Sequence[int] = RETRIEVAL_KS) -> str:
    """A plain-text table: one row per (noise level, protocol), R@k in percent and median ranks."""
    head = ["t", "protocol"] + [f"T2M R@{k}" for k in ks] + ["T2M MedR"] + [f"M2T R@{k}" for k in ks] + ["M2T MedR"]
    rows = [head]
    for t, row in result["levels"].items():
        for proto, m in row.items():
            cells = [str(t), proto]
            for side in ("t2m", "m2t"):
                cells += [f"{100 * m[f'{side}_R@{k}']:.2f}" for k in ks] + [f"{m[f'{side}_median_rank']:.1f}"]
            rows.append(cells)
    widths = [max(len(r[c]) for r in rows) for c in range(len(head))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    return f"retrieval on {result['n']} pairs (R@k in %, cosine)\n" + "\n".join(lines)
