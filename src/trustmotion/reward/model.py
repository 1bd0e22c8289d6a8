"""The step-aware text–motion reward model (ReAlign, after TMR's ACTOR-style transformer VAE encoders).

Two encoders map into one latent space (``latent_dim``, also the transformer width):

- motion: normalised 263-d features (B, T, 263) -> Linear -> ``[μ, logσ², e_t, x_1 … x_T]`` -> transformer;
  the outputs at the two distribution tokens are μ and log σ². ``e_t`` is the timestep token (sinusoidal
  embedding of the diffusion step -> MLP); it exists only when ``step_aware`` (the paper's "SA").
- text: MiniLM token features (B, L, 384) -> Linear -> ``[μ, logσ², w_1 … w_L]`` -> transformer.
- decoder: per-frame sinusoidal queries cross-attend to the latent z and predict the clean motion, for the
  reconstruction loss (TMR's representation loss; x_0 is the target even when the encoder saw x_t).

Inference embeds with μ. ``score = cos(z_motion, z_text)/2 + 0.5`` lies in [0, 1] and is differentiable in
the motion input, which is what reward-gradient guidance needs. Step indices ``t`` are indices in the
generator's 1000-step training schedule (0 = clean for the reward model), so MDM and DiP (respaced
schedules map back to training indices) share one reward model.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from trustmotion.errors import TrustmotionError
from trustmotion.models.attention import DecoderBlock, EncoderBlock
from trustmotion.models.embeddings import PositionalEncoding, TimestepEmbedding, sinusoidal

BUNDLE_NAME = "reward.safetensors"


@dataclass
class RewardConfig:
    motion_dim: int = 263
    text_dim: int = 384  # MiniLM token features
    latent_dim: int = 256
    layers: int = 4  # per encoder
    decoder_layers: int = 4
    heads: int = 4
    ff_size: int = 1024
    dropout: float = 0.1
    max_frames: int = 200
    frames_per_token: int = 1  # >1 groups consecutive frames into one token (less compute on CPU)
    max_text_tokens: int = 64
    step_aware: bool = True
    skip: bool = False  # long skip connections (MLD's SkipTransformer, as ReAlign uses)
    num_train_steps: int = 1000  # the generator's training schedule that t indexes

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> RewardConfig:
        unknown = sorted(set(values) - {f.name for f in fields(cls)})
        if unknown:
            raise TrustmotionError(f"reward model config: unknown key(s) {', '.join(unknown)}")
        return cls(**values)


class _Stack(nn.Module):
    """Pre-norm encoder blocks, optionally with U-Net-style long skips (first half -> mirrored second half)."""

    def __init__(self, cfg: RewardConfig) -> None:
        super().__init__()
        d = cfg.latent_dim
        self.blocks = nn.ModuleList(
            EncoderBlock(d, cfg.heads, cfg.ff_size, cfg.dropout, norm_first=True) for _ in range(cfg.layers)
        )
        n_skip = cfg.layers // 2 if cfg.skip else 0
        self.fuse = nn.ModuleList(nn.Linear(2 * d, d) for _ in range(n_skip))
        self.norm = nn.LayerNorm(d)

    def forward(self, x: Tensor, key_mask: Tensor) -> Tensor:
        n, n_skip = len(self.blocks), len(self.fuse)
        saved: list[Tensor] = []
        for i, block in enumerate(self.blocks):
            if n_skip and i >= n - n_skip:
                x = self.fuse[i - (n - n_skip)](torch.cat([x, saved.pop()], dim=-1))
            x = block(x, key_mask=key_mask)
            if i < n_skip:
                saved.append(x)
        return self.norm(x)


class _Decoder(nn.Module):
    """Frame queries (sinusoidal positions) attend to each other and to the latent z; -> 263-d frames."""

    def __init__(self, cfg: RewardConfig) -> None:
        super().__init__()
        d = cfg.latent_dim
        self.latent_in = nn.Linear(d, d)
        self.p = cfg.frames_per_token
        n_tokens = -(-cfg.max_frames // self.p)
        self.register_buffer("queries", sinusoidal(torch.arange(n_tokens), d), persistent=False)
        self.blocks = nn.ModuleList(
            DecoderBlock(d, cfg.heads, cfg.ff_size, cfg.dropout, norm_first=True) for _ in range(cfg.decoder_layers)
        )
        self.norm = nn.LayerNorm(d)
        self.out = nn.Linear(d, cfg.motion_dim * self.p)

    def forward(self, z: Tensor, mask: Tensor) -> Tensor:
        b, n_frames = mask.shape
        token_mask = mask[:, :: self.p]
        n = token_mask.shape[1]
        memory = self.latent_in(z)[:, None, :]  # (B, 1, d)
        x = self.queries[:n].unsqueeze(0).expand(b, n, -1).to(z.dtype)
        for block in self.blocks:
            x = block(x, block.cross_attn.key_values(memory), None, self_mask=token_mask)
        frames = self.out(self.norm(x)).reshape(b, n * self.p, -1)[:, :n_frames]
        return frames * mask.unsqueeze(-1).to(frames.dtype)


@dataclass
class Distribution:
    mu: Tensor  # (B, d)
    logvar: Tensor  # (B, d)

    def sample(self) -> Tensor:
        return self.mu + torch.randn_like(self.mu) * (0.5 * self.logvar).exp()


def as_mask(lengths_or_mask: Tensor | Sequence[int], n_frames: int, device: torch.device) -> Tensor:
    """(B, T) bool, True on real frames, from a mask or from per-sample lengths."""
    m = torch.as_tensor(lengths_or_mask, device=device)
    if m.dtype == torch.bool:
        if m.ndim != 2 or m.shape[1] != n_frames:
            raise TrustmotionError(f"motion mask must be (B, {n_frames}), got {tuple(m.shape)}")
        return m
    if m.ndim != 1:
        raise TrustmotionError(f"lengths must be a 1-D sequence of frame counts, got shape {tuple(m.shape)}")
    if (m < 1).any() or (m > n_frames).any():
        raise TrustmotionError(f"lengths must lie in 1..{n_frames}")
    return torch.arange(n_frames, device=device)[None, :] < m[:, None]


def group_frames(x: Tensor, mask: Tensor, p: int) -> tuple[Tensor, Tensor]:
    """(B, T, D) -> (B, ceil(T/p), p·D) by concatenating p consecutive frames; a token is real when its
    first frame is (masks are prefixes: padding comes last)."""
    if p == 1:
        return x, mask
    b, n, d = x.shape
    pad = (-n) % p
    if pad:
        x = torch.cat([x, x.new_zeros(b, pad, d)], dim=1)
    return x.reshape(b, (n + pad) // p, p * d), mask[:, ::p]


class RewardModel(nn.Module):
    def __init__(self, cfg: RewardConfig | None = None, mean: Sequence[float] | None = None,
                 std: Sequence[float] | None = None) -> None:  # fmt: skip
        super().__init__()
        cfg = cfg or RewardConfig()
        if cfg.latent_dim % cfg.heads:
            raise TrustmotionError(f"latent_dim {cfg.latent_dim} is not divisible by heads {cfg.heads}")
        self.cfg = cfg
        d = cfg.latent_dim
        self.motion_in = nn.Linear(cfg.motion_dim * cfg.frames_per_token, d)
        self.text_in = nn.Linear(cfg.text_dim, d)
        # learned distribution tokens (μ, log σ²) for each branch
        self.motion_dist_tokens = nn.Parameter(torch.randn(2, d) * 0.02)
        self.text_dist_tokens = nn.Parameter(torch.randn(2, d) * 0.02)
        self.timestep = TimestepEmbedding(d) if cfg.step_aware else None
        extra = 3 if cfg.step_aware else 2
        self.motion_pos = PositionalEncoding(d, -(-cfg.max_frames // cfg.frames_per_token) + extra, cfg.dropout)
        self.text_pos = PositionalEncoding(d, cfg.max_text_tokens + 2, cfg.dropout)
        self.motion_encoder = _Stack(cfg)
        self.text_encoder = _Stack(cfg)
        self.decoder = _Decoder(cfg)
        # the corpus statistics the motion inputs are normalised with (kept in the bundle's JSON config)
        self.mean = None if mean is None else torch.as_tensor(mean, dtype=torch.float32)
        self.std = None if std is None else torch.as_tensor(std, dtype=torch.float32)

    @property
    def device(self) -> torch.device:
        return self.motion_in.weight.device

    # ------------------------------------------------------------------ encoders
    def encode_motion(self, x: Tensor, mask: Tensor, t: Tensor | int | None = None) -> Distribution:
        """x (B, T, 263) normalised (clean or noised), mask (B, T) bool, t (B,) step indices (0 = clean)."""
        b, n, _ = x.shape
        if n > self.cfg.max_frames:
            raise TrustmotionError(f"motion of {n} frames exceeds the reward model's max_frames {self.cfg.max_frames}")
        x, mask = group_frames(x * mask.unsqueeze(-1).to(x.dtype), mask, self.cfg.frames_per_token)
        n = x.shape[1]
        tokens = [self.motion_dist_tokens.unsqueeze(0).expand(b, -1, -1).to(x.dtype)]
        if self.timestep is not None:
            steps = torch.zeros(b, device=x.device) if t is None else torch.as_tensor(t, device=x.device)
            steps = steps.reshape(-1).expand(b) if steps.numel() == 1 else steps.reshape(b)
            tokens.append(self.timestep(steps.float()).unsqueeze(1).to(x.dtype))
        tokens.append(self.motion_in(x))
        seq = self.motion_pos(torch.cat(tokens, dim=1))
        key_mask = torch.cat([mask.new_ones(b, seq.shape[1] - n), mask], dim=1)
        out = self.motion_encoder(seq, key_mask)
        return Distribution(out[:, 0], out[:, 1])

    def encode_text(self, tokens: Tensor, mask: Tensor) -> Distribution:
        """MiniLM token features (B, L, 384) with their mask (B, L) bool."""
        b, n, _ = tokens.shape
        if n > self.cfg.max_text_tokens:
            tokens, mask = tokens[:, : self.cfg.max_text_tokens], mask[:, : self.cfg.max_text_tokens]
        dist = self.text_dist_tokens.unsqueeze(0).expand(b, -1, -1).to(tokens.dtype)
        seq = self.text_pos(torch.cat([dist, self.text_in(tokens)], dim=1))
        key_mask = torch.cat([mask.new_ones(b, 2), mask.bool()], dim=1)
        out = self.text_encoder(seq, key_mask)
        return Distribution(out[:, 0], out[:, 1])

    def decode(self, z: Tensor, mask: Tensor) -> Tensor:
        return self.decoder(z, mask)

    # ------------------------------------------------------------------ public API
    def _text_encoding(self, texts: Any) -> tuple[Tensor, Tensor]:
        if isinstance(texts, str):
            texts = [texts]
        if isinstance(texts, Sequence):
            from trustmotion.text.encoder import load_text_encoder

            texts = load_text_encoder().encode(list(texts))
        tokens, mask = getattr(texts, "tokens", None), getattr(texts, "mask", None)
        if tokens is None or mask is None:
            raise TrustmotionError("text_embed: pass a list of captions or a TextEncoding (tokens, mask)")
        return tokens.to(self.device, torch.float32), mask.to(self.device).bool()

    def text_embed(self, texts: Sequence[str] | Any) -> Tensor:
        """(B, latent) text embeddings (μ) from captions or a ``TextEncoding``."""
        return self.encode_text(*self._text_encoding(texts)).mu

    def motion_embed(self, x_t: Tensor, lengths_or_mask: Tensor | Sequence[int] | None = None,
                     t: Tensor | int | None = None) -> Tensor:  # fmt: skip
        """(B, latent) motion embeddings (μ) of normalised (noisy) motion; ``t`` is ignored without step awareness."""
        if x_t.ndim != 3 or x_t.shape[-1] != self.cfg.motion_dim:
            raise TrustmotionError(f"motion must be (B, T, {self.cfg.motion_dim}), got {tuple(x_t.shape)}")
        b, n, _ = x_t.shape
        mask = (torch.ones(b, n, dtype=torch.bool, device=x_t.device) if lengths_or_mask is None
                else as_mask(lengths_or_mask, n, x_t.device))  # fmt: skip
        return self.encode_motion(x_t, mask, t).mu

    def score(self, x_t: Tensor, mask: Tensor | Sequence[int] | None, t: Tensor | int | None,
              texts: Sequence[str] | Any) -> Tensor:  # fmt: skip
        """(B,) alignment cos/2 + 0.5 in [0, 1]; differentiable w.r.t. ``x_t``."""
        zm = self.motion_embed(x_t, mask, t)
        zt = self.text_embed(texts)
        if zt.shape[0] != zm.shape[0]:
            raise TrustmotionError(f"score: {zm.shape[0]} motions but {zt.shape[0]} texts")
        return similarity_to_score(F.cosine_similarity(zm, zt, dim=-1))

    def normalise(self, features: Tensor) -> Tensor:
        """Raw 263-d features -> the normalised space the model was trained in."""
        if self.mean is None or self.std is None:
            raise TrustmotionError("this reward model carries no normalisation statistics")
        return (features - self.mean.to(features)) / self.std.to(features)

    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters())


def similarity_to_score(cos: Tensor) -> Tensor:
    """Cosine in [-1, 1] -> score in [0, 1] (TMR's scale)."""
    return (cos / 2 + 0.5).clamp(0.0, 1.0)


# ---------------------------------------------------------------------- building and loading
def build_reward_model(config: dict[str, Any]) -> RewardModel:
    """A fresh model from a full config (``model`` section plus optional ``normalisation``)."""
    norm = config.get("normalisation") or {}
    return RewardModel(RewardConfig.from_dict(dict(config.get("model", {}))), norm.get("mean"), norm.get("std"))


def load_reward_config(name_or_path: str | Path) -> dict[str, Any]:
    """A YAML config by name (``default`` -> the package's configs/reward/default.yaml) or path."""
    import yaml

    from trustmotion.paths import config_path

    path = config_path("reward", name_or_path)
    if not path.is_file():
        raise TrustmotionError(f"reward config not found: {path}")
    with open(path) as fh:
        config = yaml.safe_load(fh) or {}
    if not isinstance(config, dict):
        raise TrustmotionError(f"{path}: a reward config must be a mapping with 'model' and 'train' sections")
    unknown = sorted(set(config) - {"model", "train", "losses", "normalisation", "data"})
    if unknown:
        raise TrustmotionError(f"{path}: unknown section(s) {', '.join(unknown)}")
    RewardConfig.from_dict(dict(config.get("model", {})))  # validate early
    return config


def full_model_config(model: RewardModel) -> dict[str, Any]:
    config: dict[str, Any] = {"model": asdict(model.cfg)}
    if model.mean is not None and model.std is not None:
        config["normalisation"] = {"mean": model.mean.tolist(), "std": model.std.tolist()}
    return config


def save_reward_model(model: RewardModel, path: str | Path, config: dict[str, Any] | None = None,
                      dtype: torch.dtype = torch.float16) -> Path:  # fmt: skip
    """One safetensors file (weights in ``dtype``) with the JSON config (and recipe) in its metadata."""
    from safetensors.torch import save_file

    config = {**(config or {}), **full_model_config(model)}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: (v.to(dtype) if v.is_floating_point() else v).detach().contiguous().cpu()
               for k, v in model.state_dict().items()}  # fmt: skip
    tmp = path.with_name(f".{path.name}.tmp")
    save_file(tensors, str(tmp), metadata={"config": json.dumps(config), "kind": "trustmotion-reward"})
    tmp.replace(path)
    return path


def load_reward_model(path: str | Path, use_ema: bool = True) -> tuple[RewardModel, dict[str, Any]]:
    """A float32 model in eval mode, from a bundle file, a checkpoint folder or a training run folder."""
    from trustmotion.models.weights import read_weights

    path = Path(path)
    if path.is_dir() and (path / BUNDLE_NAME).is_file():
        path = path / BUNDLE_NAME
    config, weights, _ = read_weights(path, use_ema=use_ema, what="reward model")
    model = build_reward_model(config)
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in weights.items()})
    return model.eval(), config
