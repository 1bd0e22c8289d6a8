"""Model files on disk, as safetensors + JSON, written atomically; never pickle (torch.load is not used).

A training checkpoint is a folder ``<run>/checkpoints/step_XXXXXXXX/`` holding
``model.safetensors`` (raw weights), ``ema.safetensors`` (EMA weights), ``optimizer.safetensors``
(AdamW moments, plus the torch RNG state) and ``state.json`` (step, config, optimiser hyper-parameters).
``train.checkpoint`` writes them; this module reads them, so that loading a model needs nothing of training.

An exported model is one ``.safetensors`` file whose metadata holds the JSON config, so the file alone
rebuilds the network (``load_model``).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, safe_open, save_file
from torch import nn

from trustmotion.errors import TrustmotionError

STATE_FILES = ("model.safetensors", "ema.safetensors", "optimizer.safetensors", "state.json")


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so a reader sees the old file or the new one, never a part (temp + rename)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_save_tensors(tensors: dict[str, torch.Tensor], path: Path, metadata: dict[str, str] | None = None) -> None:
    """Save ``tensors`` as a safetensors file at ``path`` atomically (temp + rename)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, tmp, metadata=metadata)
    os.replace(tmp, path)


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The newest complete checkpoint folder of a run, or None."""
    root = Path(run_dir) / "checkpoints"
    pointer = root / "latest.json"
    if pointer.is_file():
        path = root / json.loads(pointer.read_text())["path"]
        if all((path / f).is_file() for f in STATE_FILES):
            return path
    complete = [p for p in sorted(root.glob("step_*")) if all((p / f).is_file() for f in STATE_FILES)]
    return complete[-1] if complete else None


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Everything in a checkpoint folder: ``state`` (JSON), ``model``, ``ema``, ``optimizer`` tensors."""
    path = Path(path)
    missing = [f for f in STATE_FILES if not (path / f).is_file()]
    if missing:
        raise TrustmotionError(f"{path}: not a complete checkpoint (missing {', '.join(missing)})")
    return {
        "state": json.loads((path / "state.json").read_text()),
        "model": load_file(path / "model.safetensors"),
        "ema": load_file(path / "ema.safetensors"),
        "optimizer": load_file(path / "optimizer.safetensors"),
    }


def export_model(
    checkpoint: str | Path, out_path: str | Path, *, use_ema: bool = True, dtype: torch.dtype = torch.float16
) -> Path:
    """One shippable file: the (EMA) weights in ``dtype`` with the config in the safetensors metadata."""
    ckpt = load_checkpoint(checkpoint)
    weights = ckpt["ema" if use_ema else "model"]
    tensors = {k: (v.to(dtype) if v.is_floating_point() else v) for k, v in weights.items()}
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"config": json.dumps(ckpt["state"]["config"]), "step": str(ckpt["state"]["step"]),
            "weights": "ema" if use_ema else "raw"}
    atomic_save_tensors(tensors, out, metadata=meta)
    return out


def read_safetensors(path: str | Path, what: str = "file") -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """(tensors, metadata) of a safetensors file; a missing or unreadable file is a one-line error naming ``what``."""
    path = Path(path)
    if not path.is_file():
        raise TrustmotionError(f"{what} not found: {path}")
    try:
        with safe_open(str(path), framework="pt") as fh:
            meta = fh.metadata() or {}
            tensors = {k: fh.get_tensor(k) for k in fh.keys()}  # noqa: SIM118 - safe_open has no iterator
    except Exception as exc:  # safetensors raises its own error types for foreign or broken files
        raise TrustmotionError(f"{path}: not a readable safetensors file ({exc})") from exc
    return tensors, meta


def read_weights(
    path: str | Path, *, use_ema: bool = True, what: str = "trustmotion model"
) -> tuple[dict[str, Any], dict[str, torch.Tensor], dict[str, str]]:
    """(config, weights, file metadata) from an exported safetensors file (config in its metadata), a
    checkpoint folder or a training run folder (its latest complete checkpoint). ``what`` names the
    expected kind in error messages."""
    path = Path(path)
    if path.is_dir() and not (path / "state.json").is_file() and (path / "checkpoints").is_dir():
        found = latest_checkpoint(path)
        if found is None:
            raise TrustmotionError(f"{path}: training run has no complete checkpoint")
        path = found
    if path.is_dir():
        ckpt = load_checkpoint(path)
        return ckpt["state"]["config"], ckpt["ema" if use_ema else "model"], {"step": str(ckpt["state"]["step"])}
    weights, meta = read_safetensors(path, what)
    if "config" not in meta:
        raise TrustmotionError(f"{path}: safetensors file has no 'config' metadata (not a {what})")
    return json.loads(meta["config"]), weights, meta


def load_model(path: str | Path, *, use_ema: bool = True) -> tuple[nn.Module, dict[str, Any]]:
    """A float32 model in eval mode and its config, from an exported file or a checkpoint folder."""
    from trustmotion.models.build import build_model

    config, weights, _ = read_weights(path, use_ema=use_ema)
    model = build_model(config)
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in weights.items()})
    return model.eval(), config
