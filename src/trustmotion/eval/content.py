"""The content judge: which of the corpus' contents ("walk", "wave-left-hand", "bow", ...) a motion shows.

It reads the motion only, never the text that asked for it, so no rewording can fool it: content accuracy
(top-1 and top-3 of the judged content against the content the prompt asked for) says whether a generator
followed a prompt in words its training never saw, where R-precision's text encoder only knows the corpus'
phrasings.

Network (small enough to train on a CPU and ship under 5 MB): the motion's 263 HumanML3D features, normalised
by the judge's own statistics, through ``layers`` Conv1d blocks (the first at stride 1, the others at stride 2,
padding past each clip's end zeroed after every block so batch padding cannot leak in), masked mean and max
pooling over time, and a linear layer to the content logits. Left and right stay apart: the features are not
mirror-symmetric. Training (``train_content_judge``) goes through ``train.engine.fit``: random crops of each
clip, class-weighted cross-entropy (weight ∝ count^−``balance``), the weights with the best val top-1 kept.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from trustmotion.errors import TrustmotionError
from trustmotion.eval.evaluator import N_FEATURES, evaluator_statistics, parameter_count
from trustmotion.eval.train_evaluator import data_fingerprint
from trustmotion.train.dataset import plan_batch
from trustmotion.train.engine import FitConfig, fit

FORMAT = "trustmotion-content-1"
TRAIN_STREAM = 11  # plan_batch stream of the judge's training batches


@dataclass
class ContentConfig:
    labels: tuple[str, ...] = ()  # the contents, in logit order
    hidden: int = 128
    layers: int = 3
    kernel: int = 5
    dropout: float = 0.2
    max_frames: int = 196  # a longer motion is judged on its first max_frames frames

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ContentConfig:
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise TrustmotionError(f"content judge config: unknown keys {sorted(unknown)}")
        return cls(**{**d, "labels": tuple(d.get("labels", ()))})


@dataclass
class ContentTrainConfig(FitConfig):
    """The engine's options with the judge's defaults, and the judge's own."""

    steps: int = 3000
    lr: float = 1e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    ema_decay: float = 0.99
    val_every: int = 250
    ckpt_every: int = 250
    patience: int = 0
    batch_size: int = 64
    min_crop: float = 0.6  # a training crop keeps at least this fraction of its clip
    balance: float = 0.5  # class weight ∝ count^-balance (0: plain cross-entropy)
    seed: int = 0


class ContentJudge(nn.Module):
    """Motion features → content logits, with its own normalisation statistics (callers pass raw features)."""

    def __init__(self, cfg: ContentConfig, mean: np.ndarray | None = None, std: np.ndarray | None = None):
        super().__init__()
        if not cfg.labels:
            raise TrustmotionError("content judge: no content labels")
        self.cfg = cfg
        h, k = cfg.hidden, cfg.kernel
        self.blocks = nn.ModuleList(
            nn.Sequential(nn.Conv1d(N_FEATURES if i == 0 else h, h, k, 1 if i == 0 else 2, k // 2), nn.GELU(),
                          nn.Dropout(cfg.dropout))  # fmt: skip
            for i in range(cfg.layers)
        )
        self.head = nn.Linear(2 * h, len(cfg.labels))
        m = np.zeros(N_FEATURES, np.float32) if mean is None else mean
        s = np.ones(N_FEATURES, np.float32) if std is None else std
        self.register_buffer("mean", torch.as_tensor(np.asarray(m, np.float32)))
        self.register_buffer("std", torch.as_tensor(np.asarray(s, np.float32)))

    @property
    def labels(self) -> tuple[str, ...]:
        return self.cfg.labels

    def forward(self, x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """x: (B, T, 263) normalised and zero-padded; lengths: (B,) frames. Returns (B, contents) logits."""
        h, n = x.transpose(1, 2), lengths
        for i, block in enumerate(self.blocks):
            h = block(h)
            if i > 0:
                n = (n + 1) // 2  # a stride-2 convolution with padding k // 2 keeps ceil(n / 2) steps
            keep = (torch.arange(h.shape[-1], device=h.device)[None, :] < n[:, None]).to(h.dtype)
            h = h * keep[:, None, :]
        count = keep.sum(-1).clamp(min=1)[:, None]
        mean = h.sum(-1) / count
        peak = h.masked_fill(keep[:, None, :] == 0, float("-inf")).amax(-1)
        return self.head(torch.cat([mean, peak], dim=-1))

    def motion_batch(self, motions: Sequence[np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw (T_i, 263) clips → normalised zero-padded (B, T, 263) and lengths (first max_frames frames)."""
        clips = []
        for i, m in enumerate(motions):
            arr = np.asarray(m, dtype=np.float32)
            if arr.ndim != 2 or arr.shape[1] != N_FEATURES or len(arr) == 0:
                raise TrustmotionError(f"content judge: motion {i} must be (T, 263) with T > 0, got {arr.shape}")
            if not np.isfinite(arr).all():
                raise TrustmotionError(f"content judge: motion {i} contains NaN or inf")
            clips.append(arr[: self.cfg.max_frames])
        lengths = [len(c) for c in clips]
        out = torch.zeros(len(clips), max(lengths), N_FEATURES)
        for i, c in enumerate(clips):
            out[i, : len(c)] = (torch.from_numpy(c) - self.mean) / self.std
        return out, torch.tensor(lengths)

    @torch.no_grad()
    def probabilities(self, motions: Sequence[np.ndarray], batch_size: int = 128) -> np.ndarray:
        """(N, contents) softmax probabilities, in ``labels`` order."""
        was = self.training
        self.eval()
        out = [torch.softmax(self(*self.motion_batch(motions[i : i + batch_size])), -1).numpy()
               for i in range(0, len(motions), batch_size)]  # fmt: skip
        self.train(was)
        return np.concatenate(out) if out else np.zeros((0, len(self.labels)), np.float32)

    def predict(self, motions: Sequence[np.ndarray], k: int = 1) -> list[list[str]]:
        """The ``k`` most likely contents of each motion, most likely first."""
        order = np.argsort(-self.probabilities(motions), axis=1)[:, :k]
        return [[self.labels[j] for j in row] for row in order]


def _label_index(judge: ContentJudge, labels: Sequence[str]) -> np.ndarray:
    index = {c: i for i, c in enumerate(judge.labels)}
    unknown = sorted(set(labels) - set(index))
    if unknown:
        raise TrustmotionError(f"content judge knows no content {unknown[0]!r} (it knows {len(index)})",
                               param="labels")
    return np.array([index[c] for c in labels])


def content_accuracy(judge: ContentJudge, motions: Sequence[np.ndarray], labels: Sequence[str],
                     ks: Sequence[int] = (1, 3)) -> dict[str, float]:  # fmt: skip
    """``{"top1": ..., "top3": ...}``: the share of motions whose asked content is among the judge's top k."""
    if len(motions) != len(labels):
        raise TrustmotionError(f"content accuracy: {len(motions)} motions but {len(labels)} labels")
    if not motions:
        raise TrustmotionError("content accuracy: no motions")
    target = _label_index(judge, labels)
    ranked = np.argsort(-judge.probabilities(motions), axis=1)
    return {f"top{k}": float((ranked[:, :k] == target[:, None]).any(1).mean()) for k in ks}


def confusion_matrix(judge: ContentJudge, motions: Sequence[np.ndarray], labels: Sequence[str]) -> np.ndarray:
    """(contents, contents) counts: row = the asked content, column = the judged one, in ``judge.labels`` order."""
    target = _label_index(judge, labels)
    judged = judge.probabilities(motions).argmax(1)
    out = np.zeros((len(judge.labels),) * 2, np.int64)
    np.add.at(out, (target, judged), 1)
    return out


def corpus_contents(root: str | Path, samples: Sequence[Any]) -> list[str | None]:
    """Each sample's content label from the corpus' ``labels.json`` (None where it has none)."""
    from trustmotion.data.humanml3d import load_labels

    labels = load_labels(root)
    return [(labels.get(getattr(s, "clip_id", s.id)) or {}).get("content") for s in samples]


# ------------------------------------------------------------------------------------------------ training
def _crop(features: np.ndarray, rng: np.random.Generator, min_crop: float, max_frames: int) -> np.ndarray:
    n = len(features)
    top = min(n, max_frames)
    length = int(rng.integers(min(top, max(1, math.ceil(min_crop * n))), top + 1))
    start = int(rng.integers(0, n - length + 1))
    return features[start : start + length]


def train_content_judge(
    train: Sequence[Any], train_labels: Sequence[str], val: Sequence[Any], val_labels: Sequence[str],
    out: str | Path, cfg: ContentConfig | None = None, train_cfg: ContentTrainConfig | None = None,
    run_dir: str | Path | None = None, recipe: dict[str, Any] | None = None, resume: bool = True,
) -> dict[str, Any]:  # fmt: skip
    """Train on ``train`` (samples with raw ``.features``) and their content labels, keep the weights with the
    best val top-1, save them to ``out``; returns a summary. ``run_dir`` (default ``<out>.run``) holds the
    checkpoints and log; a killed run started again on the same data resumes (``resume=False`` starts over).
    Contents seen only in val are an error."""
    train_cfg = train_cfg or ContentTrainConfig()
    if len(train) != len(train_labels) or len(val) != len(val_labels):
        raise TrustmotionError("content judge training: each sample needs one content label")
    if len(train) < 2 or len(val) < 1:
        raise TrustmotionError(f"content judge training: {len(train)} train and {len(val)} val samples are too few")
    counts = Counter(train_labels)
    labels = tuple(sorted(counts))
    unseen = sorted(set(val_labels) - set(labels))
    if unseen:
        raise TrustmotionError(f"content judge training: val content {unseen[0]!r} has no train sample")
    cfg = ContentConfig(**{**asdict(cfg or ContentConfig()), "labels": labels})
    out = Path(out)
    run_dir = Path(run_dir) if run_dir is not None else out.with_suffix(".run")
    torch.manual_seed(train_cfg.seed)
    mean, std = evaluator_statistics([s.features for s in train], feat_bias=1.0)
    model = ContentJudge(cfg, mean, std)
    index = {c: i for i, c in enumerate(labels)}
    target = torch.tensor([index[c] for c in train_labels])
    weight = torch.tensor([counts[c] ** -train_cfg.balance for c in labels], dtype=torch.float32)
    weight = weight / (weight[target].mean())  # the average sample keeps weight 1

    def loss_fn(net: nn.Module, step: int) -> dict[str, torch.Tensor]:
        plan = plan_batch(train_cfg.seed, TRAIN_STREAM, step, len(train), train_cfg.batch_size)
        clips = [_crop(train[i].features, rng, train_cfg.min_crop, cfg.max_frames) for i, rng in plan]
        x, n = model.motion_batch(clips)
        y = target[[i for i, _ in plan]]
        logits = net(x, n)
        loss = nn.functional.cross_entropy(logits, y, weight=weight)
        return {"loss": loss, "train_top1": (logits.argmax(-1) == y).float().mean().item()}

    def validate(judge: nn.Module) -> dict[str, float]:
        acc = content_accuracy(judge, [s.features for s in val], val_labels)
        return {"val_top1": acc["top1"], "val_top3": acc["top3"]}

    config = {"model": asdict(cfg), "train": asdict(train_cfg), "train_samples": len(train), "val_samples": len(val),
              "data": data_fingerprint(train, train_labels, val, val_labels)}

    def same_run(ckpt: dict[str, Any]) -> None:
        if ckpt["state"].get("config") != json.loads(json.dumps(config)):
            raise TrustmotionError(f"{run_dir} holds checkpoints of another content judge run; choose another run "
                                   "folder or delete it", param="run_dir")

    result = fit(model, loss_fn, run_dir, train_cfg, config=config, validate=validate, check_checkpoint=same_run,
                 resume=resume, select=lambda v: (v["val_top1"], v["val_top3"]), desc="content judge",
                 show={"train_top1": "acc"})
    if result.best_state is None:
        raise TrustmotionError(f"{run_dir}: the run has no validated weights to keep")
    model.load_state_dict(result.best_state)
    summary = {"best_step": result.best["step"], "best": result.best["val"], "steps_run": result.step,
               "contents": len(labels), "train_samples": len(train), "val_samples": len(val),
               "parameters": parameter_count(model), "seconds": round(result.wall_s, 1), "run_dir": str(run_dir)}
    save_content_judge(model, out, recipe={"training": asdict(train_cfg), "result": summary, **(recipe or {})})
    return summary


# --------------------------------------------------------------------------------------------------- files
def save_content_judge(model: ContentJudge, path: str | Path, recipe: dict[str, Any] | None = None) -> Path:
    """``path``: safetensors weights and statistics, the config in its metadata; ``<path>.json``: the recipe."""
    from trustmotion.models.weights import atomic_save_tensors, atomic_write_text

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cfg = asdict(model.cfg)
    atomic_save_tensors(model.state_dict(), path, metadata={"format": FORMAT, "config": json.dumps(cfg)})
    path.chmod(0o644)  # a file to ship, readable by everyone (the temporary file was private)
    side = {"format": FORMAT, "weights": path.name, "config": cfg, "parameters": parameter_count(model),
            **(recipe or {})}
    atomic_write_text(path.with_suffix(".json"), json.dumps(side, indent=2, default=str) + "\n")
    path.with_suffix(".json").chmod(0o644)
    return path


def load_content_judge(path: str | Path) -> ContentJudge:
    """A judge in eval mode from a ``save_content_judge`` file; anything else is a one-line error."""
    from trustmotion.models.weights import read_safetensors

    path = Path(path)
    tensors, meta = read_safetensors(path, "content judge")
    if meta.get("format") != FORMAT or "config" not in meta:
        raise TrustmotionError(f"{path}: not a trustmotion content judge (no {FORMAT} metadata)")
    model = ContentJudge(ContentConfig.from_dict(json.loads(meta["config"])))
    missing, unexpected = model.load_state_dict(tensors, strict=False)
    if missing or unexpected:
        raise TrustmotionError(f"{path}: weights do not match the config (missing {missing[:3]}, "
                               f"unexpected {unexpected[:3]})")  # fmt: skip
    return model.eval()


__all__ = ["ContentConfig", "ContentJudge", "ContentTrainConfig", "confusion_matrix", "content_accuracy",
           "corpus_contents", "load_content_judge", "save_content_judge", "train_content_judge"]
