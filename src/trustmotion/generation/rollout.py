"""The sampling rollouts of the two generators over a sampler (``diffusion.samplers``) and a network
(``models``): DiP's autoregressive chunks, each conditioned on the last frames before it, and MDM's whole
sequence at once; classifier-free guidance wraps the denoiser (``diffusion.guidance``)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import torch
from torch import Tensor

from trustmotion.errors import TrustmotionError
from trustmotion.models.dip import DiP
from trustmotion.models.mdm import MDM


def chunk_prompts(prompts: Sequence[str | Sequence[str]], n_chunks: int) -> list[list[str]]:
    """Per chunk, the prompt of every sample: a str is used for all chunks, a list gives one per chunk
    (its last prompt repeats when the motion has more chunks than prompts)."""
    table: list[list[str]] = []
    for c in range(n_chunks):
        row = []
        for p in prompts:
            if isinstance(p, str):
                row.append(p)
            else:
                if len(p) == 0:
                    raise TrustmotionError("dip_generate: an empty list of prompts was given for a sample")
                row.append(p[min(c, len(p) - 1)])
        table.append(row)
    return table


def dip_generate(
    model: DiP,
    sampler: Callable[..., Tensor],
    prompts: Sequence[str | Sequence[str]],
    n_frames: int,
    *,
    encode: Callable[[list[str]], Any],
    prefix: Tensor | None = None,
    rest_pose: Tensor | None = None,
    guidance: float = 7.5,
    generator: torch.Generator | None = None,
    cache_text: bool = True,
    precision: str = "fp32",
    pack_weights: bool = True,
    chunk_callback: Callable[[int, int], None] | None = None,
    **sampler_kwargs: Any,
) -> Tensor:
    """Autoregressive rollout of ``n_frames`` normalised frames (B, n_frames, 263), prefix not included.

    ``prompts`` has one entry per sample (see ``chunk_prompts``). ``encode(texts)`` returns an object with
    ``tokens`` (B, L, 384) and ``mask`` (B, L) (the text encoder's TextEncoding). Without a ``prefix``
    (B, P, 263) the first chunk starts from P copies of ``rest_pose`` (263,), a still standing frame in
    normalised space (the pipeline passes the corpus' standing pose; default zeros = the mean frame).
    Takes ceil(n_frames / C) sampler calls; each new prefix is the last P frames generated.
    """
    from trustmotion.diffusion.guidance import cfg_denoiser
    from trustmotion.models.build import as_denoiser

    if n_frames < 1:
        raise TrustmotionError(f"dip_generate: n_frames must be positive, got {n_frames}")
    if not prompts:
        raise TrustmotionError("dip_generate: no prompts given")
    b, p, c, d = len(prompts), model.prefix_len, model.chunk_len, model.feature_dim
    n_chunks = math.ceil(n_frames / c)
    table = chunk_prompts(prompts, n_chunks)
    if prefix is None:
        pose = torch.zeros(d) if rest_pose is None else torch.as_tensor(rest_pose, dtype=torch.float32)
        if pose.shape != (d,):
            raise TrustmotionError(f"dip_generate: rest_pose must have shape ({d},), got {tuple(pose.shape)}")
        prefix = pose.expand(b, p, d).clone()
    elif prefix.shape != (b, p, d):
        raise TrustmotionError(f"dip_generate: prefix must have shape ({b}, {p}, {d}), got {tuple(prefix.shape)}")
    device = next(model.parameters()).device  # prefix and text may come from another device
    prefix = prefix.to(device, torch.float32)  # once: later prefixes are the generated frames, already there
    base = as_denoiser(model, cache_text=cache_text, precision=precision, pack_weights=pack_weights)
    denoise = cfg_denoiser(base, guidance)
    encodings: dict[tuple[str, ...], Any] = {}
    chunks = []
    for k, texts in enumerate(table):
        key = tuple(texts)
        if key not in encodings:  # encoded and moved to the model's device once per distinct text
            enc = encode(list(texts))
            encodings[key] = (enc.tokens.to(device, torch.float32), enc.mask.to(device, torch.bool),
                              enc.pooled.to(device, torch.float32))
        tokens, token_mask, pooled = encodings[key]
        cond = {"prefix": prefix, "tokens": tokens, "token_mask": token_mask, "pooled": pooled}
        x = sampler(denoise, (b, c, d), cond, generator=generator, **sampler_kwargs)
        chunks.append(x)
        prefix = x[:, -p:] if c >= p else torch.cat([prefix, x], 1)[:, -p:]
        if chunk_callback is not None:
            chunk_callback(k + 1, n_chunks)
    return torch.cat(chunks, dim=1)[:, :n_frames]


def mdm_generate(
    model: MDM,
    sampler,  # noqa: ANN001 - a make_sampler() result: sampler(denoise, shape, cond, **kw)
    pooled: Tensor,
    lengths: list[int],
    *,
    guidance: float = 2.5,
    generator: torch.Generator | None = None,
    precision: str = "fp32",
    pack_weights: bool = True,
    **sampler_kwargs: Any,
) -> Tensor:
    """Sample (B, max(lengths), 263) normalised features; frames past each length are zero."""
    from trustmotion.diffusion.guidance import cfg_denoiser
    from trustmotion.models.build import as_denoiser

    if not lengths or min(lengths) < 1:
        raise TrustmotionError("mdm_generate: lengths must be positive")
    if max(lengths) > model.max_frames:
        raise TrustmotionError(f"mdm_generate: length {max(lengths)} exceeds the model's {model.max_frames}")
    n = max(lengths)
    device = next(model.parameters()).device  # the text may come from an encoder on another device
    mask = torch.arange(n, device=device)[None, :] < torch.tensor(lengths, device=device)[:, None]
    denoise = cfg_denoiser(as_denoiser(model, precision=precision, pack_weights=pack_weights), guidance)
    cond = {"pooled": pooled.to(device), "mask": mask}
    return sampler(denoise, (len(lengths), n, model.feature_dim), cond, mask=mask, generator=generator,
                   **sampler_kwargs)
