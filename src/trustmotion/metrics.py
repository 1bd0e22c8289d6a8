"""Text-to-motion metrics on embeddings (numpy in, floats out), as in the HumanML3D protocol (FACTS.md).

- FID: Fréchet distance between Gaussians fitted to two embedding sets (also FID_P / FID_D of SATO: any two).
- R-precision: consecutive pools of 32 (text, motion) pairs; each text ranks its pool's 32 motions by
  Euclidean distance; top-1/2/3 accuracy. MM-Dist: mean distance of the matched pairs.
- Diversity: mean distance between two random sets of 300 embeddings. MultiModality: mean distance of 10
  random pairs among the generations of one text, averaged over texts.
- Attention stability (SATO): Jensen–Shannon divergence and top-k overlap ratio V_k = |T_k(x) ∩ T_k(x')| / k.
- Retrieval for any text–motion embedding model: R@k and median rank, both directions, whole set or pools.
- ``mean_ci``: mean ± t(0.975, N−1)·s/√N with the sample std s (Student's t), the project's one 95% interval.
  The reference evaluation code prints 1.96·std/√N with ddof=0, which at 2 repetitions is about 9× too narrow.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import linalg, stats

from trustmotion.errors import TrustmotionError

POOL_SIZE = 32


def _as2d(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2:
        raise TrustmotionError(f"{name}: expected a (N, D) embedding array, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise TrustmotionError(f"{name}: embeddings contain NaN or inf")
    return a


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """(mean, half-width of its 95% interval): ``t(0.975, n−1) · s / √n`` with the sample standard deviation
    (ddof=1). One value has no interval: the half-width is NaN."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        raise TrustmotionError("mean_ci: no values")
    if v.size == 1:
        return float(v[0]), math.nan
    return float(v.mean()), float(stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))


def pairwise_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances (Na, Nb) in float64.

    Small sets (pools of 32) use differences, which are exact for identical rows; large sets use
    |a|²+|b|²−2ab (float64 keeps its cancellation error far below any gap that changes a ranking).
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape[0] * b.shape[0] * a.shape[1] <= 4_000_000:
        return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    sq = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * (a @ b.T)
    return np.sqrt(np.clip(sq, 0.0, None))


# ---------------------------------------------------------------- FID
def gaussian_statistics(emb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e = _as2d(emb, "FID")
    if len(e) < 2:
        raise TrustmotionError(f"FID needs at least 2 embeddings per set, got {len(e)}")
    return e.mean(axis=0), np.cov(e, rowvar=False)


def frechet_distance(mu1: np.ndarray, sigma1: np.ndarray, mu2: np.ndarray, sigma2: np.ndarray,
                     eps: float = 1e-6) -> float:  # fmt: skip
    """‖μ1−μ2‖² + Tr(Σ1 + Σ2 − 2(Σ1Σ2)^½), with an ε·I offset when the product is near-singular."""
    mu1, mu2 = np.atleast_1d(mu1).astype(np.float64), np.atleast_1d(mu2).astype(np.float64)
    s1, s2 = np.atleast_2d(sigma1).astype(np.float64), np.atleast_2d(sigma2).astype(np.float64)
    if mu1.shape != mu2.shape or s1.shape != s2.shape:
        raise TrustmotionError(f"FID: shapes differ ({mu1.shape} vs {mu2.shape})")
    diff = mu1 - mu2
    covmean = linalg.sqrtm(s1 @ s2)
    if not np.isfinite(covmean).all():
        offset = np.eye(s1.shape[0]) * eps
        covmean = linalg.sqrtm((s1 + offset) @ (s2 + offset))
    if np.iscomplexobj(covmean):
        # tiny imaginary parts are round-off; large ones mean the covariances are broken
        if not np.allclose(np.diagonal(covmean).imag, 0, atol=1e-3 * max(1.0, np.abs(covmean).max())):
            raise TrustmotionError(f"FID: matrix square root has a large imaginary part "
                                   f"({np.abs(covmean.imag).max():.3g})")  # fmt: skip
        covmean = covmean.real
    value = float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * np.trace(covmean))
    return max(value, 0.0)  # round-off can make identical sets slightly negative


def fid(a: np.ndarray, b: np.ndarray) -> float:
    """FID between two embedding sets (real vs generated, or FID_D: generated vs generated)."""
    return frechet_distance(*gaussian_statistics(a), *gaussian_statistics(b))


# ---------------------------------------------------------------- R-precision, MM-Dist
def group_ids(groups: Sequence) -> np.ndarray:
    """Integer ids for any hashable group labels (tuples included); ``None`` is a group of its own."""
    ids: dict = {}
    out = np.empty(len(groups), dtype=np.int64)
    for i, g in enumerate(groups):
        out[i] = ids.setdefault(("__none__", i) if g is None else g, len(ids))
    return out


def _pools(n: int, pool: int) -> int:
    if n < pool:
        raise TrustmotionError(f"R-precision needs at least {pool} pairs for one pool, got {n}")
    return n // pool  # the last incomplete pool is dropped, as the reference loader does (drop_last)


def r_precision(text: np.ndarray, motion: np.ndarray, pool: int = POOL_SIZE, top_k: int = 3,
                groups: Sequence | None = None) -> np.ndarray:  # fmt: skip
    """Top-1..top_k accuracy (top_k,) over consecutive pools of ``pool`` aligned (text_i, motion_i) pairs.

    Callers shuffle first (the protocol does). With ``groups``, a motion counts as a match when its group
    equals the text's group (for corpora whose captions repeat); default: only its own motion matches.
    """
    t, m = _as2d(text, "R-precision text"), _as2d(motion, "R-precision motion")
    if len(t) != len(m):
        raise TrustmotionError(f"R-precision: {len(t)} texts but {len(m)} motions")
    hits = np.zeros(top_k)
    n_pools = _pools(len(t), pool)
    gid = None if groups is None else group_ids(groups)
    for p in range(n_pools):
        sl = slice(p * pool, (p + 1) * pool)
        d = pairwise_distances(t[sl], m[sl])
        own = np.diag(d)[:, None]
        if groups is None:
            better = (d < own).sum(axis=1)  # motions strictly closer than the matched one
        else:
            g = gid[sl]
            same = g[:, None] == g[None, :]
            best_match = np.where(same, d, np.inf).min(axis=1, keepdims=True)
            better = ((d < best_match) & ~same).sum(axis=1)
        for k in range(top_k):
            hits[k] += (better <= k).sum()
    return hits / (n_pools * pool)


def mm_dist(text: np.ndarray, motion: np.ndarray) -> float:
    """Mean Euclidean distance between matched text and motion embeddings."""
    t, m = _as2d(text, "MM-Dist text"), _as2d(motion, "MM-Dist motion")
    if t.shape != m.shape:
        raise TrustmotionError(f"MM-Dist: shapes differ ({t.shape} vs {m.shape})")
    return float(np.linalg.norm(t - m, axis=1).mean())


# ---------------------------------------------------------------- Diversity, MultiModality
def diversity(emb: np.ndarray, times: int = 300, rng: np.random.Generator | None = None) -> float:
    """Mean distance between two random index sets of size ``times`` (each drawn without replacement)."""
    e = _as2d(emb, "Diversity")
    if len(e) < times:
        raise TrustmotionError(f"Diversity: {times} pairs need at least {times} embeddings, got {len(e)}")
    rng = rng or np.random.default_rng(0)
    first = rng.choice(len(e), times, replace=False)
    second = rng.choice(len(e), times, replace=False)
    return float(np.linalg.norm(e[first] - e[second], axis=1).mean())


def multimodality(emb: np.ndarray, times: int = 10, rng: np.random.Generator | None = None) -> float:
    """``emb`` (texts, generations, D): mean distance of ``times`` random generation pairs per text."""
    e = np.asarray(emb, dtype=np.float64)
    if e.ndim != 3:
        raise TrustmotionError(f"MultiModality: expected (texts, generations, D), got shape {e.shape}")
    if e.shape[1] < times:
        raise TrustmotionError(f"MultiModality: {times} pairs need {times} generations per text, "
                               f"got {e.shape[1]}")  # fmt: skip
    rng = rng or np.random.default_rng(0)
    first = rng.choice(e.shape[1], times, replace=False)
    second = rng.choice(e.shape[1], times, replace=False)
    return float(np.linalg.norm(e[:, first] - e[:, second], axis=2).mean())


# ---------------------------------------------------------------- attention stability (SATO)
def attention_jsd(p: np.ndarray, q: np.ndarray, base: float = np.e, eps: float = 1e-12) -> np.ndarray:
    """Jensen–Shannon divergence along the last axis; inputs are renormalised to sum to 1.

    Bounds: 0 for identical vectors, log(2) (1 with base=2) for disjoint supports.
    """
    p, q = np.asarray(p, np.float64), np.asarray(q, np.float64)
    if p.shape != q.shape:
        raise TrustmotionError(f"attention JSD: shapes differ ({p.shape} vs {q.shape})")
    if (p < 0).any() or (q < 0).any():
        raise TrustmotionError("attention JSD: attention weights must be non-negative")
    p = p / np.clip(p.sum(-1, keepdims=True), eps, None)
    q = q / np.clip(q.sum(-1, keepdims=True), eps, None)
    m = 0.5 * (p + q)

    def kl(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = np.where(a > 0, a * (np.log(a) - np.log(np.clip(b, eps, None))), 0.0)
        return terms.sum(-1)

    return np.maximum(0.5 * kl(p, m) + 0.5 * kl(q, m), 0.0) / np.log(base)


def topk_overlap(x: np.ndarray, y: np.ndarray, k: int = 2) -> np.ndarray:
    """SATO's V_k: |top-k indices of x ∩ top-k of y| / k along the last axis (ties: lower index first)."""
    x, y = np.asarray(x), np.asarray(y)
    if x.shape != y.shape or k < 1 or k > x.shape[-1]:
        raise TrustmotionError(f"top-k overlap: shapes {x.shape}/{y.shape} with k={k}")
    tx = np.argsort(-x, axis=-1, kind="stable")[..., :k]
    ty = np.argsort(-y, axis=-1, kind="stable")[..., :k]
    inter = (tx[..., :, None] == ty[..., None, :]).any(-1).sum(-1)
    return inter / k


# ---------------------------------------------------------------- retrieval
RETRIEVAL_KS = (1, 2, 3, 5, 10)


def _similarity(a: np.ndarray, b: np.ndarray, metric: str) -> np.ndarray:
    if metric == "cosine":
        a = a / np.clip(np.linalg.norm(a, axis=1, keepdims=True), 1e-12, None)
        b = b / np.clip(np.linalg.norm(b, axis=1, keepdims=True), 1e-12, None)
        return a @ b.T
    if metric == "euclidean":
        return -pairwise_distances(a, b)
    raise TrustmotionError(f"retrieval: metric must be 'cosine' or 'euclidean', got {metric!r}")


def _ranks(sim: np.ndarray, same: np.ndarray) -> np.ndarray:
    """1-based rank of the best correct item per query row (ties counted in the query's favour)."""
    best = np.where(same, sim, -np.inf).max(axis=1, keepdims=True)
    return 1 + ((sim > best) & ~same).sum(axis=1)


def retrieval_ranks(text: np.ndarray, motion: np.ndarray, metric: str = "cosine",
                    batch_size: int | None = None, groups: Sequence | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Ranks (text→motion, motion→text) for aligned pairs; on the whole set or per consecutive batch."""
    t, m = _as2d(text, "retrieval text"), _as2d(motion, "retrieval motion")
    if len(t) != len(m):
        raise TrustmotionError(f"retrieval: {len(t)} texts but {len(m)} motions")
    n = len(t)
    size = n if batch_size is None else batch_size
    if size < 1 or n < size:
        raise TrustmotionError(f"retrieval: batch size {size} needs at least that many pairs, got {n}")
    g = np.arange(n) if groups is None else group_ids(groups)
    t2m, m2t = [], []
    for b in range(n // size):  # an incomplete last batch is dropped, as in TMR's small-batch protocol
        sl = slice(b * size, (b + 1) * size)
        sim = _similarity(t[sl], m[sl], metric)
        same = g[sl][:, None] == g[sl][None, :]
        t2m.append(_ranks(sim, same))
        m2t.append(_ranks(sim.T, same.T))
    return np.concatenate(t2m), np.concatenate(m2t)


def retrieval_metrics(text: np.ndarray, motion: np.ndarray, metric: str = "cosine",
                      batch_size: int | None = None, groups: Sequence | None = None,
                      ks: Sequence[int] = RETRIEVAL_KS) -> dict[str, float]:  # fmt: skip
    """``t2m_R@k``, ``m2t_R@k`` (fractions) and ``t2m_median_rank``/``m2t_median_rank``."""
    t2m, m2t = retrieval_ranks(text, motion, metric, batch_size, groups)
    out: dict[str, float] = {}
    for name, ranks in (("t2m", t2m), ("m2t", m2t)):
        for k in ks:
            out[f"{name}_R@{k}"] = float((ranks <= k).mean())
        out[f"{name}_median_rank"] = float(np.median(ranks))
    return out


def retrieval_report(text: np.ndarray, motion: np.ndarray, metric: str = "cosine", groups: Sequence | None = None,
                     batch_size: int = POOL_SIZE) -> dict[str, dict[str, float]]:  # fmt: skip
    """Both retrieval protocols: ``{"all": whole set, "batch32": consecutive batches of 32}``."""
    return {"all": retrieval_metrics(text, motion, metric, None, groups),
            f"batch{batch_size}": retrieval_metrics(text, motion, metric, batch_size, groups)}  # fmt: skip
