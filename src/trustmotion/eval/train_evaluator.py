"""Contrastive training of the evaluator on a corpus's train split, validated by R-precision on val.

Loss (default ``infonce``): symmetric InfoNCE on cosine similarity with temperature 0.1 (TMR's), the
embeddings lying on a sphere of radius 10/√2 so that the protocol's Euclidean distances are a monotone
function of that similarity. Why not the HumanML3D evaluator's margin loss (pull matched pairs to d² = 0,
push the others beyond max(0, 10 − d)²; kept as ``loss: margin``): on the same model and synthetic data it
learned far slower (val R@3 about 0.4 vs 1.0 after 20 epochs on the 32-class synthetic set of
``trustmotion.eval.synthetic``), and CPU time is the binding budget here.

In both losses every in-batch pair is a candidate negative, and pairs that are not true negatives are
masked out (same sample, same caption, or the same ``group``, e.g. the same content and style in a corpus
whose captions paraphrase a few labels), as TMR filters near-duplicate captions. No motion autoencoder is
pre-trained: both encoders train end to end.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch import nn

from trustmotion.errors import TrustmotionError
from trustmotion.eval.evaluator import (
    Evaluator,
    EvaluatorConfig,
    evaluator_statistics,
    parameter_count,
    save_evaluator,
)
from trustmotion.eval.sampling import SampleLike, crop_window, sample_tokens
from trustmotion.metrics import mm_dist, r_precision
from trustmotion.train.engine import FitConfig, fit


@dataclass
class TrainConfig:
    epochs: int = 40
    batch_size: int = 32
    lr: float = 5e-4
    weight_decay: float = 0.0
    loss: str = "infonce"  # or "margin" (the HumanML3D evaluator's)
    temperature: float = 0.1  # InfoNCE
    margin: float = 10.0  # margin loss
    grad_clip: float = 1.0
    seed: int = 0
    threads: int = 1
    patience: int = 8  # stop after this many epochs without a better val R@3 (0: never stop early)

    def __post_init__(self) -> None:
        for name, low in (("epochs", 1), ("batch_size", 2), ("threads", 1), ("patience", 0)):
            if int(getattr(self, name)) < low:
                raise TrustmotionError(f"{name} must be at least {low}, got {getattr(self, name)}", param=name)
        if not self.lr > 0:
            raise TrustmotionError(f"lr must be positive, got {self.lr}", param="lr")

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise TrustmotionError(f"training config: unknown keys {sorted(unknown)}")
        return cls(**d)


def margin_loss(text: torch.Tensor, motion: torch.Tensor, negative_mask: torch.Tensor,
                margin: float) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """(positive term, negative term): mean d² of matched pairs, mean max(0, margin − d)² of negatives."""
    d = torch.cdist(text, motion)
    pos = torch.diagonal(d).pow(2).mean()
    neg_terms = torch.clamp(margin - d, min=0).pow(2) * negative_mask
    neg = neg_terms.sum() / negative_mask.sum().clamp(min=1)
    return pos, neg


def infonce_loss(text: torch.Tensor, motion: torch.Tensor, negative_mask: torch.Tensor,
                 temperature: float) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """(text→motion, motion→text) cross-entropies on cosine logits; masked pairs leave the softmax."""
    logits = nn.functional.normalize(text, dim=-1) @ nn.functional.normalize(motion, dim=-1).T
    keep = (negative_mask + torch.eye(len(logits))) > 0
    logits = (logits / temperature).masked_fill(~keep, float("-inf"))
    target = torch.arange(len(logits))
    return nn.functional.cross_entropy(logits, target), nn.functional.cross_entropy(logits.T, target)


def contrastive_loss(text: torch.Tensor, motion: torch.Tensor, mask: torch.Tensor,
                     cfg: TrainConfig) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """The configured loss as two terms whose sum is minimised."""
    if cfg.loss == "infonce":
        return infonce_loss(text, motion, mask, cfg.temperature)
    if cfg.loss == "margin":
        return margin_loss(text, motion, mask, cfg.margin)
    raise TrustmotionError(f"training config: loss must be 'infonce' or 'margin', got {cfg.loss!r}")


def negative_mask(ids: Sequence[str], captions: Sequence[str], groups: Sequence | None) -> torch.Tensor:
    """1 where (text i, motion j) is a true negative pair."""
    n = len(ids)
    keys = [c.strip().lower().rstrip(".") for c in captions]
    mask = torch.ones(n, n)
    for i in range(n):
        for j in range(n):
            if i == j or ids[i] == ids[j] or keys[i] == keys[j] or (
                groups is not None and groups[i] is not None and groups[i] == groups[j]
            ):
                mask[i, j] = 0.0
    return mask


class _Pairs:
    """Training view of a split: per-sample token lists (computed once) and random crops."""

    def __init__(self, samples: Sequence[SampleLike], groups: Sequence | None = None):
        self.samples = list(samples)
        self.tokens = [[sample_tokens(s, i) for i in range(len(s.captions))] for s in self.samples]
        self.groups = list(groups) if groups is not None else None
        for s in self.samples:
            if not s.captions:
                raise TrustmotionError(f"sample {s.id} has no caption")

    def draw(self, idx: Sequence[int], rng: np.random.Generator):
        motions, tokens, ids, caps = [], [], [], []
        for i in idx:
            s = self.samples[i]
            c = int(rng.integers(len(s.captions)))
            start, length = crop_window(len(s.features), rng)
            motions.append(s.features[start : start + length])
            tokens.append(self.tokens[i][c])
            ids.append(s.id)
            caps.append(s.captions[c].split("#", 1)[0])
        groups = [self.groups[i] for i in idx] if self.groups is not None else None
        return motions, tokens, ids, caps, groups


def validate(model: Evaluator, pairs: _Pairs, seed: int) -> dict[str, float]:
    """R-precision (pools of 32, or one pool of all if fewer) and MM-Dist on fixed crops and captions."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(pairs.samples))
    motions, tokens, _, _, groups = pairs.draw(order, rng)
    t, m = model.embed_texts(tokens), model.embed_motions(motions)
    pool = min(32, len(t))
    r = r_precision(t, m, pool=pool)
    out = {"val_top1": float(r[0]), "val_top2": float(r[1]), "val_top3": float(r[2]),
           "val_mm_dist": mm_dist(t, m), "val_pool": pool}  # fmt: skip
    if groups is not None:
        rg = r_precision(t, m, pool=pool, groups=groups)
        out.update(val_group_top1=float(rg[0]), val_group_top3=float(rg[2]))
    return out


def data_fingerprint(*parts: Sequence | None) -> str:
    """A short hash of samples (ids, lengths, a few feature values) and groups, so that a run folder is resumed
    only by a run on the same data."""
    import hashlib

    h = hashlib.sha256()
    for part in parts:
        for item in part or ():
            if hasattr(item, "features"):
                f = np.asarray(item.features)
                h.update(f"{item.id}:{f.shape}:{float(f[0, 0]):.6g}:{float(f[-1, -1]):.6g};".encode())
            else:
                h.update(f"{item!r};".encode())
        h.update(b"|")
    return h.hexdigest()[:16]


def train_evaluator(
    train: Sequence[SampleLike],
    val: Sequence[SampleLike],
    out: str | Path,
    model_cfg: EvaluatorConfig | None = None,
    train_cfg: TrainConfig | None = None,
    train_groups: Sequence | None = None,
    val_groups: Sequence | None = None,
    run_dir: str | Path | None = None,
    recipe: dict | None = None,
    progress: bool = True,
    resume: bool = True,
) -> dict:
    """Train through the engine (``train.engine.fit``: one epoch of steps per validation, the best val R@3
    kept, early stop after ``patience`` epochs without a better one), save the best weights to ``out``; returns
    a summary. ``run_dir`` (default ``<out without .safetensors>.run``) holds the checkpoints and ``log.jsonl``;
    a killed run started again with the same arguments and data resumes from its last epoch (``resume=False``
    starts over)."""
    model_cfg = model_cfg or EvaluatorConfig()
    train_cfg = train_cfg or TrainConfig()
    if train_cfg.loss not in ("infonce", "margin"):
        raise TrustmotionError(f"training config: loss must be 'infonce' or 'margin', got {train_cfg.loss!r}")
    if len(train) < 2:
        raise TrustmotionError(f"train split has {len(train)} samples; the evaluator needs at least 2")
    if len(val) < 2:
        raise TrustmotionError(f"validation split has {len(val)} samples; need at least 2")
    out = Path(out)
    run_dir = Path(run_dir) if run_dir is not None else out.with_suffix(".run")
    torch.set_num_threads(train_cfg.threads)
    torch.manual_seed(train_cfg.seed)
    rng = np.random.default_rng(train_cfg.seed)

    mean, std = evaluator_statistics([s.features for s in train], model_cfg.feat_bias)
    model = Evaluator(model_cfg, mean, std)
    train_pairs, val_pairs = _Pairs(train, train_groups), _Pairs(val, val_groups)
    bs = min(train_cfg.batch_size, len(train))
    per_epoch = len(train) // bs  # drop the last partial batch: negatives need a full batch
    # draws come from one running generator, in the order of the steps; its state (and the epoch's order and
    # loss sums) travel in the checkpoints, so a resumed run draws what an uninterrupted one would
    epoch = {"number": 0, "order": [], "sums": [0.0, 0.0, 0.0]}

    def loss_fn(net: nn.Module, step: int) -> dict[str, torch.Tensor]:
        b = step % per_epoch
        if b == 0:
            epoch.update(number=step // per_epoch + 1, order=rng.permutation(len(train)).tolist(), sums=[0.0] * 3)
        motions, tokens, ids, caps, groups = train_pairs.draw(epoch["order"][b * bs : (b + 1) * bs], rng)
        x, n = net.motion_batch(motions)
        text = net.text_encoder(*net.text_batch(tokens))
        motion = net.motion_encoder(x, n)
        term_a, term_b = contrastive_loss(text, motion, negative_mask(ids, caps, groups), train_cfg)
        loss = term_a + term_b
        epoch["sums"] = [t + v.item() for t, v in zip(epoch["sums"], (loss, term_a, term_b), strict=True)]
        return {"loss": loss, "term_a": term_a, "term_b": term_b}

    def validate_epoch(module: nn.Module) -> dict[str, float]:
        a, b, c = (v / per_epoch for v in epoch["sums"])
        metrics = validate(module, val_pairs, train_cfg.seed + 1)  # val_top3 first: the progress bar shows it
        return {"val_top3": metrics.pop("val_top3"), "epoch": epoch["number"], "epoch_loss": a,
                "epoch_term_a": b, "epoch_term_b": c, **metrics}  # fmt: skip

    def get_state() -> dict:
        return {"rng": rng.bit_generator.state, **epoch}

    def set_state(state: dict) -> None:
        rng.bit_generator.state = state["rng"]
        epoch.update(number=int(state["number"]), order=list(state["order"]), sums=list(state["sums"]))

    config = {"model": asdict(model_cfg), "train": asdict(train_cfg), "train_samples": len(train),
              "val_samples": len(val), "data": data_fingerprint(train, train_groups, val, val_groups)}  # fmt: skip

    def same_run(ckpt: dict) -> None:
        if ckpt["state"].get("config") != json.loads(json.dumps(config)):
            raise TrustmotionError(f"{run_dir} holds checkpoints of another evaluator run (other settings or "
                                   "data); choose another run folder or delete it", param="run_dir")

    fit_cfg = FitConfig(steps=train_cfg.epochs * per_epoch, lr=train_cfg.lr, weight_decay=train_cfg.weight_decay,
                        grad_clip=train_cfg.grad_clip, ema_decay=0.0, log_every=per_epoch, val_every=per_epoch,
                        ckpt_every=per_epoch, patience=train_cfg.patience, progress=progress)  # fmt: skip
    result = fit(model, loss_fn, run_dir, fit_cfg, config=config, validate=validate_epoch, check_checkpoint=same_run,
                 resume=resume, select=lambda v: (v["val_top3"], v["val_top1"]), get_state=get_state,
                 set_state=set_state, desc="evaluator", show={"term_a": "a"})  # fmt: skip
    if result.best_state is None:
        raise TrustmotionError(f"{run_dir}: the run has no validated weights to keep")
    model.load_state_dict(result.best_state)
    best_row = result.best["val"]
    summary = {"best_epoch": best_row["epoch"], "best": best_row, "epochs_run": result.step // per_epoch,
               "stopped_early": result.stopped_early, "train_samples": len(train), "val_samples": len(val),
               "parameters": parameter_count(model), "seconds": round(result.wall_s, 1),
               "run_dir": str(run_dir)}  # fmt: skip
    side = {"training": asdict(train_cfg), "result": summary, **(recipe or {})}
    save_evaluator(model, out, recipe=side)
    return summary
