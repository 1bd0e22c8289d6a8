"""Is the judge sound? Real-vs-real, sensitivity to corrupted real motions, and seed stability (issue 4 §3).

Every corruption row is the evaluation protocol itself (``trustmotion.eval.protocol.run_protocol``) with a
"generator" that returns corrupted ground truth: for the prompts of repetition r it re-derives the
protocol's draw (``draw_rep`` with ``default_rng([seed, r])``, the first thing a repetition draws), checks that
the prompts and lengths it was given are that draw's, and returns the draw's second, independent crop of
each ground-truth clip (the crop the protocol's Real row uses), corrupted:

- ``noise σ=k``: Gaussian noise of k corpus standard deviations (``Std.npy``) per feature and frame;
- ``time reversal``: the frames in reverse order (features as stored, velocity channels not negated);
- ``captions shuffled``: each caption gets another sample's motion (a derangement of the repetition's set),
  so the motion set is unchanged and only the text–motion pairing breaks.

MultiModality is off (one motion per caption). Every run with the same protocol seed draws the same crops
and captions, so the evaluator is wrapped in a content-keyed embedding cache (``CachedEvaluator``): the Real
row's embeddings are computed once per seed, not once per corruption row. Stability: the Real row and one
corruption row repeated with a second protocol seed; their 95% intervals must overlap.

    python benchmarks/evaluator.py --reps 20            # writes benchmarks/evaluator.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads: idle threads sleep, not spin

import argparse  # noqa: E402
import hashlib  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import OrderedDict  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import command_line, machine_info  # noqa: E402
from benchmarks.common import metric_cell as cell  # noqa: E402
from trustmotion.errors import TrustmotionError  # noqa: E402
from trustmotion.eval.protocol import ProtocolConfig, RepDraw, draw_rep, run_protocol  # noqa: E402
from trustmotion.eval.sampling import SampleLike  # noqa: E402

DEFAULT_DATA = Path("/work/corpus/bandai")
DEFAULT_OUT = Path(__file__).resolve().parent / "evaluator.md"
# 0.5 and 1 as the brief suggests; 2, 4 and 8 where R-precision (saturated near 0.99 on real pairs) moves too
NOISE_LEVELS = (0.5, 1.0, 2.0, 4.0, 8.0)
CLEAR_LEVELS = (2.0, 4.0, 8.0)  # the three levels the monotonicity claim is made on (issue 4 §3)
COLUMNS = (("fid", "FID ↓"), ("r_precision_top1", "R@1 ↑"), ("r_precision_top2", "R@2 ↑"),
           ("r_precision_top3", "R@3 ↑"), ("mm_dist", "MM-Dist ↓"), ("diversity", "Diversity →"))  # fmt: skip
# how run_protocol derives a generator call's seed (protocol.py): seed·1_000_003 + rep·10_007 + chunk
_SEED_SEED, _SEED_REP = 1_000_003, 10_007

Corruption = Callable[[list[np.ndarray], np.random.Generator], list[np.ndarray]]


# ------------------------------------------------------------------ corruptions of real motions
def gaussian_noise(level: float, std: np.ndarray) -> Corruption:
    """Adds ``level`` corpus standard deviations of Gaussian noise to every feature of every frame."""
    s = np.asarray(std, np.float32)

    def corrupt(motions: list[np.ndarray], rng: np.random.Generator) -> list[np.ndarray]:
        return [(m + level * s * rng.standard_normal(m.shape)).astype(np.float32) for m in motions]

    return corrupt


def time_reversal(motions: list[np.ndarray], rng: np.random.Generator) -> list[np.ndarray]:
    return [np.ascontiguousarray(m[::-1]) for m in motions]


def shuffle_order(n: int, rng: np.random.Generator) -> np.ndarray:
    """A random derangement: position i receives sample ``out[i] != i``."""
    if n < 2:
        raise TrustmotionError(f"captions shuffled needs at least 2 samples, got {n}")
    cycle = rng.permutation(n)
    out = np.empty(n, dtype=np.int64)
    out[cycle] = np.roll(cycle, -1)  # one n-cycle through a random order: no fixed points
    return out


# ------------------------------------------------------------------ the corrupted-ground-truth "generator"
class CorruptedGroundTruth:
    """``generate(texts, lengths, seed)`` for ``run_protocol`` that returns corrupted real motions.

    ``shuffle=True`` instead gives each caption another sample's (uncorrupted) second crop.
    """

    def __init__(self, samples: Sequence[SampleLike], cfg: ProtocolConfig, corrupt: Corruption | None = None,
                 shuffle: bool = False):  # fmt: skip
        if cfg.multimodality:
            raise TrustmotionError("corrupted ground truth gives one motion per caption: set multimodality=False")
        self.samples, self.cfg, self.corrupt, self.shuffle = samples, cfg, corrupt, shuffle
        self._rep, self._draw, self._perm = -1, None, None

    def _draw_for(self, rep: int) -> RepDraw:
        if rep != self._rep:  # the protocol calls one repetition's chunks in order: cache one draw
            rng = np.random.default_rng([self.cfg.seed, rep])
            self._draw = draw_rep(self.samples, rng, self.cfg.shorten_prob)
            self._perm = shuffle_order(len(self.samples), np.random.default_rng([self.cfg.seed, rep, 77]))
            self._rep = rep
        return self._draw

    def __call__(self, texts: list[str], lengths: list[int], seed: int) -> list[np.ndarray]:
        rep, chunk = divmod(seed - self.cfg.seed * _SEED_SEED, _SEED_REP)
        draw = self._draw_for(rep)
        lo = chunk * self.cfg.generate_batch
        if draw.prompts[lo : lo + len(texts)] != list(texts) or draw.lengths[lo : lo + len(texts)] != list(lengths):
            raise TrustmotionError(f"generator seed {seed} (repetition {rep}, chunk {chunk}) does not match "
                                   "the protocol's draw: protocol.py's seeding changed; update "
                                   "benchmarks/evaluator.py")  # fmt: skip
        idx = range(lo, lo + len(texts))
        if self.shuffle:
            return [draw.real_again[int(self._perm[i])] for i in idx]
        motions = [draw.real_again[i] for i in idx]
        return self.corrupt(motions, np.random.default_rng(seed)) if self.corrupt else motions


# ------------------------------------------------------------------ embedding cache
class CachedEvaluator:
    """The evaluator with ``embed_motions``/``embed_texts`` memoised on the inputs' content (a SHA-1 of every
    array's bytes and shape, or of the token lists), least recently used entries dropped past ``capacity``.

    Content keys, not object ids: corrupted motions are fresh arrays whose addresses numpy may reuse.
    """

    def __init__(self, evaluator, capacity: int = 192):
        self.evaluator, self.capacity = evaluator, capacity
        self._cache: OrderedDict[tuple, np.ndarray] = OrderedDict()
        self.hits = self.misses = 0

    def _lookup(self, key: tuple, compute: Callable[[], np.ndarray]) -> np.ndarray:
        if key in self._cache:
            self._cache.move_to_end(key)
            self.hits += 1
            return self._cache[key]
        self.misses += 1
        value = compute()
        self._cache[key] = value
        if len(self._cache) > self.capacity:
            self._cache.popitem(last=False)
        return value

    def embed_motions(self, motions: Sequence[np.ndarray]) -> np.ndarray:
        h = hashlib.sha1()
        for m in motions:
            a = np.ascontiguousarray(m, dtype=np.float32)
            h.update(repr(a.shape).encode())
            h.update(a.tobytes())
        return self._lookup(("m", h.hexdigest()), lambda: self.evaluator.embed_motions(motions))

    def embed_texts(self, token_lists: Sequence[Sequence[str]]) -> np.ndarray:
        key = ("t", hashlib.sha1(repr([list(t) for t in token_lists]).encode()).hexdigest())
        return self._lookup(key, lambda: self.evaluator.embed_texts(token_lists))


# ------------------------------------------------------------------ the study
def row_specs(std: np.ndarray, levels: Sequence[float] = NOISE_LEVELS) -> list[tuple[str, dict]]:
    """(row name, CorruptedGroundTruth keyword arguments) for every corruption row, noise rows first."""
    specs = [(f"noise σ={lv:g}", {"corrupt": gaussian_noise(lv, std)}) for lv in levels]
    specs += [("time reversal", {"corrupt": time_reversal}), ("captions shuffled", {"shuffle": True})]
    return specs


def run_study(evaluator, samples: Sequence[SampleLike], std: np.ndarray, reps: int,
              train_samples: Sequence[SampleLike] | None = None, levels: Sequence[float] = NOISE_LEVELS,
              clear_levels: Sequence[float] = CLEAR_LEVELS,
              seeds: tuple[int, int] = (0, 1), stability_row: str | None = None, pool: int = 32,
              diversity_times: int = 300, progress: bool = True) -> dict:  # fmt: skip
    """Rows ``{name: {metric: {"mean", "ci95"}}}`` (Real first), FID(real train, real test), stability.

    ``stability_row`` (default: the middle noise level) is re-run with ``seeds[1]``; the Real row of that
    run is the second seed's Real row.
    """
    from tqdm import tqdm

    def cfg(seed: int) -> ProtocolConfig:
        return ProtocolConfig(reps=reps, seed=seed, pool=pool, diversity_times=diversity_times,
                              multimodality=False)  # fmt: skip

    evaluator = evaluator if isinstance(evaluator, CachedEvaluator) else CachedEvaluator(evaluator)
    specs = row_specs(std, levels)
    stability_row = stability_row or specs[len(levels) // 2][0]
    if stability_row not in dict(specs):
        raise TrustmotionError(f"stability row {stability_row!r} is not one of {[n for n, _ in specs]}")
    rows, results, seconds = {}, {}, {}
    train_fid = None
    bar = tqdm(specs, desc="corruption rows", unit="row", disable=not progress)
    for k, (name, kwargs) in enumerate(bar):
        bar.set_postfix_str(name)
        c, t0 = cfg(seeds[0]), time.time()
        res = run_protocol(evaluator, samples, CorruptedGroundTruth(samples, c, **kwargs), c,
                           train_samples=train_samples if k == 0 else None, progress=False)  # fmt: skip
        seconds[name] = time.time() - t0
        if k == 0:
            rows["Real"], train_fid, config = res["rows"]["real"], res["fid_real_train_vs_test"], res["config"]
        rows[name], results[name] = res["rows"]["generated"], res
    c, t0 = cfg(seeds[1]), time.time()
    again = run_protocol(evaluator, samples, CorruptedGroundTruth(samples, c, **dict(specs)[stability_row]), c,
                         progress=False)  # fmt: skip
    seconds[f"{stability_row} (seed {seeds[1]})"] = time.time() - t0
    stability = {
        "seeds": list(seeds), "row": stability_row,
        "rows": {"Real": (rows["Real"], again["rows"]["real"]),
                 stability_row: (rows[stability_row], again["rows"]["generated"])},
    }  # fmt: skip
    return {"rows": rows, "fid_real_train_vs_test": train_fid, "stability": stability, "levels": list(levels),
            "clear_levels": [lv for lv in clear_levels if lv in levels],
            "config": config, "seconds": seconds, "n_samples": len(samples), "reps": reps,
            "cache": {"hits": evaluator.hits, "misses": evaluator.misses}}  # fmt: skip


# ------------------------------------------------------------------ verdicts
def monotonic(rows: dict, levels: Sequence[float]) -> dict[str, dict]:
    """Along Real → noise σ=levels: each metric's means, the steps where the mean moves the wrong way (or not
    at all), and the steps whose neighbouring 95% intervals overlap. FID and MM-Dist should rise, R@k fall."""
    chain = ["Real"] + [f"noise σ={lv:g}" for lv in levels]
    out = {}
    for key, sign in (("fid", 1), ("r_precision_top1", -1), ("r_precision_top2", -1),
                      ("r_precision_top3", -1), ("mm_dist", 1)):  # fmt: skip
        cells = [rows[n][key] for n in chain]
        wrong, touching = [], []
        for (na, a), (nb, b) in zip(zip(chain, cells, strict=True), zip(chain[1:], cells[1:], strict=True),
                                    strict=False):  # fmt: skip
            step = f"{na} → {nb}"
            if sign * (b["mean"] - a["mean"]) <= 0:
                wrong.append(step)
            if abs(b["mean"] - a["mean"]) <= (a["ci95"] or 0.0) + (b["ci95"] or 0.0):  # None: one repetition
                touching.append(step)
        out[key] = {"means": [c["mean"] for c in cells], "monotonic": not wrong, "wrong_steps": wrong,
                    "intervals_disjoint": not touching, "overlapping_steps": touching}  # fmt: skip
    return out


def mono_lines(rows: dict, levels: Sequence[float], what: str) -> list[str]:
    """The Markdown verdict lines for one chain Real → σ levels."""
    chain = " → ".join(["Real"] + [f"σ={lv:g}" for lv in levels])
    lines = ["", f"Monotonic degradation over {what} ({chain}):", ""]
    for key, label, word in (("fid", "FID", "rises"), ("r_precision_top3", "R@3", "falls"),
                             ("r_precision_top2", "R@2", "falls"), ("r_precision_top1", "R@1", "falls"),
                             ("mm_dist", "MM-Dist", "rises")):  # fmt: skip
        m = monotonic(rows, levels)[key]
        means = " → ".join(f"{x:.3f}" for x in m["means"])
        verdict = "**yes**, at every step" if m["monotonic"] else f"**no**: not at {', '.join(m['wrong_steps'])}"
        sep = "all disjoint" if m["intervals_disjoint"] else f"overlapping at {', '.join(m['overlapping_steps'])}"
        lines.append(f"- {label} {word}: {verdict} ({means}); neighbouring 95% intervals {sep}.")
    return lines


def overlaps(a: dict, b: dict) -> bool:
    return abs(a["mean"] - b["mean"]) <= (a["ci95"] or 0.0) + (b["ci95"] or 0.0)  # None: one repetition


# ------------------------------------------------------------------ the report
def table(rows: dict[str, dict]) -> str:
    head = "| Row | " + " | ".join(h for _, h in COLUMNS) + " |"
    sep = "|---|" + "---:|" * len(COLUMNS)
    return "\n".join([head, sep] + [f"| {name} | " + " | ".join(cell(m[k]) for k, _ in COLUMNS) + " |"
                                    for name, m in rows.items()])  # fmt: skip


def report(study: dict, command: str, machine: dict, data: str, split: str, evaluator_name: str,
           wall: float) -> str:  # fmt: skip
    rows, levels, reps = study["rows"], study["levels"], study["reps"]
    real, pool = rows["Real"], study["config"]["pool_used"]
    tf = study["fid_real_train_vs_test"]
    below = [lv for lv in levels if rows[f"noise σ={lv:g}"]["fid"]["mean"] < tf]
    where = (f"above the σ={below[-1]:g} row's FID" if below else "below every noise row's FID") + (
        f" and below the σ={levels[len(below)]:g} row's" if below and len(below) < len(levels) else "")
    lines = [
        "# Is the evaluator sound? (issue 4 §3)", "",
        f"Command: `{command}`  ",
        f"Machine: {machine['cpu']} ({machine['logical_cpus']} logical CPUs, shared), torch {machine['torch']}, "
        f"{machine['threads']} thread(s), OMP_WAIT_POLICY={machine['OMP_WAIT_POLICY']}, "
        f"Python {machine['python']}  ",
        f"Date: {machine['date_utc']}; wall time {wall / 60:.1f} min  ",
        f"Corpus: `{data}`, split `{split}`, {study['n_samples']} samples; evaluator `{evaluator_name}`  ",
        f"Protocol: `trustmotion.eval.protocol.run_protocol`, **{reps} repetitions**, seed "
        f"{study['stability']['seeds'][0]}, R-precision pools of {pool}, Diversity over "
        f"{study['config']['diversity_times_used']} pairs, MultiModality off (one motion per caption); "
        "each cell is mean ± t(0.975, N−1)·s/√N (Student-t 95% interval) over the repetitions.", "",
        "Each corruption row is the protocol with a \"generator\" that returns the protocol's second, independent "
        "crop of each test clip (the crop the Real row compares against the first), corrupted: Gaussian noise "
        "of σ corpus standard deviations (`Std.npy`) on every feature of every frame; the frames in reverse "
        "order (features as stored, velocities not negated); or each caption given another sample's "
        "uncorrupted crop (a derangement of the repetition's set, so the motion set is unchanged).", "",
        "## Real vs real", "",
        f"- R-precision of real test pairs: top-1 {cell(real['r_precision_top1'])}, top-2 "
        f"{cell(real['r_precision_top2'])}, top-3 {cell(real['r_precision_top3'])}; chance with pools of {pool} "
        f"is {1 / pool:.3f} / {2 / pool:.3f} / {3 / pool:.3f} (top-3 is "
        f"{real['r_precision_top3']['mean'] * pool / 3:.1f}× chance).",
        f"- FID(real train, real test) = {study['fid_real_train_vs_test']:.3f} (one crop per sample of each split); "
        f"FID between two independent crops of the test clips (Real row) = {cell(real['fid'])}.",
        f"- FID(real train, real test) is {where}: train and test are different clips, while the Real row "
        "compares two crops of the same clips.", "",
        "## Sensitivity to corrupted real motions", "", table(rows), "",
        f"FID(real train, real test) = {study['fid_real_train_vs_test']:.3f}.",
    ]  # fmt: skip
    lines += mono_lines(rows, levels, "every noise level")
    clear = [lv for lv in study.get("clear_levels") or [] if lv in levels]
    if clear and clear != list(levels):
        lines += mono_lines(rows, clear, "the clearly separated levels")
    rev, shuf = rows["time reversal"], rows["captions shuffled"]
    lines += [
        "", "Other corruptions:", "",
        f"- Time reversal: FID {cell(rev['fid'])}, R@3 {cell(rev['r_precision_top3'])} (Real: "
        f"{cell(real['fid'])}, {cell(real['r_precision_top3'])}): the frames are real poses, so only the "
        "temporal order (and the velocity channels it contradicts) can move these numbers.",
        f"- Captions shuffled: R@3 {cell(shuf['r_precision_top3'])} (chance {3 / pool:.3f}), MM-Dist "
        f"{cell(shuf['mm_dist'])}; its FID {cell(shuf['fid'])} stays at the Real level by construction (the "
        "motion set is the real one, only the pairing is broken), so this row tests the text side of the judge.",
        "", "## Stability across protocol seeds", "",
    ]  # fmt: skip
    st = study["stability"]
    s0, s1 = st["seeds"]
    head = "| Row | seed | " + " | ".join(h for _, h in COLUMNS) + " |"
    lines += [head, "|---|---:|" + "---:|" * len(COLUMNS)]
    verdicts = []
    for name, (a, b) in st["rows"].items():
        lines.append(f"| {name} | {s0} | " + " | ".join(cell(a[k]) for k, _ in COLUMNS) + " |")
        lines.append(f"| {name} | {s1} | " + " | ".join(cell(b[k]) for k, _ in COLUMNS) + " |")
        verdicts += [(name, label, overlaps(a[k], b[k])) for k, label in COLUMNS]
    bad = [f"{n} {lab}" for n, lab, ok in verdicts if not ok]
    lines += ["", f"The full protocol (Real row and the `{st['row']}` row) repeated with seeds {s0} and {s1} "
              "(different crops, captions, order, pools and noise): "
              + ("all 95% intervals overlap." if not bad else
                 f"intervals overlap except for {', '.join(bad)}."), ""]  # fmt: skip
    secs = study["seconds"]
    lines += ["## Timing", "", "| Run | seconds | s / repetition |", "|---|---:|---:|"]
    lines += [f"| {n} | {s:.0f} | {s / reps:.1f} |" for n, s in secs.items()]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ command line
def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=DEFAULT_DATA, help=f"corpus folder (default {DEFAULT_DATA})")
    p.add_argument("--split", default="test")
    p.add_argument("--reps", type=int, default=20, help="repetitions per protocol run (default 20)")
    p.add_argument("--evaluator", type=Path, help="evaluator checkpoint (default: the bundled Bandai one)")
    p.add_argument("--levels", type=float, nargs="+", default=list(NOISE_LEVELS),
                   help="noise levels in corpus standard deviations (default %(default)s)")
    p.add_argument("--clear-levels", type=float, nargs="+", default=list(CLEAR_LEVELS),
                   help="the subset the monotonicity claim is stated on (default %(default)s)")
    p.add_argument("--seeds", type=int, nargs=2, default=(0, 1), help="main and stability protocol seeds")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"Markdown report (default {DEFAULT_OUT.name})")
    p.add_argument("--json", type=Path, help="also write the study as JSON")
    args = p.parse_args(argv)

    import torch

    torch.set_num_threads(args.threads)
    from trustmotion.data.humanml3d import load_split, load_statistics
    from trustmotion.eval import DEFAULT_EVALUATOR
    from trustmotion.eval.evaluator import load_evaluator

    if args.reps < 2:
        raise TrustmotionError(f"--reps must be at least 2 for an interval, got {args.reps}")
    t0 = time.time()
    path = args.evaluator or DEFAULT_EVALUATOR
    evaluator = load_evaluator(path)
    _, std = load_statistics(args.data)
    samples = load_split(args.data, args.split, progress=True)
    train = load_split(args.data, "train", progress=True) if args.split != "train" else None
    study = run_study(evaluator, samples, std, args.reps, train_samples=train, levels=args.levels,
                      clear_levels=args.clear_levels, seeds=tuple(args.seeds))
    command = command_line("evaluator.py", argv)
    text = report(study, command, machine_info(), str(args.data), args.split, path.name, time.time() - t0)
    print(text)
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}", file=sys.stderr)
    if args.json:
        import json

        args.json.write_text(json.dumps(study, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
