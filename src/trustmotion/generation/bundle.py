"""Generator bundles: one safetensors file holds the network's weights, the corpus statistics it was trained
with (``stats.mean``, ``stats.std``) and a still standing frame for DiP's first prefix (``stats.rest_pose``,
normalised), with the model config and its training recipe in the metadata. The file alone rebuilds the
generator, so generation needs no corpus.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from trustmotion.errors import TrustmotionError
from trustmotion.paths import PACKAGE_DIR

BUNDLED = {"dip": "dip_default.safetensors", "mdm": "mdm_default.safetensors"}
CHECKPOINT_DIR = PACKAGE_DIR / "checkpoints"
STATS_PREFIX = "stats."
BUNDLE_FORMAT = "trustmotion-generator-1"


def standing_pose(samples: Sequence[Any], mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """A still standing frame (normalised): the first frame of the train sample that moves least at its
    start, with root and joint velocities set to zero and both feet in contact."""
    best, best_speed = None, math.inf
    for s in samples:
        f = np.asarray(s.features[:5], dtype=np.float64)
        speed = np.abs(f[:, 193:259]).mean() + np.abs(f[:, 0:3]).mean()
        if speed < best_speed:
            best, best_speed = f[0].copy(), speed
    if best is None:
        raise TrustmotionError("standing_pose: no samples")
    best[0:3] = 0.0
    best[193:259] = 0.0
    best[259:263] = 1.0
    return ((best - mean) / std).astype(np.float32)


def write_bundle(
    weights: dict[str, torch.Tensor], config: dict, mean: np.ndarray, std: np.ndarray, rest_pose: np.ndarray,
    out: str | Path, *, step: int = 0, recipe: dict | None = None, dtype: torch.dtype = torch.float16,
) -> Path:
    """Write a generator bundle (weights stored in ``dtype``, statistics in float32), atomically."""
    from trustmotion.models.weights import atomic_save_tensors

    tensors = {k: (v.to(dtype) if v.is_floating_point() else v) for k, v in weights.items()}
    for name, arr in (("mean", mean), ("std", std), ("rest_pose", rest_pose)):
        tensors[STATS_PREFIX + name] = torch.as_tensor(np.asarray(arr, dtype=np.float32))
    meta = {"format": BUNDLE_FORMAT, "config": json.dumps(config), "step": str(step),
            "recipe": json.dumps(recipe or {})}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_save_tensors(tensors, out, metadata=meta)
    out.chmod(0o644)  # a shipped file, readable by everyone (the temporary file was private)
    return out


def export_bundle(
    checkpoint: str | Path, corpus: str | Path, out: str | Path, *, recipe: dict | None = None,
    dtype: torch.dtype = torch.float16, sentence_only: bool = False,
) -> Path:
    """A shippable generator file from a training checkpoint (EMA weights) and its corpus statistics.
    ``sentence_only``: a DiP with the sentence slot is written to read that slot alone (``word_tokens: false``)."""
    from trustmotion.data.humanml3d import load_split, load_statistics
    from trustmotion.models.weights import read_weights

    config, weights, meta = read_weights(checkpoint)  # a run folder gives its latest checkpoint (EMA)
    if sentence_only:
        if not config["model"].get("sentence_token"):
            raise TrustmotionError(f"{checkpoint}: --sentence-only needs a DiP with the sentence slot "
                                   "(model config sentence_token: true)")
        config = {**config, "model": {**config["model"], "word_tokens": False}}
    mean, std = load_statistics(corpus)
    rest = standing_pose(load_split(corpus, "train"), mean, std)
    return write_bundle(weights, config, mean, std, rest, out, step=int(meta.get("step", 0)), recipe=recipe,
                        dtype=dtype)


def bundled_path(model: str) -> Path:
    """The bundled file for "dip"/"mdm", or ``model`` itself as a path."""
    if model in BUNDLED:
        path = CHECKPOINT_DIR / BUNDLED[model]
        if not path.is_file():
            raise TrustmotionError(
                f"bundled model '{model}' is not in this installation ({path} is missing); "
                "give the path of a generator .safetensors bundle instead"
            )
        return path
    path = Path(model)
    if not path.is_file():
        raise TrustmotionError(f"model not found: '{model}' (use dip, mdm or a .safetensors bundle path)")
    return path
