"""Training the reward model (ReAlign's Algorithm 1 with TMR's losses), resumable, with a JSONL log.

Each step draws a global batch with ``train.dataset.plan_batch`` (the batch depends on the step only, so a
resumed run repeats no data and skips none). Per item, from its own generator: a crop of at most
``max_frames`` frames, one caption, and, when step-aware, with probability ``noise_prob`` a step
t ~ Uniform{t_min … t_max} of the generator's cosine schedule and x_t = √ᾱ_t x + √(1 − ᾱ_t) ε (otherwise
t = 0 and the clean x). Without step awareness (the paper's "RM") there is no noise and no timestep token.

Run folder: ``config.json``, ``log.jsonl`` (one record per ``log_every`` steps plus validation records),
``checkpoints/`` (``train.checkpoint``: safetensors + JSON, atomic) and, whenever a sitting ends (finished
or ``time_budget_s`` spent), ``reward.safetensors``: the EMA weights in fp16 with the full config (model,
normalisation statistics, training recipe) and the step in its metadata.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from trustmotion.diffusion.schedule import Schedule, cosine_schedule, q_sample
from trustmotion.errors import TrustmotionError
from trustmotion.models.weights import export_model, latest_checkpoint
from trustmotion.reward.losses import LossWeights, duplicate_negatives, reward_losses
from trustmotion.reward.model import BUNDLE_NAME, RewardConfig, RewardModel, build_reward_model
from trustmotion.reward.retrieval import eval_pairs, retrieval_table
from trustmotion.runtime import autocast_bf16_note
from trustmotion.train.dataset import TRAIN_STREAM, TextBank, plan_batch
from trustmotion.train.engine import FitConfig, fit


@dataclass
class RewardTrainConfig(FitConfig):
    """The engine's options (``FitConfig``, with the reward model's defaults) and the reward trainer's own."""

    steps: int = 4000
    batch_size: int = 64
    warmup_steps: int = 100  # AdamW at lr 1e-4, as ReAlign
    noise_prob: float = 0.5  # ReAlign's paper (its code: 0.1)
    t_min: int = 0
    t_max: int = 999
    max_frames: int = 196
    filter_groups: bool = True  # also drop same-label negatives when the corpus has labels
    autocast_bf16: bool = False  # bf16 matmuls on CPU: about 1.6x faster per step here
    seed: int = 0
    val_every: int = 500
    val_samples: int = 256
    val_noise_levels: tuple[int, ...] = (0, 200, 500)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> RewardTrainConfig:
        unknown = sorted(set(values) - {f.name for f in fields(cls)})
        if unknown:
            raise TrustmotionError(f"reward training config: unknown key(s) {', '.join(unknown)}")
        out = cls(**values)
        out.val_noise_levels = tuple(int(t) for t in out.val_noise_levels)
        return out


class RewardPairs:
    """Normalised training motions with their captions (``.id``, ``.features`` un-normalised, ``.captions``)."""

    def __init__(self, samples: Sequence[Any], mean: np.ndarray, std: np.ndarray, text: TextBank,
                 groups: Sequence[Any] | None = None) -> None:  # fmt: skip
        mean, std = np.asarray(mean, np.float32), np.asarray(std, np.float32)
        self.text = text
        # key: what makes two items "the same" for negative filtering (the sample, or its label group)
        self.items = [(s.id if groups is None or groups[k] is None else ("group", groups[k]),
                       ((np.asarray(s.features, np.float32) - mean) / std).astype(np.float32),
                       [c.split("#", 1)[0].strip() for c in s.captions])
                      for k, s in enumerate(samples) if len(s.captions) and len(s.features)]  # fmt: skip
        if not self.items:
            raise TrustmotionError("reward training: no samples with a caption")

    def __len__(self) -> int:
        return len(self.items)


def make_batch(pairs: RewardPairs, plan: list[tuple[int, np.random.Generator]], schedule: Schedule,
               cfg: RewardTrainConfig, step_aware: bool) -> dict[str, Any]:  # fmt: skip
    """Collated batch: x0, x_t, mask, t, text tokens/mask/pooled, keys (ids or groups), captions."""
    crops, caps, ids, steps, noises = [], [], [], [], []
    for index, rng in plan:
        sid, feats, captions = pairs.items[index]
        n = min(len(feats), cfg.max_frames)
        start = int(rng.integers(0, len(feats) - n + 1))
        crops.append(feats[start : start + n])
        caps.append(captions[int(rng.integers(0, len(captions)))])
        ids.append(sid)
        noisy = step_aware and rng.random() < cfg.noise_prob
        steps.append(int(rng.integers(cfg.t_min, cfg.t_max + 1)) if noisy else -1)
        noises.append(rng.standard_normal((n, feats.shape[1]), dtype=np.float32) if noisy else None)
    lengths = torch.tensor([len(c) for c in crops])
    x0 = torch.zeros(len(crops), int(lengths.max()), crops[0].shape[1])
    noise = torch.zeros_like(x0)
    for k, c in enumerate(crops):
        x0[k, : len(c)] = torch.from_numpy(c)
        if noises[k] is not None:
            noise[k, : len(c)] = torch.from_numpy(noises[k])
    mask = torch.arange(x0.shape[1])[None, :] < lengths[:, None]
    t = torch.tensor(steps)
    noisy = t >= 0
    x_t = torch.where(noisy[:, None, None], q_sample(schedule, x0, t.clamp(min=0), noise), x0)
    x_t = x_t * mask.unsqueeze(-1)
    pairs.text.ensure(caps)
    encs = [pairs.text.get(c) for c in caps]
    n_tok = max(e[1].shape[0] for e in encs)
    tokens = torch.zeros(len(caps), n_tok, encs[0][1].shape[1])
    token_mask = torch.zeros(len(caps), n_tok, dtype=torch.bool)
    for k, e in enumerate(encs):
        tokens[k, : e[1].shape[0]], token_mask[k, : e[1].shape[0]] = e[1], True
    return {"x0": x0, "x_t": x_t, "mask": mask, "t": t.clamp(min=0), "tokens": tokens, "token_mask": token_mask,
            "pooled": torch.stack([e[0] for e in encs]), "keys": ids, "captions": caps}


def forward_batch(model: RewardModel, batch: dict[str, Any], sample: bool = True) -> dict[str, Any]:
    """Both encoders, sampled (or mean) latents and both reconstructions (one decoder pass of 2B)."""
    td = model.encode_text(batch["tokens"], batch["token_mask"])
    md = model.encode_motion(batch["x_t"], batch["mask"], batch["t"] if model.cfg.step_aware else None)
    tz, mz = (td.sample(), md.sample()) if sample else (td.mu, md.mu)
    recons = model.decode(torch.cat([tz, mz]), torch.cat([batch["mask"], batch["mask"]]))
    b = tz.shape[0]
    return {"text_dist": td, "motion_dist": md, "text_z": tz, "motion_z": mz,
            "text_recons": recons[:b], "motion_recons": recons[b:]}


def batch_losses(model: RewardModel, batch: dict[str, Any], weights: LossWeights,
                 bf16: bool = False) -> dict[str, Tensor]:  # fmt: skip
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16 and model.device.type == "cpu"):
        out = forward_batch(model, batch, sample=model.training)
    exclude = duplicate_negatives(batch["pooled"], weights.filter_threshold, batch["keys"])
    return reward_losses(out, batch["x0"], batch["mask"], exclude, weights)


def validate(model: RewardModel, samples: Sequence[Any], mean: np.ndarray, std: np.ndarray,
             cfg: RewardTrainConfig, encode: Callable) -> dict[str, float]:  # fmt: skip
    """Batch-of-32 t2m/m2t R@1 and R@3 on (at most ``val_samples``) validation pairs at the val noise levels."""
    pairs = eval_pairs(samples, mean, std, max_frames=cfg.max_frames, seed=cfg.seed, limit=cfg.val_samples)
    table = retrieval_table(model, pairs, cfg.val_noise_levels, seed=cfg.seed, encode=encode)
    out = {}
    for t, row in table["levels"].items():
        m = row.get("batch32", row["whole"])
        for key in ("t2m_R@1", "t2m_R@3", "m2t_R@1", "m2t_R@3"):
            out[f"val_t{t}_{key}"] = m[key]
    return out


def train_reward(config: dict[str, Any], train_samples: Sequence[Any], run_dir: str | Path, *,
                 mean: np.ndarray, std: np.ndarray, encode: Callable[[list[str]], Any],
                 val_samples: Sequence[Any] | None = None, groups: Sequence[Any] | None = None,
                 resume: bool = True,
                 on_step: Callable[[int, dict[str, float]], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Train (or resume) the reward model of ``config`` (sections model, train, losses); returns a summary.

    ``encode(texts)`` returns an object with ``pooled``, ``tokens`` and ``mask`` (the MiniLM encoder's
    ``encode``; tests pass a stand-in). ``mean``/``std`` normalise the features and go into the bundle.
    ``groups`` (aligned with ``train_samples``) are label keys for negative filtering (``filter_groups``).
    """
    std = np.where(np.asarray(std, np.float32) < 1e-8, 1.0, np.asarray(std, np.float32))
    mean = np.asarray(mean, np.float32)
    cfg = RewardTrainConfig.from_dict(dict(config.get("train", {})))
    if not RewardConfig.from_dict(dict(config.get("model", {}))).step_aware:
        cfg.noise_prob = 0.0  # the "RM" ablation sees clean motion only (recorded so in the config)
    weights = LossWeights.from_dict(dict(config.get("losses", {})))
    model_section = asdict(RewardConfig.from_dict(dict(config.get("model", {}))))  # every field, defaults filled
    full_config = {"model": model_section, "train": asdict(cfg), "losses": asdict(weights),
                   "normalisation": {"mean": mean.tolist(), "std": std.tolist()},
                   "data": config.get("data", {})}  # fmt: skip
    torch.manual_seed(cfg.seed)
    model = build_reward_model(full_config)
    step_aware = model.cfg.step_aware
    if cfg.max_frames > model.cfg.max_frames:
        raise TrustmotionError(f"train.max_frames {cfg.max_frames} exceeds model.max_frames {model.cfg.max_frames}")
    if not 0 <= cfg.t_min <= cfg.t_max < model.cfg.num_train_steps:
        raise TrustmotionError(f"train.t_min/t_max must satisfy 0 <= t_min <= t_max < {model.cfg.num_train_steps}")
    schedule = cosine_schedule(model.cfg.num_train_steps)
    pairs = RewardPairs(train_samples, mean, std, TextBank(encode), groups if cfg.filter_groups else None)
    run_dir = Path(run_dir)
    note = autocast_bf16_note(model.device, "a config with autocast_bf16: false trains in fp32, faster here") \
        if cfg.autocast_bf16 else None  # fmt: skip
    if note is not None:
        print(note, file=sys.stderr)

    def loss_fn(net: nn.Module, step: int) -> dict[str, Tensor | float]:
        plan = plan_batch(cfg.seed, TRAIN_STREAM, step, len(pairs), cfg.batch_size)
        batch = make_batch(pairs, plan, schedule, cfg, step_aware)
        return {**batch_losses(net, batch, weights, cfg.autocast_bf16),
                "noisy_frac": float((batch["t"] > 0).float().mean())}

    def same_model(ckpt: dict[str, Any]) -> None:
        if ckpt["state"]["config"].get("model") != model_section:
            raise TrustmotionError(f"{run_dir}: checkpoint was trained with another model config; use a new run folder",
                                   param="out")

    validate_ema = None if not val_samples else (
        lambda ema_model: validate(ema_model, val_samples, mean, std, cfg, encode))
    result = fit(model, loss_fn, run_dir, cfg, config=full_config, validate=validate_ema,
                 run_config={k: v for k, v in full_config.items() if k != "normalisation"},
                 resume=resume, check_checkpoint=same_model, on_step=on_step, desc="train reward",
                 show={"contrastive": "nce"})
    step, parts, last_val = result.step, result.terms, result.val
    # the bundle is (re)written whenever a sitting ends cleanly, finished or out of time (its metadata has the step)
    final = latest_checkpoint(run_dir)
    bundle = export_model(final, run_dir / BUNDLE_NAME, use_ema=True, dtype=torch.float16) if final else None
    return {"run_dir": str(run_dir), "step": step, "steps": cfg.steps, "finished": step >= cfg.steps,
            "losses": parts, "val": last_val,
            "wall_s": result.wall_s, "bundle": str(bundle) if bundle else None,
            "parameters": model.parameter_count(), "model": model, "ema": result.ema}
