"""Generator training: the diffusion loss of a denoiser on a corpus, through the training engine
(``train.engine.fit``: AdamW with linear warm-up, gradient clipping, EMA, validation, checkpoints, resume).

Runs in one process, or in several under ``torchrun`` (``WORLD_SIZE``/``RANK`` set; gloo on CPU, NCCL on
GPU): each process takes a slice of the same global batch (``dataset.plan_batch``) and DDP averages the
gradients, so N processes follow the single-process loss curve. Only rank 0 writes the log and checkpoints.
``train`` resumes from the run folder's latest checkpoint; a killed run loses at most ``ckpt_every`` steps.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import Tensor, nn

from trustmotion.diffusion.schedule import Schedule, cosine_schedule, masked_l2, q_sample, respace
from trustmotion.errors import TrustmotionError
from trustmotion.models.build import build_model, normalise_config
from trustmotion.models.weights import latest_checkpoint
from trustmotion.runtime import autocast_bf16_note
from trustmotion.train.dataset import TRAIN_STREAM, VAL_STREAM, MotionWindows, plan_batch
from trustmotion.train.engine import (
    FitConfig,
    check_flag,
    check_integer,
    check_number,
    fit,
    option_error,
    start_from,
)


@dataclass
class TrainConfig(FitConfig):
    """The engine's options (``FitConfig``) and the generator trainer's own."""

    batch_size: int = 64  # global, over all processes
    cond_drop: float = 0.1
    seed: int = 0
    val_batches: int = 4
    autocast_bf16: bool = False
    # sampling weight of a training item: count(its content) ** -content_balance (0: uniform, as before)
    content_balance: float = 0.0
    # train on this many evenly spaced steps of the diffusion schedule, the ones a sampler with as many steps
    # visits (DiP trains at its 10 sampling steps); 0 trains on every step of the schedule
    train_timesteps: int = 0
    # how often a training item hides its word tokens and reads the sentence slot alone (a DiP with
    # sentence_token), so the slot carries the caption's meaning by itself; 0 draws nothing, as before
    word_drop: float = 0.0
    device: str = "auto"  # auto: cuda:LOCAL_RANK when a GPU is present, else cpu

    def check(self) -> None:
        """The engine's checks (``FitConfig.check``) and the generator trainer's: a one-line error naming the
        option, before anything is read or written. Bounds that need the model (``train_timesteps`` at most
        the schedule's steps, ``word_drop`` only with the sentence slot) are checked where it is built."""
        super().check()
        check_integer(self, "batch_size", 1)
        check_integer(self, "seed", 0)  # numpy's seed sequences take no negative entropy
        check_integer(self, "val_batches", 1)
        check_integer(self, "train_timesteps", 0)
        for name in ("cond_drop", "content_balance", "word_drop"):
            check_number(self, name, lambda v: 0 <= v <= 1, "must be in [0, 1]")
        check_flag(self, "autocast_bf16")
        check_device(self.device)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise TrustmotionError(f"unknown training option(s): {', '.join(unknown)}")
        return cls(**values)


def _to(value: Any, device: torch.device) -> Any:
    if isinstance(value, Tensor):
        return value.to(device, non_blocking=True)
    if isinstance(value, dict):
        return {k: _to(v, device) for k, v in value.items()}
    return value


def diffusion_batch(
    dataset: MotionWindows,
    plan: list[tuple[int, np.random.Generator]],
    schedule: Schedule,
    cond_drop: float,
    device: torch.device | None = None,
    word_drop: float = 0.0,
) -> dict[str, Any]:
    """A collated batch plus the step index, noise, condition dropout and word dropout drawn from each item's
    generator."""
    items = [dataset.item(i, rng) for i, rng in plan]
    batch = dataset.collate(items)
    x0 = batch["x0"]
    steps = torch.tensor([int(rng.integers(0, schedule.num_steps)) for _, rng in plan])
    drop = torch.tensor([bool(rng.random() < cond_drop) for _, rng in plan])
    noise = torch.from_numpy(np.stack([rng.standard_normal(tuple(x0.shape[1:]), dtype=np.float32)
                                       for _, rng in plan]))
    batch["t"], batch["noise"] = steps, noise
    batch["cond"] = {**batch["cond"], "uncond": drop}
    if word_drop > 0:  # drawn last, so runs without it keep their streams
        batch["cond"]["words_off"] = torch.tensor([bool(rng.random() < word_drop) for _, rng in plan])
    return batch if device is None or device.type == "cpu" else _to(batch, device)


def batch_loss(model: nn.Module, schedule: Schedule, batch: dict[str, Any], per_sample: bool = False) -> Tensor:
    """Masked x0 loss of one batch (the per-sample losses with ``per_sample``)."""
    x_t = q_sample(schedule, batch["x0"], batch["t"], batch["noise"])
    pred = model(x_t, schedule.timesteps.to(x_t.device)[batch["t"]], batch["cond"]).float()
    if not per_sample:
        return masked_l2(pred, batch["x0"], batch["mask"])
    return torch.stack([
        masked_l2(pred[k : k + 1], batch["x0"][k : k + 1], None if batch["mask"] is None else batch["mask"][k : k + 1])
        for k in range(pred.shape[0])
    ])


def pick_device(name: str) -> torch.device:
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        return torch.device("cpu")
    device = torch.device(name)
    if device.type == "cuda" and device.index is None:  # torch.cuda.set_device needs an index
        return torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
    return device


def check_device(name: Any) -> None:
    """``device`` names one this machine has: auto, cpu, cuda, cuda:N or mps."""
    if name == "auto":
        return
    try:
        device = torch.device(name) if isinstance(name, str) else None
    except (RuntimeError, ValueError):
        device = None
    if device is None or device.type not in ("cpu", "cuda", "mps"):
        raise option_error("device", name, "must be auto, cpu, cuda, cuda:N or mps")
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if not count:
            raise option_error("device", name, "names a CUDA GPU but this machine has none (auto or cpu train here)")
        if (device.index or 0) >= count:
            raise option_error("device", name, f"names a CUDA GPU this machine lacks (it has {count}: cuda:0 to "
                                               f"cuda:{count - 1})")
    if device.type == "mps" and not torch.backends.mps.is_available():
        raise option_error("device", name, "names Apple's MPS, which this machine lacks (auto or cpu train here)")


def _dist_info() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    return rank, world


def _all_mean(value: Tensor, world: int) -> float:
    if world > 1:
        value = value.detach().clone()
        dist.all_reduce(value)
        value /= world
    return float(value)


@torch.no_grad()
def validate(
    model: nn.Module, dataset: MotionWindows, schedule: Schedule, cfg: TrainConfig, rank: int, world: int
) -> float:
    """Mean per-sample loss over ``val_batches`` fixed batches (same items, steps and noise every time)."""
    was_training = model.training
    model.eval()
    device = next(model.parameters()).device
    total = torch.zeros(2, device=device)
    for vb in range(cfg.val_batches):
        plan = plan_batch(cfg.seed, VAL_STREAM, vb, len(dataset), cfg.batch_size, rank, world)
        batch = diffusion_batch(dataset, plan, schedule, cond_drop=0.0, device=device)
        losses = batch_loss(model, schedule, batch, per_sample=True)
        total += torch.stack([losses.sum(), torch.tensor(float(len(losses)), device=device)])
    if world > 1:
        dist.all_reduce(total)
    model.train(was_training)
    return float(total[0] / total[1])


def check_word_drop(model: nn.Module, cfg: TrainConfig) -> None:
    """Only a DiP with the sentence slot can read a caption without its words (that ``word_drop`` is a rate,
    ``TrainConfig.check`` says)."""
    if cfg.word_drop and getattr(model, "sentence", None) is None:
        raise TrustmotionError("word_drop needs a DiP with the sentence slot (model config sentence_token: true)",
                               param="word_drop")


def training_schedule(config: dict[str, Any], cfg: TrainConfig) -> Schedule:
    """The schedule a denoiser of ``config`` trains on: all its steps, or the ``train_timesteps`` a sampler of as
    many steps visits."""
    schedule = cosine_schedule(int(config["diffusion"]["num_steps"]))
    if not cfg.train_timesteps:
        return schedule
    if not 0 < cfg.train_timesteps <= schedule.num_steps:
        raise TrustmotionError(f"train_timesteps must be in [1, {schedule.num_steps}] (or 0: every step), got "
                               f"{cfg.train_timesteps}", param="train_timesteps")
    return respace(schedule, cfg.train_timesteps)


def training_autocast(cfg: TrainConfig, device: torch.device, note: bool = True) -> torch.autocast | None:
    """The bf16 autocast the training forwards run under (``autocast_bf16``), or None; with ``note``, a line on
    stderr where the device has no native bf16 (slower there)."""
    if not cfg.autocast_bf16:
        return None
    message = autocast_bf16_note(device, "--set autocast_bf16=false trains in fp32, faster here") if note else None
    if message is not None:
        print(message, file=sys.stderr)
    return torch.autocast(device.type, dtype=torch.bfloat16)


def train(
    config: dict[str, Any],
    train_set: MotionWindows,
    run_dir: str | Path,
    *,
    val_set: MotionWindows | None = None,
    cfg: TrainConfig | None = None,
    resume: bool = True,
    on_step: Callable[[int, float], None] | None = None,
    init: str | Path | None = None,
) -> dict[str, Any]:
    """Train the model of ``config`` (see models.build) on ``train_set``; returns a summary dict.

    ``cfg`` defaults to the config's ``train`` section. ``on_step(step, loss)`` runs after every step
    (tests use it to simulate a crash). ``init``: a model file or run to fine-tune (same model config); its
    weights are the start of a fresh run (a resumed run continues from its own checkpoint).
    """
    config = normalise_config(config)
    cfg = cfg or TrainConfig.from_dict(config["train"])
    cfg.check()
    run_dir = Path(run_dir)
    rank, world = _dist_info()
    device = pick_device(cfg.device)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    is_main = rank == 0
    full_config = {**config, "train": asdict(cfg)}

    torch.manual_seed(cfg.seed)  # same initial weights on every rank (DDP broadcasts them too)
    model = build_model(config).to(device)
    check_word_drop(model, cfg)
    resumed = latest_checkpoint(run_dir) if resume else None
    if resumed is not None:  # the run's own checkpoint wins: its start is the one it recorded
        recorded_config = json.loads((resumed / "state.json").read_text())["config"]
        recorded = recorded_config.get("init")
        was, now = recorded_config.get("captions"), config.get("captions")
        if (was or {}).get("sha256") != (now or {}).get("sha256") or (was or {}).get("prob") != (now or {}).get("prob"):
            raise TrustmotionError(
                f"{run_dir} was trained with {'extra captions ' + was['extra'] if was else 'no extra captions'}; "
                f"resume it with {'the same bank (SHA-256 ' + was['sha256'][:12] + ')' if was else 'none'}, "
                f"not {'extra captions ' + now['extra'] if now else 'none'}, or use a new run folder",
                param="extra_captions")
        recorded_train = recorded_config.get("train", {})
        for option, default in (("content_balance", 0.0), ("train_timesteps", 0), ("word_drop", 0.0)):
            was_value, value = type(default)(recorded_train.get(option, default)), getattr(cfg, option)
            if was_value != value:  # another value would change the batch stream or the steps trained on mid-run
                raise TrustmotionError(f"{run_dir} was trained with {option}={was_value:g}; resume it with the "
                                       f"same, not {value:g}, or use a new run folder", param=option)
        if init is not None and (recorded is None or recorded["path"] != str(init)):
            raise TrustmotionError(f"{run_dir} is a run started from {recorded['path'] if recorded else 'scratch'}; "
                                   "resume it without a different start, or use a new run folder", param="init")
        if recorded is not None:
            full_config["init"] = recorded
    elif init is not None:
        full_config["init"] = start_from(model, init, config=config["model"])
    schedule = training_schedule(config, cfg)
    autocast = training_autocast(cfg, device, note=is_main)

    weights = train_set.balanced_weights(cfg.content_balance)

    def loss_fn(net: nn.Module, step: int) -> dict[str, Tensor]:
        plan = plan_batch(cfg.seed, TRAIN_STREAM, step, len(train_set), cfg.batch_size, rank, world, weights)
        batch = diffusion_batch(train_set, plan, schedule, cfg.cond_drop, device, word_drop=cfg.word_drop)
        if autocast is None:
            return {"loss": batch_loss(net, schedule, batch)}
        with autocast:
            return {"loss": batch_loss(net, schedule, batch)}

    def reseed(start: int) -> None:
        if world > 1:  # dropout streams differ per rank; one process resumes the saved RNG state exactly
            torch.manual_seed(cfg.seed + 1000003 * start + rank)

    def ddp(m: nn.Module) -> nn.Module:
        if world == 1:
            return m
        return nn.parallel.DistributedDataParallel(m, device_ids=[device.index] if device.type == "cuda" else None)

    validate_ema = None if val_set is None else (
        lambda ema_model: {"val_loss": validate(ema_model, val_set, schedule, cfg, rank, world)})
    result = fit(model, loss_fn, run_dir, cfg, config=full_config, validate=validate_ema, validate_on_timeout=False,
                 resume=resume, on_resume=reseed, wrap=ddp, reduce=lambda v: _all_mean(v, world), is_main=is_main,
                 barrier=dist.barrier if world > 1 else None,
                 on_step=None if on_step is None else (lambda done, terms: on_step(done, terms["loss"])),
                 desc=f"train {config['model']['arch']}")
    return {"run_dir": str(run_dir), "step": result.step, "loss": result.terms.get("loss", float("nan")),
            "val_loss": result.val.get("val_loss"), "wall_s": result.wall_s, "world_size": world,
            "model": result.model, "ema": result.ema}


def build_corpus_datasets(
    config: dict[str, Any], data_root: str | Path, encode: Callable[[list[str]], Any] | None = None
) -> tuple[MotionWindows, MotionWindows | None]:
    """Train/val windows of a HumanML3D-layout corpus for the config's architecture.

    The config's ``captions`` section (``extra``: an extra-captions bank file, ``prob``: how often a training
    item draws from it) adds captions by content label (the corpus' labels.json) to the train windows only, so
    validation stays on the corpus' own captions."""
    from trustmotion.data.humanml3d import load_labels, load_split, load_statistics
    from trustmotion.train.dataset import TextBank

    if encode is None:
        from trustmotion.text.encoder import load_text_encoder

        encode = load_text_encoder().encode
    model = normalise_config(config)["model"]
    mean, std = load_statistics(data_root)
    bank = TextBank(encode)
    kw: dict[str, Any] = {"mode": model["arch"], "text": bank}
    if model["arch"] == "mdm":
        kw["max_frames"] = int(model.get("max_frames", 196))
    else:
        kw["prefix_len"], kw["chunk_len"] = int(model.get("prefix_len", 20)), int(model.get("chunk_len", 40))
    train_samples = load_split(data_root, "train")
    if not train_samples:
        from trustmotion.data.humanml3d import MAX_FRAMES_EXCLUSIVE, MIN_FRAMES, split_ids

        listed = len(split_ids(data_root, "train"))
        raise TrustmotionError(f"{data_root}: the train split is empty (train.txt lists no clip)" if not listed else
                               f"{data_root}: none of the {listed} clips of train.txt has motion features, a "
                               f"caption (texts/ID.txt) and {MIN_FRAMES}-{MAX_FRAMES_EXCLUSIVE - 1} frames")
    labels = load_labels(data_root)  # empty for a plain HumanML3D folder: no content labels
    contents = [(labels.get(getattr(s, "clip_id", s.id)) or {}).get("content") for s in train_samples]
    extra_kw: dict[str, Any] = {"contents": contents}
    captions = config.get("captions") or {}
    if captions.get("extra"):
        from trustmotion.data.extra_captions import read_extra_captions

        bank = read_extra_captions(captions["extra"])
        if not any(c in bank for c in contents):
            raise TrustmotionError(f"extra captions {captions['extra']}: no content of {data_root} is in the bank")
        extra_kw |= {"extra": [bank.get(c, []) if c else [] for c in contents],
                     "extra_prob": float(captions.get("prob", 0.5))}
    train_set = MotionWindows(train_samples, mean, std, **kw, **extra_kw)
    try:
        val_set: MotionWindows | None = MotionWindows(load_split(data_root, "val"), mean, std, **kw)
    except (TrustmotionError, FileNotFoundError):
        val_set = None
    return train_set, val_set


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["steps=2000", "autocast_bf16=true"]`` -> {"steps": 2000, "autocast_bf16": True} (YAML scalars)."""
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise TrustmotionError(f"a training override must be KEY=VALUE, got {item!r}", param="set")
        out[key] = yaml.safe_load(value)
    return out


def check_statistics(init: str | Path, data_root: str | Path) -> None:
    """A generator bundle carries the statistics its features were normalised with; fine-tuning it on a corpus
    with other statistics would feed it features on another scale."""
    from trustmotion.data.humanml3d import load_statistics
    from trustmotion.models.weights import read_weights

    _, weights, _ = read_weights(init, what="model to start from")
    if "stats.mean" not in weights:
        return  # a run or checkpoint keeps no statistics: that it came from this corpus is the caller's word
    mean, std = load_statistics(data_root)
    if not same_statistics(weights, mean, std):
        raise TrustmotionError(f"{init} was trained on a corpus with other statistics (Mean/Std) than {data_root}",
                               param="init")


def same_statistics(weights: dict[str, Tensor], mean: np.ndarray, std: np.ndarray) -> bool:
    """Whether a bundle's weights carry the statistics ``mean``/``std`` (True where they carry none: a run or
    checkpoint keeps no statistics)."""
    if "stats.mean" not in weights:
        return True
    own = weights["stats.mean"].numpy(), weights["stats.std"].numpy()
    return all(np.shape(given) == saved.shape and np.allclose(saved, given, atol=1e-4)
               for saved, given in zip(own, (mean, std), strict=True))


def train_from_corpus(
    config_name: str, data_root: str | Path, run_dir: str | Path, *, overrides: Sequence[str] = (),
    threads: int | None = None, fresh: bool = False, init: str | Path | None = None,
    extra_captions: str | Path | None = None, extra_caption_prob: float = 0.5,
) -> dict[str, Any]:
    """Train a model config on a HumanML3D-layout corpus (resuming ``run_dir`` unless ``fresh``), from scratch
    or from ``init`` (a generator bundle or run of the same model config, normalised by this corpus' statistics).
    ``extra_captions``: an extra-captions bank (``data.extra_captions``) drawn from with ``extra_caption_prob``;
    recorded in the run's config with the bank's SHA-256."""
    from trustmotion.models.build import load_config

    if threads:
        torch.set_num_threads(threads)
    config = load_config(config_name)
    if extra_captions is not None:
        import hashlib

        try:
            digest = hashlib.sha256(Path(extra_captions).read_bytes()).hexdigest()
        except OSError as exc:
            raise TrustmotionError(f"cannot read extra captions {extra_captions}: {exc.strerror or exc}",
                                   param="extra_captions") from exc
        config["captions"] = {"extra": str(extra_captions), "sha256": digest, "prob": float(extra_caption_prob)}
    cfg = TrainConfig.from_dict({**config["train"], **parse_overrides(overrides)})
    cfg.check()
    if init is not None and (fresh or latest_checkpoint(run_dir) is None):  # a resumed run keeps its own start
        check_statistics(init, data_root)
    train_set, val_set = build_corpus_datasets(config, data_root)
    summary = train(config, train_set, run_dir, val_set=val_set, cfg=cfg, resume=not fresh, init=init)
    return {k: v for k, v in summary.items() if k not in ("model", "ema")}


if __name__ == "__main__":  # the recipes recorded in the bundles name this entry point
    raise SystemExit("python -m trustmotion.train.loop moved: run python -m trustmotion.cli.train with the same "
                     "arguments (or trustmotion train generator)")
