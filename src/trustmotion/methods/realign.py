"""ReAlign (paper 003): reward-gradient-guided sampling with the step-aware reward model, as a sampler hook.

Rewards (all cosines in the reward model's latent space, as in the paper, not its [0, 1] score):
- text-to-motion ``R_φ(x_t, c) = cos(z_x, z_c)`` (Eq. 6);
- motion-to-motion ``R_m(x_t, c) = cos(z_x, z_{x^c})`` against the training motion retrieved for the text,
  ``x^c = argmax_{x in D_tr} R_φ(x, c)`` (Eq. 7-8; ``trustmotion.methods.realign_index``);
- combined ``R = μ R_φ + η R_m`` (Eq. 9).

Guidance (Eq. 13): ``x_{t-1} = DDPM step(x_t) + ∇R``, the gradient unweighted (the paper drops β_t/√α_t
for stability and mentions no other normalisation or clipping, so there is none here). The samplers call a
step hook *after* each step, so the gradient is taken at the freshly stepped sample with the noise level it
now has (the next step's timestep, 0 after the last step) rather than at the step's input x_t: a one-step
lag that vanishes in the continuous limit the paper derives Eq. 12-13 from, and the way the public forks
apply it ("after each denoising step"). It composes with classifier-free guidance because it only sees the
sampler's x, whatever denoiser produced it.

Spaces: the generator's x is normalised with the generator's statistics and the reward model has its own.
A noisy ``x_t = √ᾱ x_0 + √(1-ᾱ) ε`` maps to the reward's space as ``(s_g x_t + √ᾱ (m_g - m_r)) / s_r``,
exact on the clean part (the mean shift shrinks with the signal); gradients flow back through it.

DiP: the hook is stateful across the autoregressive chunks of one ``dip_generate`` call. It sees each
sampler run start (the step index restarts at the top) and keeps every chunk it returned at the last step,
so it knows the prefix DiP conditions on (the rest pose for the first chunk, then the last frames
generated) without a forked sampler. The reward sees ``[context ; current chunk]`` where the context is the
last ``context_frames`` frames before the chunk (default: the generator's prefix length), clean, with one
timestep token for the chunk's noise level; only the chunk receives the gradient. One guide per
``generate`` call (``ReAlign.hook`` makes a new one).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from trustmotion.errors import TrustmotionError

# The paper gives no values for μ, η or a step range. These were chosen on the validation split for each
# bundled generator (benchmarks/RESULTS.md, "ReAlign scale selection"). DiP: μ = 3000 gave the best R@3 with
# FID better than unguided (the gain turns by 10000); at μ = 3000, η = 1000 and 3000 lowered R@3, so the text
# reward alone (no retrieval index needed). MDM (50 guided steps against DiP's 10 per chunk) turns earlier:
# μ = 1000 beat 300 and 3000, and η = 100 / 1000 added nothing / lowered R@3 there. η = 0 for both.
DEFAULT_TEXT_WEIGHTS = {"dip": 3000.0, "mdm": 1000.0}
DEFAULT_TEXT_WEIGHT = DEFAULT_TEXT_WEIGHTS["dip"]  # ReAlignConfig()'s: the default generator is DiP
DEFAULT_MOTION_WEIGHT = 0.0
DEFAULT_STEP_RANGE = (0.0, 1.0)
DEFAULT_REWARD = "reward_default.safetensors"  # the bundled step-aware reward, in trustmotion/checkpoints


@dataclass
class ReAlignConfig:
    """μ (text), η (motion), the fraction of sampling steps guided (0 = the first, pure-noise step, 1 = the
    end; step k of n is guided when a <= k/n < b) and, for DiP, the context frames the reward sees."""

    text_weight: float = DEFAULT_TEXT_WEIGHT
    motion_weight: float = DEFAULT_MOTION_WEIGHT
    step_range: tuple[float, float] = DEFAULT_STEP_RANGE
    context_frames: int | None = None

    def __post_init__(self) -> None:
        for name, w in (("text_weight", self.text_weight), ("motion_weight", self.motion_weight)):
            if not isinstance(w, int | float) or w != w or abs(w) == float("inf"):
                raise TrustmotionError(f"ReAlign {name} must be a finite number, got {w}", param=f"realign_{name}")
        a, b = self.step_range
        if not 0.0 <= a < b <= 1.0:
            raise TrustmotionError(f"ReAlign step_range must satisfy 0 <= a < b <= 1, got {a}:{b}",
                                   param="realign_steps")
        if self.context_frames is not None and self.context_frames < 0:
            raise TrustmotionError(f"context_frames must be >= 0, got {self.context_frames}")

    @classmethod
    def for_generator(cls, arch: str, **overrides: Any) -> ReAlignConfig:
        """Val's choice for a generator architecture ("dip" or "mdm"), with any field overridden (any
        architecture when ``text_weight`` is given)."""
        if "text_weight" not in overrides and arch not in DEFAULT_TEXT_WEIGHTS:
            raise TrustmotionError(f"ReAlign has no chosen weights for a {arch!r} generator "
                                   f"(known: {', '.join(DEFAULT_TEXT_WEIGHTS)}); pass --realign-text-weight")
        return cls(**{"text_weight": DEFAULT_TEXT_WEIGHTS.get(arch), **overrides})

    @property
    def active(self) -> bool:
        return self.text_weight != 0.0 or self.motion_weight != 0.0

    def guided(self, k: int, n: int) -> bool:
        return self.step_range[0] <= k / n < self.step_range[1]


def parse_step_range(text: str) -> tuple[float, float]:
    """``"a:b"`` (fractions of the sampling steps, e.g. ``0:1``, ``0.5:1``) -> (a, b)."""
    parts = str(text).split(":")
    try:
        a, b = (float(parts[0] or 0.0), float(parts[1] or 1.0)) if len(parts) == 2 else (None, None)
    except ValueError:
        a = b = None
    if a is None or b is None or not 0.0 <= a < b <= 1.0:
        raise TrustmotionError(f"ReAlign steps must be 'a:b' with 0 <= a < b <= 1 (e.g. 0:1 or 0.5:1), got {text!r}",
                               param="realign_steps")
    return a, b


# ------------------------------------------------------------------------------------------ rewards
def to_reward_space(x: Tensor, alpha_bar: float, gen_mean: Tensor, gen_std: Tensor,
                    reward_mean: Tensor, reward_std: Tensor) -> Tensor:  # fmt: skip
    """Generator-normalised (noisy, level ᾱ) frames -> the reward model's normalisation (see module doc)."""
    shift = float(alpha_bar) ** 0.5 * (gen_mean.to(x) - reward_mean.to(x))  # the stats may sit on two devices
    return (gen_std.to(x) * x + shift) / reward_std.to(x)


def rewards(model: Any, x_r: Tensor, mask: Tensor | Sequence[int] | None, t: int | Tensor,
            z_text: Tensor, z_ref: Tensor | None = None) -> tuple[Tensor, Tensor | None]:  # fmt: skip
    """(R_φ (B,), R_m (B,) or None): Eq. 6 and Eq. 8 for reward-normalised motion ``x_r`` at step ``t``."""
    z = model.motion_embed(x_r, mask, t)
    r_text = F.cosine_similarity(z, z_text.to(z), dim=-1)
    r_motion = None if z_ref is None else F.cosine_similarity(z, z_ref.to(z), dim=-1)
    return r_text, r_motion


def combined_reward(r_text: Tensor, r_motion: Tensor | None, text_weight: float, motion_weight: float) -> Tensor:
    """Eq. 9: μ R_φ + η R_m (R_m may be None only when η = 0)."""
    out = text_weight * r_text
    if motion_weight != 0.0:
        if r_motion is None:
            raise TrustmotionError("the motion-to-motion reward needs a retrieval index (a corpus to retrieve from)",
                                   param="reward_index_data")
        out = out + motion_weight * r_motion
    return out


# ------------------------------------------------------------------------------------------ the hook
class ReAlignGuide:
    """A sampler ``step_hook(x, t, i, x0_hat) -> x`` adding ∇R (Eq. 13) after each guided step.

    ``prompts``: one per sample (a list of per-chunk prompts for DiP, as ``dip_generate`` takes).
    ``schedule``: the (respaced) schedule the sampler runs. ``lengths``: real frames per sample (MDM).
    ``prefix`` (B, P, 263) generator-normalised: DiP's first prefix; its presence selects chunked mode.
    ``encode(texts)`` returns a TextEncoding (the generator's MiniLM encoder).
    """

    def __init__(self, reward: Any, prompts: Sequence[str | Sequence[str]], *, schedule: Any,
                 gen_mean: Tensor, gen_std: Tensor, encode: Callable[[list[str]], Any],
                 config: ReAlignConfig | None = None, index: Any = None, lengths: Sequence[int] | None = None,
                 prefix: Tensor | None = None) -> None:  # fmt: skip
        self.reward, self.config, self.index = reward, config or ReAlignConfig(), index
        if reward.mean is None or reward.std is None:
            raise TrustmotionError("ReAlign: the reward model carries no normalisation statistics")
        if self.config.motion_weight != 0.0 and index is None:
            raise TrustmotionError("ReAlign: the motion weight is not 0 but no retrieval index was given (give a "
                                   "corpus to retrieve from, or a motion weight of 0)", param="reward_index_data")
        self.prompts, self.schedule, self.encode = list(prompts), schedule, encode
        self.gen_mean, self.gen_std = gen_mean.float(), gen_std.float()
        self.lengths = None if lengths is None else [int(n) for n in lengths]
        self.chunked = prefix is not None
        if not self.chunked and any(not isinstance(p, str) for p in self.prompts):
            raise TrustmotionError("ReAlign: per-chunk prompts need the DiP model")
        max_frames = int(reward.cfg.max_frames)
        if self.chunked:
            p = prefix.shape[1]
            want = p if self.config.context_frames is None else int(self.config.context_frames)
            self.context_frames = want
            self._history: list[Tensor] = [prefix.detach().float()]
            self._max_frames = max_frames
        elif self.lengths is not None and max(self.lengths) > max_frames:
            raise TrustmotionError(f"ReAlign: motions of {max(self.lengths)} frames exceed the reward model's "
                                   f"max_frames {max_frames}")
        self._texts: dict[tuple[str, ...], tuple[Tensor, Tensor | None, list[int] | None]] = {}
        self._chunk, self._last_i, self._n = -1, None, 0
        self.contexts: list[Tensor] = []  # DiP: the context frames the reward saw, per chunk
        self.retrieved: dict[int, list[str]] = {}  # per chunk (only 0 for MDM): ids of the retrieved motions
        self.trace: list[dict[str, float]] = []  # per guided step: rewards before the update, gradient size

    # -- per-chunk text side: z_c and z_{x^c}, computed once per distinct prompt tuple
    def _text_side(self, texts: list[str]) -> tuple[Tensor, Tensor | None]:
        key = tuple(texts)
        if key not in self._texts:
            with torch.no_grad():
                z_text = self.reward.text_embed(self.encode(list(texts))).float()
                z_ref, picked = None, None
                if self.index is not None and self.config.motion_weight != 0.0:
                    best, z_ref = self.index.retrieve(z_text)
                    picked = best.tolist()
            self._texts[key] = (z_text, z_ref, picked)
        z_text, z_ref, picked = self._texts[key]
        if picked is not None:
            self.retrieved[self._chunk] = [self.index.ids[j] for j in picked]
        return z_text, z_ref

    def _chunk_texts(self) -> list[str]:
        if not self.chunked:
            return [str(p) for p in self.prompts]
        from trustmotion.generation.rollout import chunk_prompts

        return chunk_prompts(self.prompts, self._chunk + 1)[self._chunk]

    def _start_run(self, x: Tensor, i: int) -> None:
        self._chunk += 1
        self._n = i + 1
        if self.chunked:
            done = torch.cat([h.to(x.device) for h in self._history], dim=1)  # the rest pose starts on the CPU
            room = self._max_frames - x.shape[1]
            if room < 0:
                raise TrustmotionError(f"ReAlign: a chunk of {x.shape[1]} frames exceeds the reward model's "
                                       f"max_frames {self._max_frames}")
            keep = min(self.context_frames, room, done.shape[1])
            self.contexts.append(done[:, done.shape[1] - keep :])

    def __call__(self, x: Tensor, t: Tensor, i: int, x0_hat: Tensor) -> Tensor:
        if self._last_i is None or self._last_i == 0:
            self._start_run(x, i)
        self._last_i = i
        expected = int(self.schedule.timesteps[i])
        if int(t.reshape(-1)[0]) != expected:
            raise TrustmotionError(f"ReAlign: the sampler runs another schedule than the guide's "
                                   f"(step {i} is t={int(t.reshape(-1)[0])}, expected {expected})")
        out = x
        if self.config.active and self.config.guided(self._n - 1 - i, self._n):
            out = x + self._gradient(x, i).to(x.dtype)
        if self.chunked and i == 0:
            self._history.append(out.detach().float())  # what the sampler returns: the next prefix's source
        return out

    def record(self, x: Tensor, t: Tensor, i: int, x0_hat: Tensor) -> Tensor:
        """A step hook for the end of a chain: DiP's next prefix is what the sampler returns after every hook, so
        the chunk kept at the last step is taken again after the hooks that ran after the guide."""
        if self.chunked and i == 0:
            self._history[-1] = x.detach().float()
        return x

    def _gradient(self, x: Tensor, i: int) -> Tensor:
        """∇_x R at the post-step sample, whose level is the next step's (0 after the last step)."""
        t_next = int(self.schedule.timesteps[i - 1]) if i > 0 else 0
        alpha_bar = float(self.schedule.alphas_cumprod_prev[i])
        z_text, z_ref = self._text_side(self._chunk_texts())
        m = (self.gen_mean, self.gen_std, self.reward.mean, self.reward.std)
        with torch.enable_grad():
            y = x.detach().float().requires_grad_(True)
            seq = to_reward_space(y, alpha_bar, *m)
            mask: Any = None
            if self.chunked:
                ctx = self.contexts[-1].to(y)
                if ctx.shape[1]:
                    seq = torch.cat([to_reward_space(ctx, 1.0, *m), seq], dim=1)  # the context is clean
            elif self.lengths is not None:
                mask = torch.tensor(self.lengths, device=y.device).clamp(max=y.shape[1])
            r_text, r_motion = rewards(self.reward, seq, mask, t_next, z_text.to(y.device),
                                       None if z_ref is None else z_ref.to(y.device))
            total = combined_reward(r_text, r_motion, self.config.text_weight, self.config.motion_weight)
            (grad,) = torch.autograd.grad(total.sum(), y)
        self.trace.append({"chunk": self._chunk, "i": i, "t": t_next, "text_reward": float(r_text.mean()),
                           "motion_reward": float("nan") if r_motion is None else float(r_motion.mean()),
                           "grad_norm": float(grad.flatten(1).norm(dim=1).mean())})
        return grad


# ------------------------------------------------------------------------------------------ with a Generator
class ReAlign:
    """A reward model (+ retrieval index) and scales, applied to any ``trustmotion.generation.pipeline.Generator``.
    Without a config each call takes its generator's val choice (``ReAlignConfig.for_generator(gen.arch)``);
    the scales a call used are in ``last_guide.config``."""

    def __init__(self, reward: Any, config: ReAlignConfig | None = None, index: Any = None) -> None:
        self.reward, self.config, self.index = reward.eval(), config, index
        self.reward.requires_grad_(False)  # gradients are wanted w.r.t. the motion only
        self.last_guide: ReAlignGuide | None = None

    @classmethod
    def from_files(cls, reward_path: str | Path | None = None, index_data: str | Path | None = None,
                   config: ReAlignConfig | None = None, *, cache: str | Path | None = None,
                   progress: bool = False) -> ReAlign:  # fmt: skip
        """Load the reward model (default: the bundled one) and, when η != 0, the cached retrieval index of
        ``index_data``'s train split (default: the corpus the reward model was trained on, if present)."""
        from trustmotion.methods.realign_index import file_sha256, load_or_build_index
        from trustmotion.reward.model import BUNDLE_NAME, load_reward_model

        path = default_reward_path() if reward_path is None else Path(reward_path)
        if not path.exists():
            raise TrustmotionError(f"reward model not found: {path}", param="reward")
        reward, reward_config = load_reward_model(path)
        index = None
        if config is not None and config.motion_weight != 0.0:  # the val choices all have η = 0
            if index_data is None:
                root = (reward_config.get("data") or {}).get("root")
                if not root or not Path(root).is_dir():
                    raise TrustmotionError("the motion-to-motion reward needs the training corpus: pass "
                                           "--reward-index-data DIR (or --realign-motion-weight 0)")
                index_data = root
            file = path / BUNDLE_NAME if path.is_dir() and (path / BUNDLE_NAME).is_file() else path
            index = load_or_build_index(reward, index_data, model_hash=file_sha256(file) if file.is_file() else None,
                                        folder=cache, progress=progress)
        return cls(reward, config, index)

    def config_for(self, gen: Any) -> ReAlignConfig:
        """The scales a call on ``gen`` uses: the given config, else the generator's val choice."""
        return self.config if self.config is not None else ReAlignConfig.for_generator(gen.arch)

    def hook(self, gen: Any, prompts: Sequence[str | Sequence[str]], lengths: Sequence[int],
             steps: int | None = None, prefix: Any = None) -> ReAlignGuide:  # fmt: skip
        """A fresh guide for one ``gen.generate(prompts, lengths, steps=steps, step_hook=..., prefix=prefix)``
        call (``prefix``: DiP's un-normalised first prefix, default the rest pose)."""
        from trustmotion.generation.pipeline import check_prompt

        tok = getattr(gen.encoder, "count_tokens", None)
        clean = [check_prompt(p, tok) if isinstance(p, str) else [check_prompt(q, tok) for q in p] for p in prompts]
        schedule = gen.sampling_schedule(steps)
        device = getattr(gen, "device", None)
        if device is not None and self.reward.device != device:  # the gradient is taken where the sample is
            self.reward.to(device)
        first = None
        if gen.arch == "dip":
            p = int(gen.model.prefix_len)
            first = (gen.rest_pose.float().expand(len(clean), p, gen.rest_pose.shape[0]).clone() if prefix is None
                     else gen.dip_prefix(prefix, len(clean)))
        elif prefix is not None:
            gen.dip_prefix(prefix, len(clean))  # its clear error
        return ReAlignGuide(self.reward, clean, schedule=schedule, gen_mean=gen.mean, gen_std=gen.std,
                            encode=gen.encoder.encode, config=self.config_for(gen), index=self.index,
                            lengths=None if first is not None else lengths, prefix=first)

    def generate(self, gen: Any, prompts: Sequence[str | Sequence[str]], lengths: Sequence[int], *,
                 steps: int | None = None, **kwargs: Any) -> Any:  # fmt: skip
        """``gen.generate`` with ReAlign guidance (a MotionBatch); the guide used is kept in ``last_guide``
        (its ``trace`` of rewards per step and ``retrieved`` ids, for reports). A ``step_hook`` given (an edit's
        constraint) runs after the guidance at every step."""
        from trustmotion.diffusion.samplers import chain_hooks

        # the guide of this call, not self.last_guide: the service's worker threads share one ReAlign
        guide = self.last_guide = self.hook(gen, prompts, lengths, steps, prefix=kwargs.get("prefix"))
        after = kwargs.pop("step_hook", None)
        hook = guide if after is None else chain_hooks(guide, after, guide.record)
        return gen.generate(prompts, lengths, steps=steps, step_hook=hook, **kwargs)


def default_reward_path() -> Path:
    from trustmotion.generation.bundle import CHECKPOINT_DIR

    path = CHECKPOINT_DIR / DEFAULT_REWARD
    if not path.is_file():
        raise TrustmotionError(f"the bundled reward model is missing ({path}); give a reward model path",
                               param="reward")
    return path


__all__ = ["ReAlign", "ReAlignConfig", "ReAlignGuide", "parse_step_range", "to_reward_space", "rewards",
           "combined_reward", "default_reward_path", "DEFAULT_TEXT_WEIGHT", "DEFAULT_TEXT_WEIGHTS",
           "DEFAULT_MOTION_WEIGHT", "DEFAULT_STEP_RANGE"]
