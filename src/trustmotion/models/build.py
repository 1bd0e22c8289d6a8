"""Model configs -> models, and models -> denoiser callables for the samplers.

A config is a dict (one YAML file under the package's configs/models/, also stored inside every checkpoint) with
sections ``model`` (``arch: mdm|dip`` plus the constructor's arguments), ``diffusion`` (training steps,
sampler, sampling steps, guidance) and ``train`` (training defaults). The ``model`` section alone
rebuilds the network.
"""

from __future__ import annotations

import contextlib
import copy
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from trustmotion.errors import TrustmotionError
from trustmotion.models.dip import DiP
from trustmotion.models.mdm import MDM
from trustmotion.paths import CONFIG_DIR as PACKAGE_CONFIGS
from trustmotion.paths import config_path

CONFIG_DIR = PACKAGE_CONFIGS / "models"
ARCHS: dict[str, type[nn.Module]] = {"mdm": MDM, "dip": DiP}
DIFFUSION_DEFAULTS = {"num_steps": 1000, "schedule": "cosine", "sampler": "ddpm", "sample_steps": 50,
                      "guidance": 2.5, "cond_drop": 0.1}


def load_config(name_or_path: str | Path) -> dict[str, Any]:
    """A config by name (``dip_default`` -> the package's configs/models/dip_default.yaml) or by path."""
    import yaml

    path = config_path("models", name_or_path)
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


PRECISIONS = ("fp32", "bf16-autocast", "bf16")


def _cast_cond(cond: dict[str, Any], dtype: torch.dtype) -> dict[str, Any]:
    return {k: (v.to(dtype) if isinstance(v, Tensor) and v.is_floating_point() else v) for k, v in cond.items()}


def bf16_inference_copy(model: nn.Module, pack_weights: bool = True, fuse: bool = False) -> nn.Module:
    """A bf16 copy of ``model`` for sampling, its linear weights pre-packed unless ``pack_weights`` is false
    (and GELU and residual sums fused into them with ``fuse``; models.packed)."""
    from trustmotion.models.packed import pack_linears

    out = copy.deepcopy(model).to(torch.bfloat16).eval()
    if pack_weights:
        pack_linears(out, fuse=fuse)
    return out


class ModelDenoiser:
    """``denoise(x_t, t, cond) -> x0_hat`` (float32) over a model, run in eval mode (its mode is restored).

    ``cache_text``: when the model has ``prepare`` (DiP), the text memory is computed once per ``cond``
    object (samplers pass the same dict every step) instead of once per step.
    ``precision``: ``fp32``; ``bf16-autocast`` (weights stay fp32, matmuls run in bf16 under autocast);
    ``bf16`` (a bf16 *copy* of the model, inputs cast to bf16: fastest on CPUs with AMX/AVX512-BF16, but
    later changes to the original model are not seen by this denoiser). ``pack_weights``: the bf16 copy's
    linear weights are pre-packed for oneDNN (models.packed; the same bf16 products, less time per call).
    """

    def __init__(self, model: nn.Module, cache_text: bool = True, precision: str = "fp32",
                 pack_weights: bool = True) -> None:
        if precision not in PRECISIONS:
            raise TrustmotionError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
        self.precision = precision
        self.dtype = torch.bfloat16 if precision == "bf16" else None
        # a model already in bf16 (a generator that converted once) is used as is, not copied per call
        needs_copy = self.dtype is not None and next(model.parameters()).dtype != self.dtype
        self.model = bf16_inference_copy(model, pack_weights) if needs_copy else model
        self.cache_text = cache_text and hasattr(model, "prepare")
        self._modules = list(self.model.modules())  # walked once: the denoiser's model is not rebuilt under it
        self._source: Any = None
        self._prepared: Any = None

    def _context(self, x: Tensor):  # noqa: ANN202
        if self.precision == "bf16-autocast":
            return torch.autocast(device_type=x.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def __call__(self, x: Tensor, t: Tensor, cond: dict[str, Any]) -> Tensor:
        # sampling never uses dropout: modules in training mode are switched off for the call and back after
        # (only those: a whole eval()/train() pair walks every module twice per step, 8% of the bundled DiP's
        # batch-1 motion in fp32; benchmarks/RESULTS.md, "Denoiser mode switching")
        training = [m for m in self._modules if m.training]
        for m in training:
            m.training = False
        try:
            with self._context(x):
                if self.cache_text:
                    if cond is not self._source:
                        src = cond if self.dtype is None else _cast_cond(cond, self.dtype)
                        self._source, self._prepared = cond, self.model.prepare(src)
                    cond = self._prepared
                elif self.dtype is not None:
                    cond = _cast_cond(cond, self.dtype)
                if self.dtype is not None:
                    x = x.to(self.dtype)
                return self.model(x, t, cond).float()
        finally:
            for m in training:
                m.training = True


def as_denoiser(model: nn.Module, *, cache_text: bool = True, precision: str = "fp32",
                pack_weights: bool = True) -> ModelDenoiser:
    """The sampler-facing callable of a model (see ModelDenoiser)."""
    return ModelDenoiser(model, cache_text=cache_text, precision=precision, pack_weights=pack_weights)
