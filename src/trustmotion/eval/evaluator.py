"""The evaluator ("judge"): a text encoder and a motion encoder into one 512-d space, HumanML3D-evaluator style.

Text: GloVe word vector + Linear(15→word_dim) of the POS one-hot, Linear→hidden, bidirectional GRU over the
true caption length; the two final hidden states → MLP → 512. Motion: the first 259 feature dims (contacts
are left out, as in HumanML3D), two Conv1d(kernel 4, stride 2) blocks (T → T/4), Linear, bidirectional GRU over
length/4 steps, final states → MLP → 512. Both embeddings are scaled onto a sphere of radius 10/√2 (so
orthogonal embeddings lie 10 apart, the original margin): with the InfoNCE training loss, Euclidean distance
is then a monotone function of cosine similarity and its scale cannot drift with training length.
Widths are smaller than the original's (300-d GloVe, 512/1024) so that it trains on a CPU and its
checkpoint stays well under 15 MB (default: 1.8M parameters, 7.3 MB). One fix over the original: the first
convolution's outputs past a clip's end are zeroed, so batch padding cannot leak into the embedding.

It shares nothing with the generators (they use MiniLM), so a generator cannot be tuned to its judge.
Normalisation statistics are its own, computed on the train split and stored in the checkpoint; callers
always pass un-normalised features (evaluating under the wrong statistics is a known reproduction pitfall).

Checkpoints are safetensors (never pickle): tensors plus the JSON config in the file's metadata; a JSON
sidecar ``<name>.json`` repeats the config and the training recipe for people.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence

from trustmotion.errors import TrustmotionError
from trustmotion.eval.glove import GLOVE_DIM, MAX_TOKENS, N_POS, TextVectorizer

N_FEATURES = 263
MOTION_DIMS = 259  # everything but the 4 foot contacts

# HumanML3D feature groups: each group's std is replaced by the group's mean std
FEATURE_GROUPS = ((0, 1), (1, 3), (3, 4), (4, 67), (67, 193), (193, 259), (259, 263))
BIASED_GROUPS = ((0, 1), (1, 3), (3, 4), (259, 263))  # root and contacts: std divided by feat_bias


@dataclass
class EvaluatorConfig:
    word_dim: int = GLOVE_DIM
    pos_dim: int = N_POS
    text_hidden: int = 192
    motion_conv: int = 256
    motion_hidden: int = 192
    embed_dim: int = 512
    motion_dims: int = MOTION_DIMS
    max_tokens: int = MAX_TOKENS
    unit_length: int = 4  # the two stride-2 convolutions divide time by 4
    max_frames: int = 196
    dropout: float = 0.2
    feat_bias: float = 5.0
    # embeddings lie on a sphere of this radius (None: unconstrained, for the margin loss); 10/√2 puts
    # orthogonal embeddings 10 apart, the original evaluator's margin
    embed_radius: float | None = 10 / 2**0.5

    @classmethod
    def from_dict(cls, d: dict) -> EvaluatorConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise TrustmotionError(f"evaluator config: unknown keys {sorted(unknown)}")
        return cls(**d)


def evaluator_statistics(
    features: Sequence[np.ndarray], feat_bias: float = 5.0
) -> tuple[np.ndarray, np.ndarray]:
    """Evaluator-variant statistics (``t2m_mean/std`` style) from un-normalised (T, 263) clips.

    Per-dim mean; per-group mean std (HumanML3D's groups); std of dims 0:4 and 259:263 divided by
    ``feat_bias`` so that root motion and contacts weigh more. A group with zero spread gets std 1.
    """
    if not features:
        raise TrustmotionError("evaluator statistics: no motions given")
    allf = np.concatenate([np.asarray(f, dtype=np.float64) for f in features], axis=0)
    if allf.shape[1] != N_FEATURES:
        raise TrustmotionError(f"evaluator statistics: expected 263 feature dims, got {allf.shape[1]}")
    mean = allf.mean(axis=0)
    raw = allf.std(axis=0)
    std = np.empty_like(raw)
    for a, b in FEATURE_GROUPS:
        g = raw[a:b].mean()
        std[a:b] = g if g > 1e-8 else 1.0
    for a, b in BIASED_GROUPS:
        std[a:b] /= feat_bias
    return mean.astype(np.float32), std.astype(np.float32)


def _head(inp: int, hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inp, hidden), nn.LayerNorm(hidden), nn.LeakyReLU(0.2), nn.Linear(hidden, out))


def _to_sphere(h: torch.Tensor, radius: float | None) -> torch.Tensor:
    return h if radius is None else radius * nn.functional.normalize(h, dim=-1)


def _last_states(gru: nn.GRU, x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
    packed = pack_padded_sequence(x, lengths.cpu(), batch_first=True, enforce_sorted=False)
    _, h = gru(packed)  # (2, B, H): forward state at the true end, backward state at step 0
    return torch.cat([h[0], h[1]], dim=-1)


class TextEncoder(nn.Module):
    def __init__(self, cfg: EvaluatorConfig):
        super().__init__()
        self.pos_emb = nn.Linear(cfg.pos_dim, cfg.word_dim)
        self.input_emb = nn.Linear(cfg.word_dim, cfg.text_hidden)
        self.gru = nn.GRU(cfg.text_hidden, cfg.text_hidden, batch_first=True, bidirectional=True)
        self.out = _head(2 * cfg.text_hidden, cfg.text_hidden, cfg.embed_dim)
        self.radius = cfg.embed_radius

    def forward(self, words: torch.Tensor, pos: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        x = self.input_emb(words + self.pos_emb(pos))
        return _to_sphere(self.out(_last_states(self.gru, x, lengths)), self.radius)


class MotionEncoder(nn.Module):
    def __init__(self, cfg: EvaluatorConfig):
        super().__init__()
        self.motion_dims = cfg.motion_dims
        self.unit_length = cfg.unit_length
        c = cfg.motion_conv
        self.conv1 = nn.Sequential(nn.Conv1d(cfg.motion_dims, c, 4, 2, 1), nn.Dropout(cfg.dropout),
                                   nn.LeakyReLU(0.2))  # fmt: skip
        self.conv2 = nn.Sequential(nn.Conv1d(c, c, 4, 2, 1), nn.Dropout(cfg.dropout), nn.LeakyReLU(0.2))
        self.input_emb = nn.Linear(c, cfg.motion_hidden)
        self.gru = nn.GRU(cfg.motion_hidden, cfg.motion_hidden, batch_first=True, bidirectional=True)
        self.out = _head(2 * cfg.motion_hidden, cfg.motion_hidden, cfg.embed_dim)
        self.radius = cfg.embed_radius

    def forward(self, motion: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """motion: (B, T, 263) normalised, T a multiple of 4; lengths: frames (multiples of 4)."""
        h = self.conv1(motion[..., : self.motion_dims].transpose(1, 2))
        # zero the first block's outputs past each clip's end, so that batch padding cannot reach the
        # second block's last window (the original evaluator lets it leak in)
        half = torch.arange(h.shape[-1], device=h.device)[None, :] < (lengths[:, None] // 2)
        x = self.conv2(h * half[:, None, :].to(h.dtype)).transpose(1, 2)
        steps = torch.clamp(lengths // self.unit_length, min=1)
        return _to_sphere(self.out(_last_states(self.gru, self.input_emb(x), steps)), self.radius)


class Evaluator(nn.Module):
    """Both encoders plus the evaluator's own normalisation statistics."""

    def __init__(self, cfg: EvaluatorConfig | None = None, mean: np.ndarray | None = None,
                 std: np.ndarray | None = None):  # fmt: skip
        super().__init__()
        self.cfg = cfg or EvaluatorConfig()
        self.text_encoder = TextEncoder(self.cfg)
        self.motion_encoder = MotionEncoder(self.cfg)
        m = np.zeros(N_FEATURES, np.float32) if mean is None else mean
        s = np.ones(N_FEATURES, np.float32) if std is None else std
        self.register_buffer("mean", torch.as_tensor(np.asarray(m, np.float32)))
        self.register_buffer("std", torch.as_tensor(np.asarray(s, np.float32)))
        self._vectorizer: TextVectorizer | None = None

    @property
    def vectorizer(self) -> TextVectorizer:
        if self._vectorizer is None:
            self._vectorizer = TextVectorizer(max_tokens=self.cfg.max_tokens)
        return self._vectorizer

    # ---- batching helpers (numpy in, tensors out) ----
    def crop_length(self, n: int) -> int:
        """Frames the motion encoder reads: a multiple of 4, at most max_frames."""
        u = self.cfg.unit_length
        return max(u, min(n, self.cfg.max_frames) // u * u)

    def motion_batch(self, motions: Sequence[np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
        """Un-normalised (T_i, 263) clips → normalised zero-padded (B, Tmax, 263) and lengths (B,)."""
        lengths = [self.crop_length(len(m)) for m in motions]
        out = torch.zeros(len(motions), max(lengths), N_FEATURES)
        for i, (m, n) in enumerate(zip(motions, lengths, strict=True)):
            arr = np.asarray(m, dtype=np.float32)
            if arr.ndim != 2 or arr.shape[1] != N_FEATURES:
                raise TrustmotionError(f"evaluator: motion {i} must be (T, 263), got {arr.shape}")
            arr = arr[:n]
            if len(arr) < n:  # shorter than one unit: repeat the last frame (rare: clips < 4 frames)
                arr = np.concatenate([arr, np.repeat(arr[-1:], n - len(arr), axis=0)])
            out[i, :n] = (torch.from_numpy(arr) - self.mean) / self.std
        return out, torch.tensor(lengths)

    def text_batch(self, token_lists: Sequence[Sequence[str]]) -> tuple[torch.Tensor, ...]:
        words, pos, lengths = self.vectorizer.batch(token_lists)
        return torch.from_numpy(words), torch.from_numpy(pos), torch.from_numpy(lengths)

    # ---- numpy-facing embedding (eval mode, no grad) ----
    @torch.no_grad()
    def embed_motions(self, motions: Sequence[np.ndarray], batch_size: int = 128) -> np.ndarray:
        was = self.training
        self.eval()
        out = []
        for i in range(0, len(motions), batch_size):
            x, n = self.motion_batch(motions[i : i + batch_size])
            out.append(self.motion_encoder(x, n).numpy())
        self.train(was)
        return np.concatenate(out) if out else np.zeros((0, self.cfg.embed_dim), np.float32)

    @torch.no_grad()
    def embed_texts(self, token_lists: Sequence[Sequence[str]], batch_size: int = 256) -> np.ndarray:
        was = self.training
        self.eval()
        out = []
        for i in range(0, len(token_lists), batch_size):
            out.append(self.text_encoder(*self.text_batch(token_lists[i : i + batch_size])).numpy())
        self.train(was)
        return np.concatenate(out) if out else np.zeros((0, self.cfg.embed_dim), np.float32)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def sidecar_path(path: str | Path) -> Path:
    return Path(path).with_suffix(".json")


def save_evaluator(model: Evaluator, path: str | Path, recipe: dict | None = None) -> Path:
    """Write ``path`` (safetensors: weights, mean, std; config in metadata) and the ``.json`` sidecar."""
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cfg = asdict(model.cfg)
    tensors = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    save_file(tensors, str(path), metadata={"format": "trustmotion-evaluator-1", "config": json.dumps(cfg)})
    side = {"format": "trustmotion-evaluator-1", "weights": path.name, "config": cfg,
            "parameters": parameter_count(model), **(recipe or {})}  # fmt: skip
    sidecar_path(path).write_text(json.dumps(side, indent=2, default=str) + "\n")
    return path


def load_evaluator(path: str | Path) -> Evaluator:
    from trustmotion.models.weights import read_safetensors

    path = Path(path)
    tensors, meta = read_safetensors(path, "evaluator checkpoint")
    if meta.get("format") != "trustmotion-evaluator-1" or "config" not in meta:
        raise TrustmotionError(f"{path}: not a trustmotion evaluator checkpoint (no evaluator metadata)")
    model = Evaluator(EvaluatorConfig.from_dict(json.loads(meta["config"])))
    missing, unexpected = model.load_state_dict(tensors, strict=False)
    if missing or unexpected:
        raise TrustmotionError(f"{path}: weights do not match the config (missing {missing[:3]}, "
                               f"unexpected {unexpected[:3]})")  # fmt: skip
    model.eval()
    return model
