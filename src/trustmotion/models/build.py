"""Model configs -> models, and models -> denoiser callables for the samplers.

A config is a dict (one YAML file under configs/models/, also stored inside every checkpoint) with
sections ``model`` (``arch: mdm|dip`` plus the constructor's arguments), ``diffusion`` (training steps,
sampler, sampling steps, guidance) and ``train`` (training defaults). The ``model`` section alone
rebuilds the network.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from trustmotion.errors import TrustmotionError
from trustmotion.models.dip import DiP
from trustmotion.models.mdm import MDM
from trustmotion.paths import REPO_ROOT

CONFIG_DIR = REPO_ROOT / "configs" / "models"
ARCHS: dict[str, type[nn.Module]] = {"mdm": MDM, "dip": DiP}
DIFFUSION_DEFAULTS = {"num_steps": 1000, "schedule": "cosine", "sampler": "ddpm", "sample_steps": 50,
                      "guidance": 2.5, "cond_drop": 0.1}


def load_config(name_or_path: str | Path) -> dict[str, Any]:
    """A config by name (``dip_default`` -> configs/models/dip_default.yaml) or by path."""
    import yaml

    path = Path(name_or_path)
    if not path.suffix:
        path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml")) if CONFIG_DIR.is_dir() else []
        raise TrustmotionError(f"model config {name_or_path!r} not found (known: {', '.join(known) or 'none'})")
    with open(path) as fh:
        config = yaml.safe_load(fh)
    if not isinstance(config, dict) or "model" not in config:
        raise TrustmotionError(f"{path}: a model config needs a 'model' section")
    return normalise_config(config)


def normalise_config(config: dict[str, Any]) -> dict[str, Any]:
    """Fill the diffusion defaults and check the architecture name."""
    model = dict(config["model"])
    arch = model.get("arch")
    if arch not in ARCHS:
        raise TrustmotionError(f"model.arch must be one of {sorted(ARCHS)}, got {arch!r}")
    return {**config, "model": model, "diffusion": {**DIFFUSION_DEFAULTS, **config.get("diffusion", {})},
            "train": dict(config.get("train", {}))}


def build_model(config: dict[str, Any]) -> nn.Module:
    """The network of a config (full config or just its ``model`` section), freshly initialised."""
    section = dict(config.get("model", config))
    arch = section.pop("arch", None)
    if arch not in ARCHS:
        raise TrustmotionError(f"model.arch must be one of {sorted(ARCHS)}, got {arch!r}")
    try:
        return ARCHS[arch](**section)
    except TypeError as exc:
        raise TrustmotionError(f"model config for {arch}: {exc}") from exc


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


class ModelDenoiser:
    """``denoise(x_t, t, cond) -> x0_hat`` over a model, run in eval mode (the model's mode is restored).

    ``cache_text``: when the model has ``prepare`` (DiP), the text memory is computed once per ``cond``
    object (samplers pass the same dict every step) instead of once per step.
    ``autocast_dtype``: e.g. torch.bfloat16 runs the forward under CPU/GPU autocast; output is float32.
    """

    def __init__(self, model: nn.Module, cache_text: bool = True, autocast_dtype: torch.dtype | None = None):
        self.model = model
        self.cache_text = cache_text and hasattr(model, "prepare")
        self.autocast_dtype = autocast_dtype
        self._source: Any = None
        self._prepared: Any = None

    def _autocast(self, x: Tensor):  # noqa: ANN202
        if self.autocast_dtype is None:
            return contextlib.nullcontext()
        return torch.autocast(device_type=x.device.type, dtype=self.autocast_dtype)

    def __call__(self, x: Tensor, t: Tensor, cond: dict[str, Any]) -> Tensor:
        was_training = self.model.training
        self.model.eval()  # sampling never uses dropout; the caller's mode is restored after
        try:
            with self._autocast(x):
                if self.cache_text:
                    if cond is not self._source:
                        self._source, self._prepared = cond, self.model.prepare(cond)
                    cond = self._prepared
                return self.model(x, t, cond).float()
        finally:
            self.model.train(was_training)


def as_denoiser(model: nn.Module, *, cache_text: bool = True, autocast_dtype: torch.dtype | None = None):
    """The sampler-facing callable of a model (see ModelDenoiser)."""
    return ModelDenoiser(model, cache_text=cache_text, autocast_dtype=autocast_dtype)
