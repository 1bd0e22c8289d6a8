"""ReAlign's retrieval database (Eq. 7): reward-model embeddings of the training split's motions.

``x^c = argmax_{x in D_tr} R_φ(x, c)`` needs the embedding of every training motion; they are computed
once (clean motion, t = 0, the reward model's own normalisation) and cached on disk as a safetensors file
(the (N, d) embeddings) beside a JSON file (what they were computed from: the reward model's hash, the
corpus folder and split, the split file's hash, the sample ids). A cache entry whose JSON does not match
the request is rebuilt; nothing is ever unpickled.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from trustmotion.errors import TrustmotionError

INDEX_FORMAT = "trustmotion-realign-index-1"


@dataclass
class RetrievalIndex:
    """Unit-norm motion embeddings (N, d) of a corpus split, with the sample ids and a caption each."""

    embeddings: Tensor
    ids: list[str]
    captions: list[str]

    def __len__(self) -> int:
        return len(self.ids)

    def retrieve(self, z_text: Tensor) -> tuple[Tensor, Tensor]:
        """Eq. 7 per text: (indices (B,), reference embeddings (B, d)) of the best-matching training motion."""
        if z_text.ndim != 2 or z_text.shape[1] != self.embeddings.shape[1]:
            raise TrustmotionError(
                f"retrieval index holds {self.embeddings.shape[1]}-d embeddings, got text embeddings "
                f"of shape {tuple(z_text.shape)}"
            )
        bank = self.embeddings.to(z_text.device, z_text.dtype)
        best = (F.normalize(z_text, dim=-1) @ bank.T).argmax(dim=1)
        return best, bank[best]


def cache_dir() -> Path:
    """``$TRUSTMOTION_CACHE`` or ``~/.cache/trustmotion``."""
    env = os.environ.get("TRUSTMOTION_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "trustmotion"


def file_sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def weights_sha256(model: torch.nn.Module) -> str:
    """A hash of a model's weights (for models that come from no single file)."""
    digest = hashlib.sha256()
    for name, value in sorted(model.state_dict().items()):
        digest.update(name.encode())
        digest.update(value.detach().float().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


@torch.no_grad()
def embed_motions(model: Any, motions: Sequence[np.ndarray], batch_size: int = 64,
                  progress: bool = False) -> Tensor:  # fmt: skip
    """Unit-norm clean-motion embeddings (N, d) of un-normalised (T, 263) features (cropped to max_frames)."""
    if not motions:
        raise TrustmotionError("retrieval index: the corpus split has no motions")
    limit = int(model.cfg.max_frames)
    crops = [np.asarray(m[:limit], np.float32) for m in motions]
    order = np.argsort([len(m) for m in crops], kind="stable")  # similar lengths share a batch
    out = torch.zeros(len(crops), model.cfg.latent_dim)
    batches = range(0, len(crops), batch_size)
    if progress:
        from tqdm import tqdm

        batches = tqdm(batches, desc="realign index", unit="batch")
    was_training = model.training
    model.eval()
    for start in batches:
        idx = order[start : start + batch_size]
        lengths = torch.tensor([len(crops[i]) for i in idx])
        x = torch.zeros(len(idx), int(lengths.max()), crops[0].shape[1])
        for row, i in enumerate(idx):
            x[row, : len(crops[i])] = torch.from_numpy(crops[i])
        mask = torch.arange(x.shape[1])[None, :] < lengths[:, None]
        x = model.normalise(x.to(model.device)) * mask.to(model.device).unsqueeze(-1)
        out[torch.as_tensor(idx)] = model.motion_embed(x, mask.to(model.device), 0).float().cpu()
    model.train(was_training)
    return F.normalize(out, dim=-1)


def build_index(model: Any, samples: Sequence[Any], batch_size: int = 64, progress: bool = False) -> RetrievalIndex:
    """The index of ``samples`` (``.id``, ``.features`` un-normalised, ``.captions``)."""
    if model.mean is None or model.std is None:
        raise TrustmotionError("retrieval index: the reward model carries no normalisation statistics")
    emb = embed_motions(model, [s.features for s in samples], batch_size, progress)
    caps = [s.captions[0].split("#", 1)[0].strip() if s.captions else "" for s in samples]
    return RetrievalIndex(emb, [str(s.id) for s in samples], caps)


def _cache_paths(folder: Path, key: dict[str, Any]) -> tuple[Path, Path]:
    stem = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:20]
    return folder / f"realign-index-{stem}.safetensors", folder / f"realign-index-{stem}.json"


def _read_cached(tensors_path: Path, meta_path: Path, key: dict[str, Any]) -> RetrievalIndex | None:
    from safetensors.torch import load_file

    if not (tensors_path.is_file() and meta_path.is_file()):
        return None
    try:
        meta = json.loads(meta_path.read_text())
        emb = load_file(str(tensors_path))["embeddings"]
    except Exception:  # a torn or foreign cache entry is rebuilt, never trusted
        return None
    if meta.get("key") != key or emb.ndim != 2 or emb.shape[0] != len(meta.get("ids", [])):
        return None
    return RetrievalIndex(emb.float(), list(meta["ids"]), list(meta.get("captions", [""] * emb.shape[0])))


def _write_cache(index: RetrievalIndex, tensors_path: Path, meta_path: Path, key: dict[str, Any]) -> None:
    from safetensors.torch import save_file

    tensors_path.parent.mkdir(parents=True, exist_ok=True)
    tmp_t = tensors_path.with_name(f".{tensors_path.name}.{os.getpid()}.tmp")
    tmp_m = meta_path.with_name(f".{meta_path.name}.{os.getpid()}.tmp")
    save_file({"embeddings": index.embeddings.contiguous()}, str(tmp_t), metadata={"format": INDEX_FORMAT})
    tmp_m.write_text(json.dumps({"format": INDEX_FORMAT, "key": key, "ids": index.ids, "captions": index.captions}))
    tmp_t.replace(tensors_path)
    tmp_m.replace(meta_path)  # the JSON last: an entry counts only once both files are complete


def load_or_build_index(model: Any, corpus: str | Path, *, model_hash: str | None = None, split: str = "train",
                        folder: str | Path | None = None, progress: bool = False) -> RetrievalIndex:  # fmt: skip
    """The cached index of ``corpus``'s ``split`` for this reward model, built (and cached) when missing.

    ``model_hash`` identifies the reward model (the sha256 of its file; default: a hash of its weights);
    ``folder`` is the cache folder (default ``cache_dir()``).
    """
    from trustmotion.data.humanml3d import check_layout, load_split

    root = check_layout(corpus).resolve()
    split_file = root / f"{split}.txt"
    if not split_file.is_file():
        raise TrustmotionError(f"retrieval corpus {root}: no {split}.txt split file", param="reward_index_data")
    key = {"format": INDEX_FORMAT, "reward": model_hash or weights_sha256(model), "corpus": str(root),
           "split": split, "split_sha256": file_sha256(split_file), "max_frames": int(model.cfg.max_frames)}
    tensors_path, meta_path = _cache_paths(Path(folder) if folder is not None else cache_dir(), key)
    cached = _read_cached(tensors_path, meta_path, key)
    if cached is not None:
        return cached
    samples = load_split(root, split)
    if not samples:
        raise TrustmotionError(f"retrieval corpus {root}: the {split} split has no usable samples",
                               param="reward_index_data")
    index = build_index(model, samples, progress=progress)
    _write_cache(index, tensors_path, meta_path, key)
    return index


__all__ = ["RetrievalIndex", "build_index", "load_or_build_index", "embed_motions", "cache_dir", "file_sha256",
           "weights_sha256"]
