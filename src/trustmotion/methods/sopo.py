"""SoPo (paper 002, §4.2-4.4): semi-online preference optimisation of a diffusion generator.

A DPO fine-tune of a generator (the policy π_θ, started from a bundle or run) against a frozen copy of its
start (the reference), through the one training engine (``train.engine.fit``: AdamW, EMA, checkpoints, exact
resume, time budget). Each step draws its batch as generator training does (``train.loop.diffusion_batch``:
items, crops, captions, one timestep t and one noise ε per item) and makes one pair per item:

- preferred x^w: the dataset motion of the caption (offline);
- unpreferred x^l: the lowest-scoring of K motions the *current* policy samples for the caption (Eq. 10),
  drawn afresh every step (online) with ``online_steps`` sampler steps, ``online_guidance`` (default: the
  generator's own) and ``online_precision``. The sampling seed is a function of the step, so a resumed run
  draws the samples an uninterrupted one draws.

Preference score r(x, c) = cos(z_x, z_c)/2 + 0.5 in [0, 1] (``reward.model.similarity_to_score``) of the
step-aware reward model (default: the bundled one) at t = 0: the scale τ = 0.45 is set on. Reweighting
(Eq. 14), with z the reward model's motion embeddings at t = 0:

    S(x^w)   = min_k cos(z_{x^w}, z_{x^k})      over the K online samples
    β_w(x^w) = β (C − S(x^w)),  C = 2, β = 1    (C ≥ 1 keeps β_w ≥ 0; ``reweight: false``: β_w = β)

Loss (Eq. 17, in Diffusion-DPO's form; our denoisers predict x0). x^w and x^l are noised with the same t and
the same ε; L(θ, x_t) is the policy's masked x0 error (``train.loop.batch_loss(per_sample=True)``), L(ref, x_t)
the reference's at the same x_t, and L(θ, ref, x_t) = L(θ, x_t) − L(ref, x_t). Per item,

    if r(x^l, c) < τ:  −log σ(−T ω_t (β_w L(θ, ref, x_t^w) − β L(θ, ref, x_t^l)))
    otherwise:         −log σ(−T ω_t β_w L(θ, ref, x_t^w))

and the batch's loss is their mean. The weight on these x0 errors is one constant, ``dpo_scale`` = T ω (default
T, the number of steps of the training schedule; to be tuned on val). As ε̂ − ε = √SNR_t (x0 − x̂0) at x_t, with
SNR_t = ᾱ_t / (1 − ᾱ_t), a constant weight on the x0 error is a weight ∝ 1/SNR_t on the ε error: noisier steps
weigh more than under the constant ε-error weight of Diffusion-DPO's released code (the paper leaves ω_t
unspecified in its main text). At the start the policy is the reference, so every item's loss is log 2.

DiP: a pair is one chunk with its prefix, as DiP generates. x^w is a training window (prefix + chunk) as DiP's
training draws it; the K online samples continue that same dataset prefix under the same caption, so x^l
shares it, and the loss is on the chunk, as DiP's training loss is. The reward model scores
[prefix ; chunk], a chunk with its context as ReAlign's guide shows it.

Ablations (``pairs``): ``offline``, offline-only DPO: x^l is the dataset motion of another caption (noised with
x^w's t and ε under x^w's caption, and for DiP its chunk after x^w's prefix; MDM's is cut to x^w's length at
most), always used; no online samples are drawn, so there is nothing to reweight against (``reweight`` must be
off). ``online``, online-only DPO: x^w the best and x^l the worst of the K online samples, always used.

Two choices the paper does not state: the policy's loss forward runs without dropout, as the reference's does
(dropout in one of the two would put noise into their difference, and at the start the difference is exactly
0); the caption is not dropped (``cond_drop: 0``): a preference between two motions is one under their caption.

Each step logs, besides the loss, the mean L(θ, ref, x_t) of x^w (``delta_w``) and of the x^l whose term is used
(``delta_l``; 0.0 when none is, so every record has it), the share of items whose unpreferred term is used
(``l_used``), the mean scores of x^w and x^l (``score_w``, ``score_l``), the mean β_w (``beta_w``), the seconds
spent drawing the online samples (``online_s``) and those spent scoring and embedding the pair's motions with the
reward model (``reward_s``).
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from trustmotion.errors import TrustmotionError
from trustmotion.models.build import PRECISIONS
from trustmotion.train.dataset import TRAIN_STREAM, MotionWindows
from trustmotion.train.engine import check_flag, check_integer, check_number, option_error
from trustmotion.train.loop import TrainConfig

PAIRS = ("sopo", "offline", "online")
# the trainer's own random streams, beside train.dataset's TRAIN_STREAM and VAL_STREAM
ONLINE_STREAM, NEGATIVE_STREAM = 3, 4
# options a resumed run may change: how long it runs and what it writes, not what a step computes
RUN_OPTIONS = frozenset({"steps", "time_budget_s", "progress", "log_every", "val_every", "val_batches", "ckpt_every",
                         "keep_checkpoints", "device"})


@dataclass
class SoPoConfig(TrainConfig):
    """The generator trainer's options (``train.loop.TrainConfig``) and SoPo's (see the module doc)."""

    cond_drop: float = 0.0  # the caption is kept: a preference is one under its caption
    pairs: str = "sopo"  # sopo | offline | online
    k: int = 4  # online samples per caption (the paper's K = 4 for MDM)
    tau: float = 0.45  # an unpreferred scoring below τ is used (scores in [0, 1])
    beta: float = 1.0
    reweight: bool = True  # β_w = β (C − S(x^w)); false: β_w = β
    reweight_c: float = 2.0  # C, at least 1
    dpo_scale: float | None = None  # T ω_t; None: T, the training schedule's number of steps
    online_steps: int | None = None  # sampler steps of the online samples; None: the generator's own
    online_guidance: float | None = None  # None: the generator's default guidance
    online_precision: str = "fp32"  # of the online sampling: fp32, bf16-autocast or bf16 (models.build.PRECISIONS)
    reward: str | None = None  # the reward model file; None: the bundled one

    def check(self) -> None:
        """A clear error for a value SoPo cannot train with (the generator trainer's options first)."""
        def finite(value: float) -> bool:
            return True  # check_number itself refuses non-numbers and NaN/inf

        kind = "SoPo option"
        super().check()
        if self.pairs not in PAIRS:
            raise option_error("pairs", self.pairs, f"must be one of {', '.join(PAIRS)}", kind)
        least = 2 if self.pairs == "online" else 1
        check_integer(self, "k", least, kind, "must be an integer of at least " + (
            "2 (best and worst of K)" if self.pairs == "online" else "1"))
        check_number(self, "tau", lambda v: 0.0 <= v <= 1.0, "must be a number in [0, 1] (the reward's score scale)",
                     kind)
        for name in ("beta", "reweight_c"):
            check_number(self, name, finite, "must be a finite number", kind)
        check_number(self, "beta", lambda v: v > 0, "must be positive", kind)
        # S ≤ 1, so C ≥ 1 keeps β_w ≥ 0 (Eq. 14); a negative β_w flips the preference
        check_number(self, "reweight_c", lambda v: v >= 1, "must be at least 1 (C - S >= 0)", kind)
        check_flag(self, "reweight", kind)
        if self.reweight and self.pairs == "offline":
            raise TrustmotionError("SoPo's reweighting measures x^w against the online samples, which pairs=offline "
                                   "does not draw: set reweight=false", param="set")
        if self.dpo_scale is not None:
            check_number(self, "dpo_scale", lambda v: v > 0, "must be a positive number (or null: T)", kind)
        if self.online_steps is not None:
            check_integer(self, "online_steps", 1, kind, "must be a positive integer (or null: the generator's own)")
        if self.online_guidance is not None:
            check_number(self, "online_guidance", finite,
                         "must be a finite number (or null: the generator's default)", kind)
        if self.online_precision not in PRECISIONS:
            raise option_error("online_precision", self.online_precision, f"must be one of {', '.join(PRECISIONS)}",
                               kind)


def load_sopo_config(name_or_path: str | Path) -> dict[str, Any]:
    """A SoPo config by name (``mdm`` -> the package's configs/sopo/mdm.yaml) or YAML path: a flat mapping of
    ``SoPoConfig`` options."""
    import yaml

    from trustmotion.paths import CONFIG_DIR, config_path

    path = config_path("sopo", name_or_path)
    if not path.is_file():
        known = sorted(p.stem for p in (CONFIG_DIR / "sopo").glob("*.yaml"))
        raise TrustmotionError(f"SoPo config {str(name_or_path)!r} not found (known: {', '.join(known) or 'none'})",
                               param="config")
    values = yaml.safe_load(path.read_text()) or {}
    if not isinstance(values, dict):
        raise TrustmotionError(f"{path}: a SoPo config is a mapping of options", param="config")
    unknown = sorted(set(values) - {f.name for f in fields(SoPoConfig)})
    if unknown:
        raise TrustmotionError(f"{path}: unknown SoPo option(s) {', '.join(unknown)}", param="config")
    return values


# ------------------------------------------------------------------------------------------ the loss
def sopo_loss(policy_w: Tensor, policy_l: Tensor, reference_w: Tensor, reference_l: Tensor, *,
              beta_w: Tensor, beta: float, used: Tensor, scale: float) -> Tensor:  # fmt: skip
    """Eq. 17 per item (B,): ``policy_*``/``reference_*`` are the per-item x0 errors L(θ, x_t), L(ref, x_t) of x^w
    and x^l at shared t and ε, ``used`` (B,) bool selects the first branch (r(x^l) < τ), ``scale`` is T ω_t."""
    delta_w, delta_l = policy_w - reference_w, policy_l - reference_l
    inside = beta_w * delta_w - beta * torch.where(used, delta_l, torch.zeros_like(delta_l))
    return F.softplus(scale * inside)  # −log σ(−a) = log(1 + e^a)


def preference_weights(z_w: Tensor, z_online: Tensor, beta: float, c: float) -> Tensor:
    """β_w(x^w) = β (C − S(x^w)) (B,), S the least cosine between x^w's embedding ``z_w`` (B, d) and those of
    its K online samples ``z_online`` (B, K, d) (Eq. 14)."""
    similarity = F.cosine_similarity(z_w[:, None], z_online, dim=-1).min(dim=1).values
    return beta * (c - similarity)


@dataclass
class Pairs:
    """Per item, which motions make its pair: indices into its K online samples (None: the dataset motion for
    the preferred, another caption's dataset motion for the unpreferred) and whether the unpreferred is used."""

    preferred: Tensor | None
    unpreferred: Tensor | None
    used: Tensor  # (B,) bool


def choose_pairs(scores: Tensor | None, pairs: str, tau: float, batch: int) -> Pairs:
    """The pairs of one batch from the online samples' scores (B, K) (None with ``pairs="offline"``)."""
    if pairs == "offline":
        return Pairs(None, None, torch.ones(batch, dtype=torch.bool))
    if scores is None or scores.shape[0] != batch:
        raise TrustmotionError(f"pairs={pairs} needs the scores of {batch} items' online samples")
    worst = scores.argmin(dim=1)
    if pairs == "online":
        return Pairs(scores.argmax(dim=1), worst, torch.ones(batch, dtype=torch.bool, device=scores.device))
    return Pairs(None, worst, scores.gather(1, worst[:, None])[:, 0] < tau)


# ------------------------------------------------------------------------------------------ batches
def online_seed(seed: int, step: int) -> int:
    """The online samples' seed at ``step``: a function of the step alone, so a resumed run draws the same."""
    return int(np.random.SeedSequence([seed, ONLINE_STREAM, step]).generate_state(1)[0])


class _BatchText:
    """The text encoding DiP's rollout asks for, taken from the batch (each caption's features repeated for its
    K samples): the online samples are conditioned on exactly the features the loss uses, encoded once."""

    def __init__(self, cond: dict[str, Any], captions: Sequence[str], k: int) -> None:
        self.expected = [c for c in captions for _ in range(k)]
        self.tokens = cond["tokens"].repeat_interleave(k, 0)
        self.mask = cond["token_mask"].repeat_interleave(k, 0)
        self.pooled = cond["pooled"].repeat_interleave(k, 0)

    def encode(self, texts: list[str]) -> _BatchText:
        if list(texts) != self.expected:
            raise TrustmotionError("SoPo: the rollout asked for other captions than the batch's")
        return self


@torch.no_grad()
def online_samples(model: nn.Module, batch: dict[str, Any], *, k: int, sampler: Callable[..., Tensor],
                   guidance: float, generator: torch.Generator, precision: str = "fp32") -> Tensor:  # fmt: skip
    """K samples of ``model`` per item of ``batch`` (B, K, frames, 263), normalised: MDM's whole motions of the
    items' lengths (zero past them), DiP's one chunk continuing each item's dataset prefix. ``precision``: the
    rollouts' (bf16 samples from a bf16 copy of the current weights)."""
    from trustmotion.generation.rollout import dip_generate, mdm_generate

    n = batch["x0"].shape[0]
    if batch["mask"] is not None:  # MDM
        lengths = [int(m) for m in batch["mask"].sum(1).repeat_interleave(k)]
        x = mdm_generate(model, sampler, batch["cond"]["pooled"].repeat_interleave(k, 0), lengths,
                         guidance=guidance, generator=generator, precision=precision)
    else:
        text = _BatchText(batch["cond"], batch["captions"], k)
        x = dip_generate(model, sampler, text.expected, model.chunk_len, encode=text.encode,
                         prefix=batch["cond"]["prefix"].repeat_interleave(k, 0), guidance=guidance,
                         generator=generator, precision=precision)
    return x.clone().reshape(n, k, *x.shape[1:])  # a clone: the sampler's inference tensors cannot enter autograd


def offline_negatives(dataset: MotionWindows, batch: dict[str, Any], seed: int,
                      step: int) -> tuple[Tensor, Tensor | None]:  # fmt: skip
    """Per item, the dataset motion of another caption (x^l of ``pairs="offline"``): DiP's chunk of another
    window (it follows x^w's prefix in the pair), MDM's window cut to x^w's length at most, zero-padded to the
    batch's frames. Returns the motions and MDM's frame mask (None for DiP)."""
    out, masks = torch.zeros_like(batch["x0"]), None if batch["mask"] is None else torch.zeros_like(batch["mask"])
    for j, caption in enumerate(batch["captions"]):
        rng = np.random.default_rng([seed, NEGATIVE_STREAM, step, j])
        frames = dataset.item(_other_caption(dataset, caption, rng), rng)["frames"]
        if masks is None:
            out[j] = torch.from_numpy(frames[dataset.prefix_len :])
        else:
            n = min(int(batch["mask"][j].sum()), frames.shape[0])
            out[j, :n], masks[j, :n] = torch.from_numpy(frames[:n]), True
    return out.to(batch["x0"].device), None if masks is None else masks.to(batch["x0"].device)


def _other_caption(dataset: MotionWindows, caption: str, rng: np.random.Generator) -> int:
    """A random item none of whose captions is ``caption``."""
    for _ in range(32):  # almost always the first draw: a corpus has many captions
        index = int(rng.integers(0, len(dataset)))
        if caption not in dataset.items[index][2]:
            return index
    others = [i for i, item in enumerate(dataset.items) if caption not in item[2]]
    if not others:
        raise TrustmotionError(f"offline pairs need a motion of another caption, but every training sample has the "
                               f"caption {caption!r}")
    return others[int(rng.integers(0, len(others)))]


def pair_batch(batch: dict[str, Any], preferred: Tensor, unpreferred: Tensor,
               unpreferred_mask: Tensor | None = None) -> dict[str, Any]:  # fmt: skip
    """One batch of 2B rows for ``train.loop.batch_loss``: x^w then x^l, with the items' t, noise and condition
    shared by both rows of a pair (MDM's frame mask per row: x^l's own where given)."""
    rows = {"x0": torch.cat([preferred, unpreferred]), "t": batch["t"].repeat(2),
            "noise": batch["noise"].repeat(2, 1, 1)}
    mask = batch["mask"]
    rows["mask"] = None if mask is None else torch.cat([mask, mask if unpreferred_mask is None else unpreferred_mask])
    cond = {key: torch.cat([value, value]) if isinstance(value, Tensor) else value
            for key, value in batch["cond"].items()}
    if mask is not None:
        cond["mask"] = rows["mask"]
    return {**rows, "cond": cond}


# ------------------------------------------------------------------------------------------ training
def _check_resume(recorded: dict[str, Any], config: dict[str, Any], run_dir: Path) -> None:
    """A run resumes only with what its steps were computed from: the same start, reward and options."""
    if "reward" not in recorded or "pairs" not in recorded.get("train", {}):
        raise TrustmotionError(f"{run_dir} holds a run that is not SoPo's; use a new run folder")
    for what, name in (("init", "start (the reference)"), ("reward", "reward model")):
        was, now = (recorded.get(what) or {}).get("sha256"), config[what]["sha256"]
        if was != now:
            raise TrustmotionError(f"{run_dir} was trained from another {name} ({recorded.get(what, {}).get('path')}, "
                                   f"SHA-256 {str(was)[:12]}) than {config[what]['path']} (SHA-256 {now[:12]}); "
                                   "resume it with the same, or use a new run folder",
                                   param="init" if what == "init" else "set")
    was_train = recorded.get("train", {})
    for key, value in config["train"].items():
        if key not in RUN_OPTIONS and was_train.get(key) != value:
            raise TrustmotionError(f"{run_dir} was trained with {key}={was_train.get(key)!r}; resume it with the "
                                   f"same, not {value!r}, or use a new run folder", param="set")


def train_sopo(
    init: str | Path,
    train_set: MotionWindows,
    run_dir: str | Path,
    *,
    mean: np.ndarray,
    std: np.ndarray,
    cfg: SoPoConfig,
    val_set: MotionWindows | None = None,
    resume: bool = True,
    on_step: Callable[[int, dict[str, float]], None] | None = None,
) -> dict[str, Any]:
    """Fine-tune the generator of ``init`` (a bundle, run or checkpoint; also the frozen reference) with SoPo
    on ``train_set`` (windows normalised with ``mean``/``std``, the generator's statistics: a bundle's own are
    compared with them; a run or checkpoint carries none); returns a summary.

    ``run_dir`` is resumed from its latest checkpoint unless ``resume`` is false; its checkpoints hold the model
    config, so ``trustmotion train export`` makes a bundle of them. ``val_set``: the EMA weights' x0 loss on it
    is logged (``val_loss``, as generator training logs it). ``on_step(step, terms)`` runs after every step."""
    from trustmotion.diffusion.samplers import make_sampler
    from trustmotion.generation.pipeline import sampling_schedule
    from trustmotion.methods.realign import default_reward_path, to_reward_space
    from trustmotion.methods.realign_index import weights_sha256
    from trustmotion.models.build import build_model, normalise_config
    from trustmotion.models.weights import latest_checkpoint, read_weights
    from trustmotion.reward.model import load_reward_model, similarity_to_score
    from trustmotion.train.dataset import plan_batch
    from trustmotion.train.engine import fit, frozen_copy, start_from
    from trustmotion.train.loop import (
        batch_loss,
        check_word_drop,
        diffusion_batch,
        pick_device,
        same_statistics,
        training_autocast,
        training_schedule,
        validate,
    )

    cfg.check()
    if int(os.environ.get("WORLD_SIZE", "1")) > 1:
        raise TrustmotionError("SoPo trains in one process (no torchrun)")
    run_dir = Path(run_dir)
    device = pick_device(cfg.device)
    saved, saved_weights, _ = read_weights(init, what="generator to fine-tune")
    if "model" not in saved:
        raise TrustmotionError(f"{init}: holds no generator config", param="init")
    if not same_statistics(saved_weights, mean, std):  # a run keeps none: the caller's word is taken
        raise TrustmotionError(f"{init} was trained on features normalised with other statistics than the mean "
                               "and std given", param="init")
    config = normalise_config({"model": saved["model"], "diffusion": saved.get("diffusion", {})})
    arch = config["model"]["arch"]
    if train_set.mode != arch:
        raise TrustmotionError(f"{init} holds a {arch} generator but the training windows are {train_set.mode}'s",
                               param="init")
    model = build_model(config)
    started = start_from(model, init, config=config["model"])  # every sitting: the reference is the start
    model.to(device)
    check_word_drop(model, cfg)
    reference = frozen_copy(model)
    reward_path = Path(cfg.reward) if cfg.reward is not None else default_reward_path()
    if not reward_path.exists():
        raise TrustmotionError(f"reward model not found: {reward_path}", param="set")
    reward, _ = load_reward_model(reward_path)
    if reward.mean is None or reward.std is None:
        raise TrustmotionError(f"{reward_path}: the reward model carries no normalisation statistics", param="set")
    reward.to(device).requires_grad_(False)
    full_config = {**config, "train": asdict(cfg), "init": {**started, "sha256": weights_sha256(reference)},
                   "reward": {"path": str(reward_path), "sha256": weights_sha256(reward)}}
    resumed = latest_checkpoint(run_dir) if resume else None
    if resumed is not None:
        _check_resume(json.loads((resumed / "state.json").read_text())["config"], full_config, run_dir)

    schedule = training_schedule(config, cfg)
    scale = float(schedule.num_steps if cfg.dpo_scale is None else cfg.dpo_scale)
    sample_schedule = sampling_schedule(config, cfg.online_steps)
    sampler = make_sampler(str(config["diffusion"]["sampler"]), sample_schedule)
    guidance = float(config["diffusion"]["guidance"] if cfg.online_guidance is None else cfg.online_guidance)
    autocast = training_autocast(cfg, device)
    weights = train_set.balanced_weights(cfg.content_balance)
    gen_mean, gen_std = torch.as_tensor(mean, dtype=torch.float32), torch.as_tensor(std, dtype=torch.float32)
    text_cache: dict[str, Tensor] = {}

    def text_embeddings(captions: list[str]) -> Tensor:
        """The reward's caption embeddings, each caption embedded alone: padded to a group's longest it comes out
        slightly different, so it would depend on the captions a sitting first met it with (a resumed run could
        flip a τ branch or an argmin). One caption is one small forward; only the captions a run meets are done."""
        for caption in dict.fromkeys(captions):
            if caption not in text_cache:
                text_cache[caption] = reward.text_embed(train_set.text.encode([caption]))[0]
        return torch.stack([text_cache[c] for c in captions])

    def motion_embeddings(batch: dict[str, Any], x: Tensor, mask: Tensor | None) -> Tensor:
        """The reward's clean-motion embeddings of rows ``x`` (generator-normalised); DiP's with their prefix."""
        if arch == "dip":
            prefix = batch["cond"]["prefix"]
            x = torch.cat([prefix.repeat_interleave(x.shape[0] // prefix.shape[0], 0), x], dim=1)
        return reward.motion_embed(to_reward_space(x, 1.0, gen_mean, gen_std, reward.mean, reward.std), mask, 0)

    def loss_fn(net: nn.Module, step: int) -> dict[str, Tensor | float]:
        net.train(False)  # no dropout in the policy, as in the reference (module doc)
        plan = plan_batch(cfg.seed, TRAIN_STREAM, step, len(train_set), cfg.batch_size, weights=weights)
        batch = diffusion_batch(train_set, plan, schedule, cfg.cond_drop, device, word_drop=cfg.word_drop)
        n, mask = batch["x0"].shape[0], batch["mask"]
        started_at = time.perf_counter()
        samples = None
        if cfg.pairs != "offline":
            generator = torch.Generator(device=device).manual_seed(online_seed(cfg.seed, step))
            samples = online_samples(net, batch, k=cfg.k, sampler=sampler, guidance=guidance, generator=generator,
                                     precision=cfg.online_precision)
        online_s, started_at = time.perf_counter() - started_at, time.perf_counter()
        with torch.no_grad():
            z_text = text_embeddings(batch["captions"])
            z_data = motion_embeddings(batch, batch["x0"], mask)
            z_online = scores = None
            if samples is not None:
                rows = samples.flatten(0, 1)
                z_online = motion_embeddings(batch, rows, None if mask is None else mask.repeat_interleave(cfg.k, 0))
                z_online = z_online.reshape(n, cfg.k, -1)
                scores = similarity_to_score(F.cosine_similarity(z_online, z_text[:, None], dim=-1))
            chosen = choose_pairs(scores, cfg.pairs, cfg.tau, n)
            every = torch.arange(n, device=device)
            unpreferred_mask = None
            if chosen.unpreferred is None:
                x_l, unpreferred_mask = offline_negatives(train_set, batch, cfg.seed, step)
                z_l = motion_embeddings(batch, x_l, unpreferred_mask)
            else:
                x_l, z_l = samples[every, chosen.unpreferred], z_online[every, chosen.unpreferred]
            if chosen.preferred is None:
                x_w, z_w = batch["x0"], z_data
            else:
                x_w, z_w = samples[every, chosen.preferred], z_online[every, chosen.preferred]
            score_w = similarity_to_score(F.cosine_similarity(z_w, z_text, dim=-1))
            score_l = similarity_to_score(F.cosine_similarity(z_l, z_text, dim=-1))
            beta_w = (preference_weights(z_w, z_online, cfg.beta, cfg.reweight_c) if cfg.reweight
                      else torch.full((n,), cfg.beta, device=device))  # fmt: skip
        reward_s = time.perf_counter() - started_at
        pair = pair_batch(batch, x_w, x_l, unpreferred_mask)
        with autocast if autocast is not None else contextlib.nullcontext():
            policy = batch_loss(net, schedule, pair, per_sample=True)
            with torch.no_grad():
                ref = batch_loss(reference, schedule, pair, per_sample=True)
        used = chosen.used.to(device)
        loss = sopo_loss(policy[:n], policy[n:], ref[:n], ref[n:], beta_w=beta_w, beta=cfg.beta, used=used,
                         scale=scale).mean()
        delta = (policy - ref).detach()
        delta_l = float(delta[n:][used].mean()) if bool(used.any()) else 0.0  # an unused x^l has no term
        return {"loss": loss, "delta_w": float(delta[:n].mean()), "delta_l": delta_l,
                "l_used": float(used.float().mean()), "score_w": float(score_w.mean()),
                "score_l": float(score_l.mean()), "beta_w": float(beta_w.mean()), "online_s": online_s,
                "reward_s": reward_s}

    validate_ema = None if val_set is None else (
        lambda ema_model: {"val_loss": validate(ema_model, val_set, schedule, cfg, 0, 1)})
    result = fit(model, loss_fn, run_dir, cfg, config=full_config, validate=validate_ema, validate_on_timeout=False,
                 resume=resume, on_step=on_step, desc=f"sopo {arch}",
                 show={"l_used": "used", "online_s": "online s"})
    return {"run_dir": str(run_dir), "step": result.step, "loss": result.terms.get("loss", float("nan")),
            "val_loss": result.val.get("val_loss"), "wall_s": result.wall_s, "terms": result.terms,
            "model": result.model, "ema": result.ema}


def sopo_from_corpus(
    model: str, data_root: str | Path, run_dir: str | Path, *, init: str | Path | None = None,
    config: str | Path | None = None, overrides: Sequence[str] = (), threads: int | None = None,
) -> dict[str, Any]:
    """SoPo on a HumanML3D-layout corpus: the generator ``model`` ("dip" or "mdm"; its bundled weights unless
    ``init`` names a bundle or run of that architecture, trained on this corpus' statistics), the options of the
    SoPo config ``config`` (default: the one named ``model``) with ``overrides`` ("key=value") on top. Resumes
    ``run_dir`` when it has checkpoints. Returns the summary (without the models)."""
    from trustmotion.data.humanml3d import check_layout, load_statistics
    from trustmotion.generation.bundle import bundled_path
    from trustmotion.models.weights import read_weights
    from trustmotion.train.loop import build_corpus_datasets, check_statistics, parse_overrides

    if model not in ("dip", "mdm"):
        raise TrustmotionError(f"model must be dip or mdm, got {model!r}", param="model")
    values = load_sopo_config(model if config is None else config)
    extra = parse_overrides(overrides)
    unknown = sorted(set(extra) - {f.name for f in fields(SoPoConfig)})
    if unknown:
        raise TrustmotionError(f"unknown SoPo option(s): {', '.join(unknown)}", param="set")
    cfg = SoPoConfig.from_dict({**values, **extra})
    cfg.check()
    check_layout(data_root)
    if threads:
        torch.set_num_threads(threads)
    init = bundled_path(model) if init is None else init
    saved, _, _ = read_weights(init, what="generator to fine-tune")
    arch = (saved.get("model") or {}).get("arch")
    if arch != model:
        raise TrustmotionError(f"{init} holds a {arch} generator, not {model}", param="init")
    check_statistics(init, data_root)
    train_set, val_set = build_corpus_datasets({"model": saved["model"]}, data_root)  # not a run's extra captions
    mean, std = load_statistics(data_root)
    summary = train_sopo(init, train_set, run_dir, mean=mean, std=std, cfg=cfg, val_set=val_set)
    return {k: v for k, v in summary.items() if k not in ("model", "ema")}


__all__ = ["PAIRS", "Pairs", "SoPoConfig", "choose_pairs", "load_sopo_config", "offline_negatives", "online_samples",
           "online_seed", "pair_batch", "preference_weights", "sopo_from_corpus", "sopo_loss", "train_sopo"]
