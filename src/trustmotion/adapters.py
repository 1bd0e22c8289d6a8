"""Weight deltas and low-rank adapters: small objects added to a model that never knows about them.

A ``WeightDelta`` maps parameter names to tensors of the same shapes; it scales, negates and adds like a
task vector (Ilharco et al. 2023) and merges into a module's weights. A ``LoRA`` holds the factors of a
low-rank delta for chosen 2-D weights, ``delta W = (alpha / rank) * B @ A`` (Hu et al. 2022), with ``B``
zero at the start so the adapted model starts as the base one. It trains through
``torch.func.functional_call``: the base module is neither wrapped nor patched, and stays frozen.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Mapping
from typing import Any

import torch
from torch import nn
from torch.func import functional_call

from trustmotion.errors import TrustmotionError


class WeightDelta:
    """Parameter name -> tensor to add to that parameter."""

    def __init__(self, tensors: Mapping[str, torch.Tensor]):
        self.tensors = dict(tensors)

    def __add__(self, other: WeightDelta) -> WeightDelta:
        for n in set(self.tensors) & set(other.tensors):
            if self.tensors[n].shape != other.tensors[n].shape:
                raise TrustmotionError(f"weight deltas disagree on the shape of {n!r}: "
                                       f"{tuple(self.tensors[n].shape)} and {tuple(other.tensors[n].shape)}")
        out = dict(self.tensors)
        for n, t in other.tensors.items():
            out[n] = out[n] + t if n in out else t
        return WeightDelta(out)

    def __mul__(self, scale: float) -> WeightDelta:
        return WeightDelta({n: t * scale for n, t in self.tensors.items()})

    __rmul__ = __mul__

    def __neg__(self) -> WeightDelta:
        return self * -1.0

    def __sub__(self, other: WeightDelta) -> WeightDelta:
        return self + -other

    def _check(self, params: Mapping[str, torch.Tensor]) -> None:
        for n, t in self.tensors.items():
            if n not in params:
                raise TrustmotionError(f"weight delta names {n!r}, which the model does not have")
            if t.shape != params[n].shape:
                raise TrustmotionError(f"weight delta {n!r} has shape {tuple(t.shape)}, the model's "
                                       f"{tuple(params[n].shape)}")

    def params(self, model: nn.Module) -> dict[str, torch.Tensor]:
        """The model's parameters with the delta added (differentiable), for ``functional_call``."""
        base = dict(model.named_parameters())
        self._check(base)
        return {n: p + self.tensors[n].to(p) if n in self.tensors else p for n, p in base.items()}

    @torch.no_grad()
    def merge_into(self, model: nn.Module) -> nn.Module:
        """Add the delta to ``model``'s weights in place (returns the model)."""
        base = dict(model.named_parameters())
        self._check(base)
        for n, t in self.tensors.items():
            base[n].add_(t.to(base[n]))
        return model

    def merged(self, model: nn.Module) -> nn.Module:
        """A copy of ``model`` with the delta merged; ``model`` is left as it is."""
        return self.merge_into(copy.deepcopy(model))


class LoRA(nn.Module):
    """Low-rank factors for the 2-D weights of ``model`` whose names contain one of ``targets`` (made on the CPU:
    move them with the model, ``lora.to(device)``)."""

    def __init__(self, model: nn.Module, targets: Iterable[str], rank: int = 8, alpha: float = 16.0,
                 seed: int = 0):
        super().__init__()
        if rank < 1:
            raise TrustmotionError(f"LoRA rank must be at least 1 (got {rank})")
        targets = tuple(targets)
        shapes = {n: p.shape for n, p in model.named_parameters() if p.dim() == 2 and any(t in n for t in targets)}
        if not shapes:
            raise TrustmotionError(f"LoRA: no 2-D weight of the model matches {targets}")
        self.rank, self.alpha, self.names = rank, float(alpha), sorted(shapes)
        gen = torch.Generator().manual_seed(seed)
        # nn.ParameterDict keys cannot hold dots; position i stands for self.names[i]
        self.A = nn.ParameterList(nn.Parameter(torch.randn(rank, shapes[n][1], generator=gen) / math.sqrt(shapes[n][1]))
                                  for n in self.names)
        self.B = nn.ParameterList(nn.Parameter(torch.zeros(shapes[n][0], rank)) for n in self.names)

    @property
    def scale(self) -> float:
        return self.alpha / self.rank

    def delta(self) -> WeightDelta:
        return WeightDelta({n: self.scale * (b @ a) for n, a, b in zip(self.names, self.A, self.B, strict=True)})

    def call(self, model: nn.Module, *args: Any, **kwargs: Any) -> Any:
        """``model(*args, **kwargs)`` with the adapter's delta added to its weights (gradients reach A and B)."""
        return functional_call(model, self.delta().params(model), args, kwargs)

    def tensors(self, prefix: str = "lora.") -> dict[str, torch.Tensor]:
        """Flat tensors for safetensors: ``{prefix}A.{name}`` and ``{prefix}B.{name}``."""
        out = {}
        for n, a, b in zip(self.names, self.A, self.B, strict=True):
            out[f"{prefix}A.{n}"], out[f"{prefix}B.{n}"] = a.detach().contiguous(), b.detach().contiguous()
        return out

    @staticmethod
    def delta_from_tensors(tensors: Mapping[str, torch.Tensor], alpha: float, prefix: str = "lora.") -> WeightDelta:
        """The merged delta of factors saved by ``tensors`` (a checkpoint's own, checked by shape when merged)."""
        names = sorted(k[len(prefix) + 2:] for k in tensors if k.startswith(prefix + "A."))
        orphans = sorted(k for k in tensors if k.startswith(prefix + "B.") and k[len(prefix) + 2:] not in names)
        if orphans:
            raise TrustmotionError(f"LoRA factor {orphans[0]!r} has no A factor beside it")
        out = {}
        for n in names:
            a, b = tensors[f"{prefix}A.{n}"], tensors.get(f"{prefix}B.{n}")
            if b is None or a.dim() != 2 or b.dim() != 2 or b.shape[1] != a.shape[0]:
                raise TrustmotionError(f"LoRA factors for {n!r} are missing or do not fit together")
            out[n] = (alpha / a.shape[0]) * (b.float() @ a.float())
        return WeightDelta(out)
