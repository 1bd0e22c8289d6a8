"""The HumanML3D evaluation protocol over N repetitions, for any generator callable.

One repetition (FACTS.md; MDM/text-to-motion evaluation code):
1. Shuffle the evaluated samples; for each draw one of its captions and a crop: length floored to a multiple
   of 4 (≤ 196), one unit shorter with probability 1/3, random start. These are the ground-truth motions and
   lengths; generated motions are conditioned on the same captions and lengths.
2. Embed texts and motions with the evaluator (always from un-normalised features: the evaluator applies its
   own statistics, so no generator's normalisation can leak in).
3. FID against the real crops; R-precision top-1/2/3 over consecutive pools of 32 in the shuffled order
   (last incomplete pool dropped); MM-Dist over the same pairs; Diversity over 300 random pairs.
4. MultiModality: 100 random samples, 30 generations of each caption at its length, 10 random pairs each.
The "Real" row is computed the same way with the "generator" returning a second, independent crop of the
ground-truth clip at the same length (so its FID is near, not exactly, 0); its MultiModality is undefined
(one motion per caption) and reported as null, as the papers print "-". Each metric is reported over the
repetitions as mean ± the Student-t 95% half-width (``metrics.mean_ci``). ``fid_real_train_vs_test`` is FID
between real train and test crops.

Deviations from the HumanML3D setting (also listed in each result's ``config.deviations``):
- the Bandai corpus is resampled from 30 to 20 fps by its builder, which cuts clips longer than 196 frames
  into windows instead of dropping them; the 40 ≤ T < 200 frame rule is applied by the corpus loader
  (``trustmotion.data.humanml3d``), not here;
- the evaluator is this project's (GloVe 50-d, smaller widths, InfoNCE on a sphere), trained on the corpus;
- when the evaluated set is smaller than a pool (32), than 300 (Diversity) or than 100 (MultiModality texts),
  the size used is capped to the set size and the cap is recorded;
- the test set is evaluated whole in each repetition (not MDM's ~1024-sample subset).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from trustmotion.errors import OutputExistsError, TrustmotionError
from trustmotion.eval.content import content_accuracy
from trustmotion.eval.evaluator import Evaluator
from trustmotion.eval.sampling import SampleLike, caption_text, crop_window, sample_tokens
from trustmotion.metrics import diversity, fid, mean_ci, mm_dist, multimodality, r_precision

Generator = Callable[[list[str], list[int], int], list[np.ndarray]]

METRICS = ("r_precision_top1", "r_precision_top2", "r_precision_top3", "fid", "mm_dist", "diversity",
           "multimodality", "content_top1", "content_top3")  # fmt: skip
BASE_DEVIATIONS = (
    "corpus built by this project at 20 fps (Bandai: resampled from 30 fps, clips over 196 frames cut into "
    "windows rather than dropped); the loader applies 40 <= T < 200",
    "evaluator is this project's own (GloVe 50-d + POS, BiGRU, InfoNCE on a sphere), trained on the corpus",
    "the whole evaluated set is used in every repetition (MDM used about 1024 samples)",
)


@dataclass
class ProtocolConfig:
    reps: int = 20
    seed: int = 0
    pool: int = 32
    diversity_times: int = 300
    mm_texts: int = 100
    mm_generations: int = 30
    mm_times: int = 10
    mm_reps: int | None = None  # MultiModality in the first mm_reps repetitions only (None: all)
    multimodality: bool = True
    generate_batch: int = 64
    shorten_prob: float = 1.0 / 3.0
    # batch prompts of similar length (each batch is padded to its longest motion): the same per-prompt
    # distribution in half of MDM's time (RESULTS.md); off by default so earlier results reproduce exactly
    length_sorted: bool = False
    # (a, b): run repetitions a..b-1 only, for a run resumed in pieces (each repetition's draws and seeds
    # depend on its index alone, so pieces joined by ``summarise`` equal one whole run); None: all
    rep_range: tuple[int, int] | None = None


# ------------------------------------------------------------------ subsets
def parse_where(expr: str) -> list[tuple[str, object]]:
    """``key=value[,key=value]`` → conditions; values are JSON when they parse (true, 3), else strings."""
    conds = []
    for part in expr.split(","):
        key, sep, raw = part.partition("=")
        if not sep or not key.strip():
            raise TrustmotionError(f"where: expected key=value, got {part!r}", param="where")
        try:
            value = json.loads(raw.strip())
        except json.JSONDecodeError:
            value = raw.strip()
        conds.append((key.strip(), value))
    return conds


def _matches(meta: dict, key: str, value: object) -> bool:
    have = meta.get(key)
    if isinstance(have, list):
        return value in have
    if isinstance(have, str) and not isinstance(value, str):
        return have == str(value).lower() or have == str(value)
    return have == value


def select_samples(samples: Sequence[SampleLike], ids: Sequence[str] | None = None,
                   where: str | None = None, labels: dict[str, dict] | None = None) -> list[SampleLike]:  # fmt: skip
    """Samples whose id (or source clip id) is in ``ids`` and whose labels.json entry satisfies ``where``."""
    out = list(samples)
    if ids is not None:
        wanted = {i.strip() for i in ids if i.strip()}
        out = [s for s in out if s.id in wanted or getattr(s, "clip_id", s.id) in wanted]
        found = {s.id for s in out} | {getattr(s, "clip_id", s.id) for s in out}
        missing = wanted - found
        if missing:
            raise TrustmotionError(f"subset: {len(missing)} ids not in the split, e.g. {sorted(missing)[0]}",
                                   param="subset")
    if where:
        if not labels:
            raise TrustmotionError("where needs labels.json in the corpus folder; none was found", param="where")
        conds = parse_where(where)
        out = [s for s in out
               if all(_matches(labels.get(getattr(s, "clip_id", s.id), {}), k, v) for k, v in conds)]  # fmt: skip
    if not out:
        raise TrustmotionError("the selected subset is empty")
    return out


# ------------------------------------------------------------------ one repetition
@dataclass
class RepDraw:
    order: np.ndarray
    prompts: list[str]
    tokens: list[list[str]]
    lengths: list[int]
    real: list[np.ndarray]
    real_again: list[np.ndarray]


def draw_rep(samples: Sequence[SampleLike], rng: np.random.Generator, shorten_prob: float) -> RepDraw:
    order = rng.permutation(len(samples))
    prompts, tokens, lengths, real, again = [], [], [], [], []
    for i in order:
        s = samples[i]
        c = int(rng.integers(len(s.captions)))
        n = len(s.features)
        start, length = crop_window(n, rng, shorten_prob=shorten_prob)
        start2 = int(rng.integers(0, n - length + 1))
        prompts.append(caption_text(s, c))
        tokens.append(sample_tokens(s, c))
        lengths.append(length)
        real.append(s.features[start : start + length])
        again.append(s.features[start2 : start2 + length])
    return RepDraw(order, prompts, tokens, lengths, real, again)


def call_generator(generate: Generator, prompts: list[str], lengths: list[int], seed: int,
                   batch: int, length_sorted: bool = False,
                   advance: Callable[[int], None] | None = None) -> tuple[list[np.ndarray], int]:  # fmt: skip
    """All motions, in chunks of ``batch`` (chunk c gets seed + c); returns (motions, length mismatches).

    ``length_sorted``: chunks hold prompts in order of length (stable), so a chunk is padded to a nearby
    length rather than to the longest of a random draw; motions come back in the order of ``prompts``.
    ``advance(k)`` is called after each chunk with the number of motions it generated (progress).
    """
    order = np.argsort(lengths, kind="stable") if length_sorted else np.arange(len(prompts))
    placed: list[np.ndarray | None] = [None] * len(prompts)
    for c, i in enumerate(range(0, len(prompts), batch)):
        idx = order[i : i + batch]
        p, n = [prompts[k] for k in idx], [lengths[k] for k in idx]
        out = generate(p, n, seed + c)
        if len(out) != len(p):
            raise TrustmotionError(f"generator returned {len(out)} motions for {len(p)} prompts")
        for k, m in zip(idx, out, strict=True):
            placed[k] = m
        if advance is not None:
            advance(len(p))
    motions: list[np.ndarray] = placed  # type: ignore[assignment]  # every index is filled above
    mismatches = 0
    for k, (m, n) in enumerate(zip(motions, lengths, strict=True)):
        arr = np.asarray(m)
        if arr.ndim != 2 or arr.shape[1] != 263:
            raise TrustmotionError(f"generator motion {k} has shape {arr.shape}; expected (T, 263)")
        if not np.isfinite(arr).all():
            raise TrustmotionError(f"generator motion {k} (prompt {prompts[k]!r}) contains NaN or inf")
        mismatches += int(len(arr) != n)
    return motions, mismatches


def _row_metrics(text: np.ndarray, ref: np.ndarray, emb: np.ndarray, pool: int, div_times: int,
                 rng: np.random.Generator) -> dict[str, float]:  # fmt: skip
    r = r_precision(text, emb, pool=pool)
    return {"r_precision_top1": float(r[0]), "r_precision_top2": float(r[1]), "r_precision_top3": float(r[2]),
            "fid": fid(ref, emb), "mm_dist": mm_dist(text, emb),
            "diversity": diversity(emb, div_times, rng)}  # fmt: skip


def _multimodality(evaluator: Evaluator, generate: Generator, draw: RepDraw, cfg: ProtocolConfig,
                   n_texts: int, rng: np.random.Generator, seed: int,
                   advance: Callable[[int], None] | None = None) -> float:  # fmt: skip
    picks = rng.choice(len(draw.prompts), n_texts, replace=False)
    embs = []
    for j, k in enumerate(picks):
        g = cfg.mm_generations
        motions, _ = call_generator(generate, [draw.prompts[k]] * g, [draw.lengths[k]] * g,
                                    seed + 7919 * (j + 1), cfg.generate_batch, advance=advance)  # fmt: skip
        embs.append(evaluator.embed_motions(motions))
    return multimodality(np.stack(embs), cfg.mm_times, rng)


# ------------------------------------------------------------------ the protocol
def run_protocol(
    evaluator: Evaluator,
    samples: Sequence[SampleLike],
    generate: Generator | None,
    cfg: ProtocolConfig | None = None,
    train_samples: Sequence[SampleLike] | None = None,
    info: dict | None = None,
    progress: bool = True,
    judge: Any = None,
    contents: Sequence[str | None] | None = None,
) -> dict:
    """The protocol's JSON result: ``{"rows": {"real", "generated"}, "fid_real_train_vs_test", "config",
    "per_rep"}`` (``per_rep``: the repetition indices run and each metric's value per repetition).

    With ``generate=None`` only the Real row is computed. ``info`` is merged into ``config`` (split, subset,
    checkpoint names...). With a content ``judge`` (``eval.content``) and each sample's content label
    (``contents``, None where unknown), every row also gets content accuracy: the share of its motions whose
    asked content is the judge's top-1 (top-3), over the samples whose content the judge knows.
    """
    from tqdm import tqdm

    cfg = cfg or ProtocolConfig()
    n = len(samples)
    if n < 2:
        raise TrustmotionError(f"the protocol needs at least 2 samples, got {n}")
    if cfg.reps < 1:
        raise TrustmotionError(f"reps must be at least 1, got {cfg.reps}", param="reps")
    pool, div_times = min(cfg.pool, n), min(cfg.diversity_times, n)
    mm_texts = min(cfg.mm_texts, n)
    do_mm = cfg.multimodality and generate is not None and cfg.mm_generations >= cfg.mm_times
    deviations = list(BASE_DEVIATIONS)
    if pool < cfg.pool:
        deviations.append(f"R-precision pool of {pool} (set smaller than {cfg.pool}): chance is 1/{pool}")
    if div_times < cfg.diversity_times:
        deviations.append(f"Diversity over {div_times} pairs (set smaller than {cfg.diversity_times})")
    if do_mm and mm_texts < cfg.mm_texts:
        deviations.append(f"MultiModality over {mm_texts} texts (set smaller than {cfg.mm_texts})")
    if cfg.mm_reps is not None and cfg.mm_reps < 1:
        raise TrustmotionError(f"mm_reps must be at least 1, got {cfg.mm_reps}", param="mm_reps")
    mm_reps = cfg.reps if cfg.mm_reps is None else min(cfg.mm_reps, cfg.reps)
    if do_mm and mm_reps < cfg.reps:
        deviations.append(f"MultiModality over the first {mm_reps} of {cfg.reps} repetitions (its 3,000 "
                          "generations per repetition cost more than the rest of the protocol)")

    judged = None  # the samples content accuracy is measured on, and their contents
    if judge is not None:
        if contents is None or len(contents) != n:
            raise TrustmotionError(f"content accuracy needs one content label per sample ({n}), got "
                                   f"{'none' if contents is None else len(contents)}", param="contents")
        known = set(judge.labels)
        keep = [i for i, c in enumerate(contents) if c in known]
        if not keep:
            raise TrustmotionError("content accuracy: no sample's content is one the judge knows", param="contents")
        if len(keep) < n:
            deviations.append(f"content accuracy over the {len(keep)} of {n} samples whose content the judge knows")
        judged = {i: contents[i] for i in keep}

    def content_metrics(order: np.ndarray, motions: Sequence[np.ndarray]) -> dict[str, float]:
        if judged is None:
            return {}
        picked = [(m, judged[int(i)]) for i, m in zip(order, motions, strict=True) if int(i) in judged]
        acc = content_accuracy(judge, [m for m, _ in picked], [c for _, c in picked])
        return {"content_top1": acc["top1"], "content_top3": acc["top3"]}

    first, stop = cfg.rep_range or (0, cfg.reps)
    if not 0 <= first < stop <= cfg.reps:
        raise TrustmotionError(f"rep_range must satisfy 0 <= a < b <= reps ({cfg.reps}), got {first}:{stop}")
    values: dict[str, dict[str, list[float]]] = {"real": {}, "generated": {}}
    seconds, gen_seconds, mismatches = [], [], 0
    first_real = None
    # progress counts motions generated (a repetition of a slow generator takes minutes), with an ETA
    total = 0 if generate is None else sum(n + (mm_texts * cfg.mm_generations if do_mm and rep < mm_reps else 0)
                                             for rep in range(first, stop))
    bar = tqdm(total=total or (stop - first), desc="protocol", unit="motion" if total else "rep",
               disable=not progress, smoothing=0.1)
    advance = bar.update if total else None
    for rep in range(first, stop):
        bar.set_postfix_str(f"repetition {rep + 1}/{cfg.reps}")
        t0 = time.time()
        rng = np.random.default_rng([cfg.seed, rep])
        draw = draw_rep(samples, rng, cfg.shorten_prob)
        text = evaluator.embed_texts(draw.tokens)
        ref = evaluator.embed_motions(draw.real)
        if first_real is None:
            first_real = ref
        rows = {"real": _row_metrics(text, ref, evaluator.embed_motions(draw.real_again), pool, div_times, rng)}
        rows["real"].update(content_metrics(draw.order, draw.real_again))
        if generate is not None:
            g0 = time.time()
            seed = cfg.seed * 1_000_003 + rep * 10_007
            motions, bad = call_generator(generate, draw.prompts, draw.lengths, seed, cfg.generate_batch,
                                          cfg.length_sorted, advance=advance)
            mismatches += bad
            rows["generated"] = _row_metrics(text, ref, evaluator.embed_motions(motions), pool, div_times, rng)
            rows["generated"].update(content_metrics(draw.order, motions))
            if do_mm and rep < mm_reps:
                rows["generated"]["multimodality"] = _multimodality(
                    evaluator, generate, draw, cfg, mm_texts, rng, seed + 1, advance
                )
            gen_seconds.append(time.time() - g0)
        for row, metrics in rows.items():
            for k, v in metrics.items():
                values[row].setdefault(k, []).append(v)
        seconds.append(time.time() - t0)
        if not total:
            bar.update(1)
    bar.close()

    train_fid = None
    if train_samples:
        tr = draw_rep(train_samples, np.random.default_rng([cfg.seed, 999_983]), cfg.shorten_prob)
        train_fid = fid(evaluator.embed_motions(tr.real), first_real)
    config = {**asdict(cfg), "n_samples": n, "pool_used": pool, "diversity_times_used": div_times,
              "mm_texts_used": mm_texts if do_mm else 0, "multimodality_computed": do_mm,
              "mm_reps_used": mm_reps if do_mm else 0,
              "content_samples": len(judged) if judged is not None else 0,
              "generated_length_mismatches": mismatches, "seconds_per_rep": float(np.mean(seconds)),
              "generation_seconds_per_rep": float(np.mean(gen_seconds)) if gen_seconds else None,
              "deviations": deviations, **(info or {})}  # fmt: skip
    rows_out = {"real": summarise(values["real"])}
    if generate is not None:
        rows_out["generated"] = summarise(values["generated"])
    per_rep = {"reps": list(range(first, stop)), **values, "generation_seconds": gen_seconds}
    return {"rows": rows_out, "fid_real_train_vs_test": train_fid, "config": config, "per_rep": per_rep}


def summarise(values: dict[str, list[float]]) -> dict[str, dict[str, float | None]]:
    """Mean and 95% interval of each metric over its repetitions' values (None where none were taken; the
    interval is None from a single repetition, which says nothing about the spread)."""
    out: dict[str, dict[str, float | None]] = {}
    for k in METRICS:
        v = values.get(k)
        m, c = mean_ci(v) if v else (None, None)
        out[k] = {"mean": m, "ci95": c if v and len(v) > 1 else None}
    return out


# ------------------------------------------------------------------ printing
_HEAD = (("r_precision_top1", "R@1 ↑"), ("r_precision_top2", "R@2 ↑"), ("r_precision_top3", "R@3 ↑"),
         ("fid", "FID ↓"), ("mm_dist", "MM-Dist ↓"), ("diversity", "Diversity →"),
         ("multimodality", "MModality ↑"), ("content_top1", "Content@1 ↑"),
         ("content_top3", "Content@3 ↑"))  # fmt: skip


def _cell(v: dict) -> str:
    if v.get("mean") is None:
        return "-"
    if v.get("ci95") is None:  # one repetition: no interval
        return f"{v['mean']:.3f}"
    return f"{v['mean']:.3f}±{v['ci95']:.3f}"


def format_table(result: dict) -> str:
    """A paper-style table of the rows (mean±ci95), with the train-vs-test FID and the set size."""
    names = {"real": "Real", "generated": "Generated"}
    measured = {k for m in result["rows"].values() for k, v in m.items() if v.get("mean") is not None}
    head = [(k, h) for k, h in _HEAD if not k.startswith("content") or k in measured]  # content: where measured
    header = ["Method"] + [h for _, h in head]
    lines = [[names.get(r, r)] + [_cell(m.get(k, {})) for k, _ in head] for r, m in result["rows"].items()]
    widths = [max(len(x[i]) for x in [header, *lines]) for i in range(len(header))]
    fmt = lambda row: "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True))  # noqa: E731
    cfg = result.get("config", {})
    out = [fmt(header), "  ".join("-" * w for w in widths), *(fmt(x) for x in lines)]
    reps = cfg.get("reps", "?")
    tail = f"{reps} repetition{'s' if reps != 1 else ''}, {cfg.get('n_samples', '?')} samples"
    if cfg.get("multimodality_computed") and cfg.get("mm_reps_used") != reps:
        tail += f", MultiModality in the first {cfg.get('mm_reps_used')}"
    if reps == 1:
        tail += " (one repetition: no intervals)"
    if cfg.get("split"):
        tail = f"split {cfg['split']}, " + tail
    if result.get("fid_real_train_vs_test") is not None:
        tail += f"; FID(real train, real test) = {result['fid_real_train_vs_test']:.3f}"
    return "\n".join([*out, tail])


def write_result(result: dict, path: str | Path, overwrite: bool = True) -> Path:
    """The result as JSON at ``path``, written whole or not at all (``overwrite=False``: an existing file is
    an ``OutputExistsError``)."""
    import os

    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(json.dumps(result, indent=2, default=float) + "\n")
    os.replace(tmp, path)
    return path
