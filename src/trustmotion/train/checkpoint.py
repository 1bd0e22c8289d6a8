"""Checkpoints as safetensors + JSON, written atomically; never pickle (torch.load is not used).

Writing training checkpoints (the reading side, and exported model files, are ``models.weights``).
A training checkpoint is a folder ``<run>/checkpoints/step_XXXXXXXX/`` holding
``model.safetensors`` (raw weights), ``ema.safetensors`` (EMA weights), ``optimizer.safetensors``
(AdamW moments, plus the torch RNG state) and ``state.json`` (step, config, optimiser hyper-parameters).
The folder is filled under a temporary name and renamed into place (atomic on POSIX), then
``latest.json`` is replaced atomically; a kill at any moment leaves the previous checkpoint usable.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import torch
from torch import nn

from trustmotion.models.weights import atomic_save_tensors, atomic_write_text


def _unwrap(model: nn.Module) -> nn.Module:
    return getattr(model, "module", model)  # DistributedDataParallel


def optimizer_tensors(optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Split an optimiser state_dict into flat tensors and a JSON-able remainder."""
    sd = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, st in sd["state"].items():
        for key, value in st.items():
            if isinstance(value, torch.Tensor):
                tensors[f"state.{pid}.{key}"] = value.clone()
            else:
                scalars.setdefault(str(pid), {})[key] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def optimizer_state_from(tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> dict[str, Any]:
    state: dict[int, dict[str, Any]] = {}
    for name, value in tensors.items():
        if not name.startswith("state."):
            continue
        _, pid, key = name.split(".", 2)
        state.setdefault(int(pid), {})[key] = value
    for pid, extra in meta.get("scalars", {}).items():
        state.setdefault(int(pid), {}).update(extra)
    return {"state": state, "param_groups": meta["param_groups"]}


def save_checkpoint(
    run_dir: str | Path,
    step: int,
    model: nn.Module,
    ema: Any,
    optimizer: torch.optim.Optimizer,
    config: dict[str, Any],
    extra: dict[str, Any] | None = None,
    keep: int = 2,
) -> Path:
    """Write checkpoint ``step`` atomically; keep the newest ``keep`` checkpoints. Returns its folder."""
    root = Path(run_dir) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step_{step:08d}"
    tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{final.name}.", suffix=".tmp"))
    try:
        atomic_save_tensors(_unwrap(model).state_dict(), tmp / "model.safetensors")
        atomic_save_tensors(ema.state_dict(), tmp / "ema.safetensors")
        opt_tensors, opt_meta = optimizer_tensors(optimizer)
        opt_tensors["rng.torch"] = torch.get_rng_state()
        atomic_save_tensors(opt_tensors, tmp / "optimizer.safetensors")
        state = {"step": step, "config": config, "optimizer": opt_meta,
                 "ema_updates": ema.num_updates, "extra": extra or {}}
        atomic_write_text(tmp / "state.json", json.dumps(state, indent=1))
        if final.exists():  # a re-run of the same step replaces it
            shutil.rmtree(final)
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    atomic_write_text(root / "latest.json", json.dumps({"step": step, "path": final.name}))
    old = sorted(p for p in root.glob("step_*") if p.is_dir() and p != final)
    for p in old[: max(0, len(old) - (keep - 1))]:
        shutil.rmtree(p, ignore_errors=True)
    return final


def restore(ckpt: dict[str, Any], model: nn.Module, ema: Any, optimizer: torch.optim.Optimizer) -> int:
    """Load a ``load_checkpoint`` result into live objects (and the torch RNG); returns the step."""
    _unwrap(model).load_state_dict(ckpt["model"])
    ema.load_state_dict(ckpt["ema"], ckpt["state"]["ema_updates"])
    optimizer.load_state_dict(optimizer_state_from(ckpt["optimizer"], ckpt["state"]["optimizer"]))
    if "rng.torch" in ckpt["optimizer"]:
        torch.set_rng_state(ckpt["optimizer"]["rng.torch"])
    return int(ckpt["state"]["step"])


