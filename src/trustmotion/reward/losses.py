"""TMR's losses for the reward model: reconstruction, KL, latent matching and filtered InfoNCE.

L = L_rec + 1e-5·L_KL + 1e-5·L_E + 0.1·L_NCE (TMR's weights; ReAlign keeps them, FACTS.md).

- L_rec: SmoothL1 between the clean motion and its reconstructions decoded from the text latent and from
  the motion latent (valid frames only).
- L_KL: KL(text ‖ motion) + KL(motion ‖ text) + KL(text ‖ N(0, I)) + KL(motion ‖ N(0, I)).
- L_E: SmoothL1 between the sampled text and motion latents.
- L_NCE: symmetric InfoNCE on cosine similarities / temperature (0.1). A negative (i, j) is removed from
  the logits when captions i and j are near-duplicates: their similarity on TMR's [0, 1] scale
  (cos/2 + 0.5 of MiniLM pooled embeddings here; MPNet in TMR) exceeds the threshold. ReAlign uses 0.9
  (TMR 0.8); 0.9 on the [0, 1] scale is cosine > 2·0.9 − 1 = 0.8. Pairs drawn from the same sample are
  removed too (a batch may hold one clip twice, with two captions), and so are pairs of the same label
  group when the corpus has labels and ``filter_groups`` is on (our corpora caption a few content × style
  labels with many paraphrases, most of them below the similarity threshold: they are not negatives).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor

from trustmotion.errors import TrustmotionError
from trustmotion.reward.model import Distribution


@dataclass
class LossWeights:
    recons: float = 1.0
    kl: float = 1e-5
    latent: float = 1e-5
    contrastive: float = 0.1
    temperature: float = 0.1
    filter_threshold: float = 0.9  # on the [0, 1] caption-similarity scale (ReAlign)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> LossWeights:
        unknown = sorted(set(values) - {f.name for f in fields(cls)})
        if unknown:
            raise TrustmotionError(f"reward loss config: unknown key(s) {', '.join(unknown)}")
        return cls(**values)


def threshold_to_cosine(threshold: float) -> float:
    """A [0, 1]-scale similarity threshold (s = cos/2 + 0.5) as a cosine threshold."""
    return 2.0 * threshold - 1.0


def duplicate_negatives(text_pooled: Tensor, threshold: float = 0.9,
                        same_sample: Sequence[Any] | None = None) -> Tensor:  # fmt: skip
    """(B, B) bool: True where (i, j), i ≠ j, must NOT serve as a negative pair.

    ``text_pooled`` are the captions' sentence embeddings (MiniLM pooled); ``same_sample`` optional keys
    (sample ids, or label groups): pairs with equal keys are removed as well.
    """
    e = F.normalize(text_pooled.float(), dim=-1)
    drop = (e @ e.T) > threshold_to_cosine(threshold)
    if same_sample is not None:
        ids = list(same_sample)
        if len(ids) != e.shape[0]:
            raise TrustmotionError(f"duplicate_negatives: {e.shape[0]} captions but {len(ids)} sample ids")
        index = {sid: k for k, sid in enumerate(dict.fromkeys(ids))}
        codes = torch.tensor([index[i] for i in ids], device=e.device)
        drop |= codes[:, None] == codes[None, :]
    drop.fill_diagonal_(False)  # the positive stays
    return drop


def info_nce(text_z: Tensor, motion_z: Tensor, exclude: Tensor | None = None, temperature: float = 0.1) -> Tensor:
    """Symmetric InfoNCE over cosine logits; ``exclude`` (B, B) bool marks negatives removed from the logits."""
    logits = F.normalize(text_z, dim=-1) @ F.normalize(motion_z, dim=-1).T / temperature
    if exclude is not None:
        logits = logits.masked_fill(exclude, float("-inf"))
    target = torch.arange(logits.shape[0], device=logits.device)
    return 0.5 * (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target))


def kl_divergence(q: Distribution, p: Distribution | None = None) -> Tensor:
    """KL(q ‖ p) of diagonal Gaussians (p = N(0, I) when None), summed over dims, mean over the batch."""
    if p is None:
        kl = 0.5 * (q.mu.pow(2) + q.logvar.exp() - 1.0 - q.logvar)
    else:
        kl = 0.5 * (p.logvar - q.logvar + (q.logvar.exp() + (q.mu - p.mu).pow(2)) / p.logvar.exp() - 1.0)
    return kl.sum(-1).mean()


def masked_smooth_l1(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """SmoothL1 averaged over valid frames and features."""
    m = mask.to(pred.dtype).unsqueeze(-1)
    per = F.smooth_l1_loss(pred, target, reduction="none") * m
    return per.sum() / (m.sum() * pred.shape[-1]).clamp(min=1.0)


def reward_losses(out: dict[str, Any], x0: Tensor, mask: Tensor, exclude: Tensor | None,
                  w: LossWeights) -> dict[str, Tensor]:  # fmt: skip
    """The weighted total and every component, from ``RewardModel``-forward outputs (see train.forward_batch)."""
    # losses in float32 even when the forward ran under bf16 autocast
    td = Distribution(out["text_dist"].mu.float(), out["text_dist"].logvar.float())
    md = Distribution(out["motion_dist"].mu.float(), out["motion_dist"].logvar.float())
    tz, mz = out["text_z"].float(), out["motion_z"].float()
    rec = (masked_smooth_l1(out["text_recons"].float(), x0, mask)
           + masked_smooth_l1(out["motion_recons"].float(), x0, mask))  # fmt: skip
    kl = kl_divergence(td, md) + kl_divergence(md, td) + kl_divergence(td) + kl_divergence(md)
    latent = F.smooth_l1_loss(tz, mz)
    nce = info_nce(tz, mz, exclude, w.temperature)
    total = w.recons * rec + w.kl * kl + w.latent * latent + w.contrastive * nce
    return {"loss": total, "recons": rec, "kl": kl, "latent": latent, "contrastive": nce}
