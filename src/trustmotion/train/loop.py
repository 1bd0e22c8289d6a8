"""The training loop: AdamW with linear warm-up, gradient clipping, EMA, validation, checkpoints, DDP.

Runs in one process, or in several under ``torchrun`` (``WORLD_SIZE``/``RANK`` set; gloo on CPU, NCCL on
GPU): each process takes a slice of the same global batch (``dataset.plan_batch``) and DDP averages the
gradients, so N processes follow the single-process loss curve. Only rank 0 writes the log and checkpoints.
``train`` resumes from the run folder's latest checkpoint; a killed run loses at most ``ckpt_every`` steps.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import Tensor, nn

from trustmotion.diffusion.schedule import Schedule, cosine_schedule, masked_l2, q_sample
from trustmotion.errors import TrustmotionError
from trustmotion.models.build import build_model, normalise_config
from trustmotion.runtime import autocast_bf16_note
from trustmotion.train.checkpoint import latest_checkpoint, load_checkpoint, restore, save_checkpoint
from trustmotion.train.dataset import TRAIN_STREAM, VAL_STREAM, MotionWindows, plan_batch
from trustmotion.train.ema import EMA


@dataclass
class TrainConfig:
    steps: int = 1000
    batch_size: int = 64  # global, over all processes
    lr: float = 1e-4
    weight_decay: float = 0.0
    warmup_steps: int = 0
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    cond_drop: float = 0.1
    seed: int = 0
    log_every: int = 10
    val_every: int = 250
    val_batches: int = 4
    ckpt_every: int = 250
    keep_checkpoints: int = 2
    time_budget_s: float | None = None  # stop (with a checkpoint) after this long: one "sitting"
    autocast_bf16: bool = False
    device: str = "auto"  # auto: cuda:LOCAL_RANK when a GPU is present, else cpu
    progress: bool = True

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise TrustmotionError(f"unknown training option(s): {', '.join(unknown)}")
        return cls(**values)


def lr_at(cfg: TrainConfig, step: int) -> float:
    """Linear warm-up to ``lr`` over ``warmup_steps``, then constant (as MDM); depends on the step only."""
    if cfg.warmup_steps <= 0:
        return cfg.lr
    return cfg.lr * min(1.0, (step + 1) / cfg.warmup_steps)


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
) -> dict[str, Any]:
    """A collated batch plus the step index, noise and condition dropout drawn from each item's generator."""
    items = [dataset.item(i, rng) for i, rng in plan]
    batch = dataset.collate(items)
    x0 = batch["x0"]
    steps = torch.tensor([int(rng.integers(0, schedule.num_steps)) for _, rng in plan])
    drop = torch.tensor([bool(rng.random() < cond_drop) for _, rng in plan])
    noise = torch.from_numpy(np.stack([rng.standard_normal(tuple(x0.shape[1:]), dtype=np.float32)
                                       for _, rng in plan]))
    batch["t"], batch["noise"] = steps, noise
    batch["cond"] = {**batch["cond"], "uncond": drop}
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
    return torch.device(name)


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


def _trim_log(log_path: Path, step: int) -> None:
    """Drop log records past a resumed checkpoint's step: those steps are re-run."""
    if not log_path.is_file():
        return
    keep = [ln for ln in log_path.read_text().splitlines() if ln.strip() and json.loads(ln).get("step", 0) <= step]
    log_path.write_text("".join(ln + "\n" for ln in keep))


def train(
    config: dict[str, Any],
    train_set: MotionWindows,
    run_dir: str | Path,
    *,
    val_set: MotionWindows | None = None,
    cfg: TrainConfig | None = None,
    resume: bool = True,
    on_step: Callable[[int, float], None] | None = None,
) -> dict[str, Any]:
    """Train the model of ``config`` (see models.build) on ``train_set``; returns a summary dict.

    ``cfg`` defaults to the config's ``train`` section. ``on_step(step, loss)`` runs after every step
    (tests use it to simulate a crash).
    """
    config = normalise_config(config)
    cfg = cfg or TrainConfig.from_dict(config["train"])
    run_dir = Path(run_dir)
    rank, world = _dist_info()
    device = pick_device(cfg.device)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    is_main = rank == 0
    if is_main:
        run_dir.mkdir(parents=True, exist_ok=True)
    full_config = {**config, "train": asdict(cfg)}

    torch.manual_seed(cfg.seed)  # same initial weights on every rank (DDP broadcasts them too)
    model = build_model(config).to(device)
    schedule = cosine_schedule(int(config["diffusion"]["num_steps"]))
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    ema = EMA(model, cfg.ema_decay)
    start = 0
    log_path = run_dir / "log.jsonl"
    ckpt_path = latest_checkpoint(run_dir) if resume else None
    if ckpt_path is not None:
        start = restore(load_checkpoint(ckpt_path), model, ema, optimizer)
        if is_main:
            _trim_log(log_path, start)
    elif is_main:
        log_path.write_text("")
    if is_main:
        (run_dir / "config.json").write_text(json.dumps(full_config, indent=1))
    if world > 1:  # dropout streams differ per rank; one process resumes the saved RNG state exactly
        torch.manual_seed(cfg.seed + 1000003 * start + rank)
    net: nn.Module = model
    if world > 1:
        net = nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    model.train()
    note = autocast_bf16_note(device, "--set autocast_bf16=false trains in fp32, faster here") \
        if cfg.autocast_bf16 and is_main else None  # fmt: skip
    if note is not None:
        print(note, file=sys.stderr)
    bar = None
    if is_main and cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=start, desc=f"train {config['model']['arch']}", unit="step",
                   dynamic_ncols=True)
    t0, last_val, loss_value, step = time.time(), None, float("nan"), start
    autocast = torch.autocast(device.type, dtype=torch.bfloat16) if cfg.autocast_bf16 else None
    try:
        for step in range(start, cfg.steps):
            for group in optimizer.param_groups:
                group["lr"] = lr_at(cfg, step)
            plan = plan_batch(cfg.seed, TRAIN_STREAM, step, len(train_set), cfg.batch_size, rank, world)
            batch = diffusion_batch(train_set, plan, schedule, cfg.cond_drop, device)
            if autocast is not None:
                with autocast:
                    loss = batch_loss(net, schedule, batch)
            else:
                loss = batch_loss(net, schedule, batch)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = float(torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip))
            optimizer.step()
            ema.update(model)
            loss_value = _all_mean(loss.detach(), world)
            done = step + 1
            record: dict[str, Any] = {}
            if done % cfg.log_every == 0 or done == cfg.steps:
                record = {"step": done, "loss": loss_value, "lr": lr_at(cfg, step), "grad_norm": grad_norm,
                          "elapsed_s": round(time.time() - t0, 3)}
            if val_set is not None and (done % cfg.val_every == 0 or done == cfg.steps):
                last_val = validate(ema.module, val_set, schedule, cfg, rank, world)
                record = {**record, "step": done, "val_loss": last_val}
            if record and is_main:
                with open(log_path, "a") as fh:
                    fh.write(json.dumps(record) + "\n")
            out_of_time = cfg.time_budget_s is not None and time.time() - t0 >= cfg.time_budget_s
            if done % cfg.ckpt_every == 0 or done == cfg.steps or out_of_time:
                if is_main:
                    save_checkpoint(run_dir, done, model, ema, optimizer, full_config,
                                    extra={"loss": loss_value, "val_loss": last_val}, keep=cfg.keep_checkpoints)
                if world > 1:
                    dist.barrier()
            if bar is not None:
                bar.update(1)
                shown = {"loss": f"{loss_value:.4f}"}
                if last_val is not None:
                    shown["val"] = f"{last_val:.4f}"
                bar.set_postfix(**shown)
            if on_step is not None:
                on_step(done, loss_value)
            step = done
            if out_of_time:
                break
    finally:
        if bar is not None:
            bar.close()
    return {"run_dir": str(run_dir), "step": step, "loss": loss_value, "val_loss": last_val,
            "wall_s": time.time() - t0, "world_size": world, "model": model, "ema": ema.module}


def build_corpus_datasets(
    config: dict[str, Any], data_root: str | Path, encode: Callable[[list[str]], Any] | None = None
) -> tuple[MotionWindows, MotionWindows | None]:
    """Train/val windows of a HumanML3D-layout corpus for the config's architecture."""
    from trustmotion.data.humanml3d import load_split, load_statistics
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
    train_set = MotionWindows(load_split(data_root, "train"), mean, std, **kw)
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
            raise TrustmotionError(f"--set expects KEY=VALUE, got {item!r}")
        out[key] = yaml.safe_load(value)
    return out


def train_from_corpus(
    config_name: str, data_root: str | Path, run_dir: str | Path, *, overrides: Sequence[str] = (),
    threads: int | None = None, fresh: bool = False,
) -> dict[str, Any]:
    """Train a model config on a HumanML3D-layout corpus (resuming ``run_dir`` unless ``fresh``)."""
    from trustmotion.models.build import load_config

    if threads:
        torch.set_num_threads(threads)
    config = load_config(config_name)
    cfg = TrainConfig.from_dict({**config["train"], **parse_overrides(overrides)})
    train_set, val_set = build_corpus_datasets(config, data_root)
    summary = train(config, train_set, run_dir, val_set=val_set, cfg=cfg, resume=not fresh)
    return {k: v for k, v in summary.items() if k not in ("model", "ema")}
