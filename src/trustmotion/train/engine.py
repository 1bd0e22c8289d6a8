"""The one training engine: ``fit(model, loss_fn, run_dir, cfg)`` runs the steps every trainer here shares.

A trainer brings a model (or just the parameters to train, e.g. an adapter's), a ``loss_fn(net, step)`` that
draws its own batch for ``step`` and returns named loss terms (``"loss"`` is the total that is minimised; every
term is logged), and optionally a ``validate(ema_model)`` callback. The engine owns the rest: AdamW with a
linear warm-up, gradient clipping, an EMA of the weights, JSONL logs, a progress bar, atomic safetensors
checkpoints every ``ckpt_every`` steps (and at the end, or when a sitting's ``time_budget_s`` runs out), and an
exact resume from the run folder's latest checkpoint after a kill (only the steps since it are lost and
re-run). Under ``torchrun`` the caller wraps the model for DDP (``wrap``) and the engine keeps the file writing
to rank 0 (``is_main``) with a barrier after each checkpoint.

With ``select`` (a score of a validation's metrics, higher is better) the engine keeps the best validated
weights in the run folder (``best_step_XXXXXXXX.safetensors``, ``best.json``) and stops early after
``cfg.patience`` scheduled validations (every ``val_every`` steps and the last; not a sitting's extra one)
without a better score; the best score and the early stop are part of each checkpoint, so a
resumed run selects as an uninterrupted one does.

The batches must be a function of the step (``train.dataset.plan_batch``), so a resumed run draws the same
batches as an uninterrupted one; a trainer whose draws come from a running random generator instead hands
its state to ``get_state``/``set_state``, stored in each checkpoint.
"""

from __future__ import annotations

import copy
import json
import math
import numbers
import shutil
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from trustmotion.errors import TrustmotionError
from trustmotion.models.weights import atomic_save_tensors, atomic_write_text, latest_checkpoint, load_checkpoint
from trustmotion.train.checkpoint import restore, save_checkpoint
from trustmotion.train.ema import EMA

LossFn = Callable[[nn.Module, int], dict[str, Tensor | float]]


@dataclass
class FitConfig:
    """The engine's own options; each trainer's config extends it with its own."""

    steps: int = 1000
    lr: float = 1e-4
    weight_decay: float = 0.0
    warmup_steps: int = 0
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    log_every: int = 10
    val_every: int = 250
    ckpt_every: int = 250
    keep_checkpoints: int = 2
    time_budget_s: float | None = None  # stop (with a checkpoint) after this long: one "sitting"
    patience: int = 0  # with fit(select=...): stop after this many validations without a better score (0: never)
    progress: bool = True

    def check(self) -> None:
        """A one-line error naming the option for a value of the wrong type or out of range (an option file's
        or ``--set``'s value is any YAML scalar)."""
        for name in ("steps", "log_every", "val_every", "ckpt_every", "keep_checkpoints"):
            check_integer(self, name, 1)
        check_integer(self, "warmup_steps", 0)
        check_integer(self, "patience", 0)
        check_number(self, "lr", lambda v: v >= 0, "must be a finite number of at least 0")
        check_number(self, "weight_decay", lambda v: v >= 0, "must be a finite number of at least 0")
        check_number(self, "grad_clip", lambda v: v > 0, "must be a positive finite number")
        check_number(self, "ema_decay", lambda v: 0 <= v < 1, "must be a number in [0, 1)")
        if self.time_budget_s is not None:
            check_number(self, "time_budget_s", lambda v: v > 0, "must be a positive number of seconds (or null)")
        check_flag(self, "progress")


def option_error(name: str, value: Any, why: str, kind: str = "training option") -> TrustmotionError:
    """The error of a bad option (``kind``: whose option it is): the CLI adds that ``--set`` sets it."""
    return TrustmotionError(f"{kind} {name} {why}, got {value!r}", param="set")


def check_integer(cfg: Any, name: str, low: int, kind: str = "training option", why: str | None = None) -> None:
    value = getattr(cfg, name)
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < low:
        raise option_error(name, value, why or f"must be an integer of at least {low}", kind)


def check_number(cfg: Any, name: str, ok: Callable[[float], bool], why: str, kind: str = "training option") -> None:
    """A finite real number (not a bool) for which ``ok`` holds."""
    value = getattr(cfg, name)
    if not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(value) or not ok(value):
        raise option_error(name, value, why, kind)


def check_flag(cfg: Any, name: str, kind: str = "training option") -> None:
    if not isinstance(getattr(cfg, name), bool):
        raise option_error(name, getattr(cfg, name), "must be true or false", kind)


def lr_at(cfg: Any, step: int) -> float:
    """Linear warm-up to ``lr`` over ``warmup_steps``, then constant (as MDM); depends on the step only."""
    if cfg.warmup_steps <= 0:
        return cfg.lr
    return cfg.lr * min(1.0, (step + 1) / cfg.warmup_steps)


def trim_log(log_path: Path, step: int) -> None:
    """Drop log records past a resumed checkpoint's step: those steps are re-run."""
    if not log_path.is_file():
        return
    keep = [ln for ln in log_path.read_text().splitlines() if ln.strip() and json.loads(ln).get("step", 0) <= step]
    log_path.write_text("".join(ln + "\n" for ln in keep))


def start_from(model: nn.Module, path: str | Path, *, config: dict[str, Any] | None = None,
               use_ema: bool = True) -> dict[str, Any]:
    """Load the weights of a model file (an exported file or bundle, a checkpoint folder or a run folder's latest
    checkpoint; EMA weights by default) into ``model``, to fine-tune it. ``config``: the model config the file must
    have been trained with. Tensors of the file that are not the model's (a bundle's statistics) are left out;
    a missing or differently shaped weight is an error. Returns what the run should record about its start."""
    from trustmotion.errors import TrustmotionError
    from trustmotion.models.weights import read_weights

    saved_config, weights, meta = read_weights(path, use_ema=use_ema, what="model to start from")
    saved = dict(saved_config.get("model", saved_config))
    # the one option a fine-tuning run may add: DiP's sentence slot, its projection started at zero
    added = config is not None and bool(config.get("sentence_token")) and not saved.get("sentence_token")
    if config is not None and ({**saved, "sentence_token": True} if added else saved) != \
            ({**config, "sentence_token": True} if added else config):  # fmt: skip
        raise TrustmotionError(f"{path} holds a model with another config than the one to train; fine-tuning "
                               "starts from the same model config (or adds DiP's sentence slot)", param="init")
    own = model.state_dict()
    new = {k for k in own if added and k.startswith("sentence.") and k not in weights}
    weights = {**weights, **{k: torch.zeros_like(own[k]) for k in new}}
    missing = sorted(set(own) - set(weights))
    shapes = sorted(k for k in own if k in weights and tuple(weights[k].shape) != tuple(own[k].shape))
    if missing or shapes:
        bad = (missing or shapes)[0]
        raise TrustmotionError(f"{path} does not fit the model: {'no' if missing else 'another shape of'} weight "
                               f"{bad!r} ({len(missing)} missing, {len(shapes)} of other shape)", param="init")
    model.load_state_dict({k: weights[k].to(own[k].dtype) for k in own})
    kind = meta.get("weights") or ("ema" if use_ema else "raw")  # an exported file says which it holds
    out = {"path": str(path), "step": int(meta.get("step", 0) or 0), "weights": kind}
    return {**out, "added": sorted(new)} if new else out


def frozen_copy(model: nn.Module) -> nn.Module:
    """A copy of ``model`` that never trains: eval mode, no gradients (a reference or a teacher)."""
    return copy.deepcopy(model).eval().requires_grad_(False)


@dataclass
class FitResult:
    step: int  # the last step done
    terms: dict[str, float]  # the last step's loss terms
    val: dict[str, float]  # the last validation's metrics
    wall_s: float
    model: nn.Module
    ema: nn.Module
    best: dict[str, Any] | None = None  # with select: {"step", "score", "val"} of the best validation
    best_state: dict[str, Tensor] | None = None  # with select: the validated module's weights at that step
    stopped_early: bool = False


class _Best:
    """The best scheduled validation so far (``select``'s score, higher is better) and the validations since
    it. A new best's weights are held until the next checkpoint, then written as ``best_step_XXXXXXXX.safetensors``
    just before it; the checkpoint's record names that file, so a kill between the two leaves only an orphan
    that the resumed run ignores (and a checkpoint never names weights of steps it does not hold)."""

    def __init__(self, run_dir: Path, select: Callable[[dict[str, float]], Sequence[float] | float]):
        self.run_dir, self.select = run_dir, select
        self.record: dict[str, Any] | None = None
        self.since, self.stopped = 0, False
        self.pending: dict[str, Tensor] | None = None

    @staticmethod
    def _score(value: Sequence[float] | float) -> tuple[float, ...]:
        return tuple(float(v) for v in value) if isinstance(value, Sequence) else (float(value),)

    def path(self, step: int) -> Path:
        return self.run_dir / f"best_step_{step:08d}.safetensors"

    def update(self, step: int, val: dict[str, float], module: nn.Module) -> None:
        score = self._score(self.select(val))
        if self.record is None or score > tuple(self.record["score"]):
            self.record, self.since = {"step": step, "score": list(score), "val": val}, 0
            self.pending = {k: v.detach().clone() for k, v in module.state_dict().items()}
        else:
            self.since += 1

    def flush(self) -> None:
        """Write a held best (before the checkpoint that records it), and drop best files no record names."""
        if self.pending is not None and self.record is not None:
            atomic_save_tensors(self.pending, self.path(self.record["step"]))
            atomic_write_text(self.run_dir / "best.json", json.dumps(self.record, indent=1))
            self.pending = None
        keep = None if self.record is None else self.path(self.record["step"]).name
        for old in self.run_dir.glob("best_step_*.safetensors"):
            if old.name != keep:
                old.unlink(missing_ok=True)

    def state(self) -> dict[str, Any]:
        return {"record": self.record, "since": self.since, "stopped": self.stopped}

    def load(self, state: dict[str, Any] | None) -> None:
        if state:
            self.record, self.since, self.stopped = state["record"], int(state["since"]), bool(state["stopped"])

    def weights(self) -> dict[str, Tensor] | None:
        from safetensors.torch import load_file

        if self.pending is not None:
            return self.pending
        if self.record is None:
            return None
        path = self.path(self.record["step"])
        if not path.is_file():
            raise TrustmotionError(f"{path}: the best weights the run's checkpoint names are missing")
        return load_file(path)


def fit(
    model: nn.Module,
    loss_fn: LossFn,
    run_dir: str | Path,
    cfg: FitConfig,
    *,
    config: dict[str, Any],
    params: Iterable[nn.Parameter] | None = None,
    validate: Callable[[nn.Module], dict[str, float]] | None = None,
    validate_on_timeout: bool = True,
    run_config: dict[str, Any] | None = None,
    resume: bool = True,
    check_checkpoint: Callable[[dict[str, Any]], None] | None = None,
    on_resume: Callable[[int], None] | None = None,
    wrap: Callable[[nn.Module], nn.Module] | None = None,
    reduce: Callable[[Tensor], float] = float,
    is_main: bool = True,
    barrier: Callable[[], None] | None = None,
    on_step: Callable[[int, dict[str, float]], None] | None = None,
    select: Callable[[dict[str, float]], Sequence[float] | float] | None = None,
    get_state: Callable[[], dict[str, Any]] | None = None,
    set_state: Callable[[dict[str, Any]], None] | None = None,
    desc: str = "train",
    show: dict[str, str] | None = None,
) -> FitResult:
    """Train ``model`` for ``cfg.steps`` steps of ``loss_fn`` (see the module doc); returns the last state.

    ``config`` is stored in every checkpoint; ``run_config`` (default ``config``) is written to the run's
    ``config.json`` once the checkpoint to resume from (if any) was accepted. ``params`` (default: all of the
    model's) are the ones optimised. ``validate_on_timeout``: also validate when a sitting's time runs out.
    ``check_checkpoint(ckpt)`` may refuse a checkpoint to resume from (another model's, say) by raising;
    ``on_resume(start)`` runs once the start step is known (reseeding per rank, say). ``wrap`` builds the
    network the loss runs through (DDP), ``reduce`` turns a loss term into the float all ranks log.
    ``on_step(step, terms)`` runs after every step (tests use it to simulate a crash); ``show`` maps terms to
    progress-bar labels beside the loss. ``select(val)`` scores a validation (a number or a tuple compared in
    order, higher is better) for the best weights and ``cfg.patience``; ``get_state()``/``set_state(state)``
    carry a trainer's own JSON-able state (a running random generator) through the checkpoints.
    """
    run_dir = Path(run_dir)
    for name in ("steps", "log_every", "val_every", "ckpt_every", "keep_checkpoints"):
        if int(getattr(cfg, name)) < 1:
            raise TrustmotionError(f"{name} must be at least 1, got {getattr(cfg, name)}", param=name)
    if cfg.patience and select is None:
        raise TrustmotionError("patience needs a best-checkpoint selection, which this trainer does not do",
                               param="patience")
    if is_main:
        run_dir.mkdir(parents=True, exist_ok=True)
    optimizer = torch.optim.AdamW(model.parameters() if params is None else params, lr=cfg.lr,
                                  weight_decay=cfg.weight_decay)
    ema = EMA(model, cfg.ema_decay)
    log_path = run_dir / "log.jsonl"
    best = _Best(run_dir, select) if select is not None else None
    start = 0
    ckpt_path = latest_checkpoint(run_dir) if resume else None
    if ckpt_path is not None:
        ckpt = load_checkpoint(ckpt_path)
        if check_checkpoint is not None:
            check_checkpoint(ckpt)
        start = restore(ckpt, model, ema, optimizer)
        saved = ckpt["state"].get("extra", {})
        if best is not None:
            best.load(saved.get("best"))
        if set_state is not None and "trainer_state" in saved:
            set_state(saved["trainer_state"])
        if is_main:
            trim_log(log_path, start)
    elif is_main:
        log_path.write_text("")
        if not resume:  # starting over: no older checkpoint or best weights may be taken for this run's
            shutil.rmtree(run_dir / "checkpoints", ignore_errors=True)
            for old in run_dir.glob("best_step_*.safetensors"):
                old.unlink()
    if is_main:
        (run_dir / "config.json").write_text(json.dumps(config if run_config is None else run_config, indent=1))
    if on_resume is not None:
        on_resume(start)
    net = model if wrap is None else wrap(model)
    trainable = [p for group in optimizer.param_groups for p in group["params"]]
    model.train()
    bar = None
    if is_main and cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=start, desc=desc, unit="step", dynamic_ncols=True)
    t0, step = time.time(), start
    terms: dict[str, float] = {}
    val: dict[str, float] = {}
    try:
        for step in range(start, cfg.steps if best is None or not best.stopped else start):
            for group in optimizer.param_groups:
                group["lr"] = lr_at(cfg, step)
            out = loss_fn(net, step)
            optimizer.zero_grad(set_to_none=True)
            out["loss"].backward()
            grad_norm = float(torch.nn.utils.clip_grad_norm_(trainable, cfg.grad_clip))
            optimizer.step()
            ema.update(model)
            losses = {k: reduce(v.detach()) for k, v in out.items() if isinstance(v, Tensor)}
            extra = {k: float(v) for k, v in out.items() if not isinstance(v, Tensor)}
            terms = {**losses, **extra}
            done = step + 1
            record: dict[str, Any] = {}
            if done % cfg.log_every == 0 or done == cfg.steps:
                record = {"step": done, **losses, "lr": lr_at(cfg, step), "grad_norm": grad_norm, **extra,
                          "elapsed_s": round(time.time() - t0, 3)}
            out_of_time = cfg.time_budget_s is not None and time.time() - t0 >= cfg.time_budget_s
            if validate is not None and (done % cfg.val_every == 0 or done == cfg.steps
                                         or (out_of_time and validate_on_timeout)):
                val = validate(ema.module)
                record = {**record, "step": done, **val}
                scheduled = done % cfg.val_every == 0 or done == cfg.steps  # not a sitting's last validation
                if best is not None and scheduled:
                    best.update(done, val, ema.module)
                    best.stopped = bool(cfg.patience) and best.since >= cfg.patience
                    out_of_time = out_of_time or best.stopped  # checkpoint now, then stop
            if record and is_main:
                with open(log_path, "a") as fh:
                    fh.write(json.dumps(record) + "\n")
            if done % cfg.ckpt_every == 0 or done == cfg.steps or out_of_time:
                if is_main:
                    extra = {"loss": terms["loss"], **val}
                    if best is not None:
                        best.flush()
                        extra["best"] = best.state()
                    if get_state is not None:
                        extra["trainer_state"] = get_state()
                    save_checkpoint(run_dir, done, model, ema, optimizer, config, extra=extra,
                                    keep=cfg.keep_checkpoints)
                if barrier is not None:
                    barrier()
            if bar is not None:
                bar.update(1)
                shown = {"loss": f"{terms['loss']:.4f}"}
                shown.update({label: f"{terms[k]:.3f}" for k, label in (show or {}).items() if k in terms})
                shown.update({k: f"{v:.4f}" for k, v in list(val.items())[:1]})
                bar.set_postfix(**shown)
            if on_step is not None:
                on_step(done, terms)
            step = done
            if out_of_time:
                break
    finally:
        if bar is not None:
            bar.close()
    if best is None:
        return FitResult(step, terms, val, time.time() - t0, model, ema.module)
    if barrier is not None:
        barrier()
    return FitResult(step, terms, val, time.time() - t0, model, ema.module, best.record, best.weights(),
                     best.stopped)


__all__ = ["FitConfig", "FitResult", "check_flag", "check_integer", "check_number", "fit", "frozen_copy", "lr_at",
           "option_error", "start_from", "trim_log"]
