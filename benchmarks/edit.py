"""Motion editing (issue 34, ``trustmotion.methods.edit``) on the corpus: each mode against its naive baseline.

For every repetition, ``--n`` clips of the split (at least 80 frames, the first 196 of longer ones) with one of
their captions, drawn per repetition; every mode edits each clip under its own caption:

- in-betweening: the first and last 20 frames kept, the rest generated; baseline: linear interpolation of the
  features between the two kept ends;
- completion: the first 40 frames kept (2 s), the rest generated;
- body part: the lower body kept (MDM's mask), the upper body generated; baseline: copy-paste, the lower body
  pasted onto the unedited generator's motion for the caption;
- root path: the clip's own root path on the floor, for clips whose root travels at least a metre;
- and the unedited generator (the caption and length alone), on all clips and on the travelling ones.

Measured per row (mean ± Student-t 95% over repetitions): FID and R@3 of the whole edited clips against the
real clips (the project's evaluator, R-precision pool 32), the largest constraint error (cm), and the jerk
(m/s^3, mean over joints) at the seams (the four jerk frames spanning each seam) against the real clip's at the
same frames, and over the whole motion.

    python benchmarks/edit.py measure --model dip --split val --smooth 0 12:0.01:10 6:0.03:3 --reps 3 --store S
    python benchmarks/edit.py measure --model dip --split test --reps 5 --store benchmarks/results/edit_dip.json
    python benchmarks/edit.py report benchmarks/results/edit_dip.json benchmarks/results/edit_mdm.json \\
        --out benchmarks/edit.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads: idle threads sleep, not spin

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import command_line, fmt_ci, machine_info, markdown_table, mean_ci  # noqa: E402

DEFAULT_DATA = Path("/work/corpus/bandai")
MIN_FRAMES, MAX_FRAMES, KEEP_ENDS, KEEP_START, MIN_TRAVEL = 80, 196, 20, 40, 1.0
POOL = 32


def draw_clips(samples: list[Any], n: int, rng: np.random.Generator) -> list[tuple[Any, np.ndarray, str, list]]:
    """``n`` (sample, features, caption, tokens) of clips with at least MIN_FRAMES frames."""
    from trustmotion.eval.sampling import caption_text, sample_tokens

    pool = [s for s in samples if len(s.features) >= MIN_FRAMES]
    picks = rng.choice(len(pool), min(n, len(pool)), replace=False)
    out = []
    for i in picks:
        s = pool[int(i)]
        c = int(rng.integers(len(s.captions)))
        out.append((s, np.asarray(s.features[:MAX_FRAMES], np.float32), caption_text(s, c), sample_tokens(s, c)))
    return out


def clip_path(f: np.ndarray) -> np.ndarray | None:
    """The clip's root path on the floor (T, 2), or None when it travels less than MIN_TRAVEL metres."""
    from trustmotion.motion.features import recover_root

    _, root = recover_root(f.astype(np.float64))
    xz = root[:, [0, 2]]
    return xz if np.linalg.norm(np.diff(xz, axis=0), axis=1).sum() >= MIN_TRAVEL else None


def linear_inbetween(f: np.ndarray) -> np.ndarray:
    x = f.copy()
    a, b = KEEP_ENDS - 1, len(f) - KEEP_ENDS
    w = np.linspace(0, 1, b - a + 1)[1:-1, None]
    x[a + 1: b] = (1 - w) * f[a] + w * f[b]
    return x


def seam_jerk(joints: np.ndarray, seams: list[int]) -> float:
    from trustmotion.methods.edit import jerk

    j = jerk(joints)
    idx = sorted({k for s in seams for k in range(s - 3, s + 1) if 0 <= k < len(j)})
    return float(j[idx].mean()) if idx else float("nan")


def parse_smooth(spec: str) -> tuple[int, float, float]:
    """``frames[:near:far]`` (``methods.edit.smooth_seams``' arguments; left out: its defaults); ``0``: none."""
    from trustmotion.errors import TrustmotionError
    from trustmotion.methods.edit import SEAM_FAR_WEIGHT, SEAM_NEAR_WEIGHT, check_smoothing

    parts = spec.split(":")
    try:
        if len(parts) not in (1, 3):
            raise ValueError
        frames = int(parts[0])
        near, far = (float(parts[1]), float(parts[2])) if len(parts) == 3 else (SEAM_NEAR_WEIGHT, SEAM_FAR_WEIGHT)
        check_smoothing(frames, near, far)
    except (ValueError, TrustmotionError) as exc:
        raise SystemExit(f"--smooth takes frames or frames:near:far (frames >= 0, weights > 0), got {spec!r}"
                         + (f": {exc}" if str(exc) else "")) from None
    return frames, near, far


def measure_rep(gen: Any, evaluator: Any, clips: list, seed: int, smooths: list[str], batch: int) -> dict[str, Any]:
    from trustmotion.methods import edit as E
    from trustmotion.metrics import fid, r_precision
    from trustmotion.motion.features import features_to_joints

    prompts = [c[2] for c in clips]
    real = [c[1] for c in clips]
    text = evaluator.embed_texts([c[3] for c in clips])
    paths = [clip_path(f) for f in real]
    travel = [k for k, xz in enumerate(paths) if xz is not None]
    real_joints = [features_to_joints(f) for f in real]  # for the real clips' jerk at each row's seams
    every = list(range(len(clips)))

    def generate(constraints: list[Any], idx: list[int], default: bool = False) -> list[np.ndarray]:
        """Edited motions, with the default smoothing or (for the rows that smooth after, per setting) none."""
        out: list[np.ndarray] = []
        for a in range(0, len(idx), batch):
            part = idx[a: a + batch]
            out += E.edit_generate(gen, [prompts[k] for k in part], [constraints[k] for k in part], seed=seed + a,
                                   smooth=E.SEAM_SMOOTH_FRAMES if default else 0).features
        return out

    def plain(idx: list[int]) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for a in range(0, len(idx), batch):
            part = idx[a: a + batch]
            out += gen.generate([prompts[k] for k in part], [len(real[k]) for k in part], seed=seed + a).features
        return out

    def row(motions: list[np.ndarray], idx: list[int], constraints: list[Any] | None = None,
            seams: list[list[int]] | None = None, part: slice | None = None) -> dict[str, float]:  # fmt: skip
        """Metrics of ``motions`` (one per clip of ``idx``); FID and R@3 over frames ``part`` of each (the
        generated segment), against the real clips' same frames."""
        cut = (lambda x, n: x[part.start: n + part.stop]) if part is not None else (lambda x, n: x)
        emb = evaluator.embed_motions([cut(m, len(m)) for m in motions])
        ref = evaluator.embed_motions([cut(real[k], len(real[k])) for k in idx])
        out = {"fid": fid(ref, emb), "r3": float(r_precision(text[idx], emb, pool=min(POOL, len(idx)))[2]),
               "n": len(idx)}
        joints = [features_to_joints(m) for m in motions]
        out["jerk"] = float(np.mean([E.jerk(j).mean() for j in joints]))
        if seams is not None:
            out["seam_jerk"] = float(np.nanmean([seam_jerk(j, s) for j, s in zip(joints, seams, strict=True)]))
            out["seam_jerk_real"] = float(np.nanmean([seam_jerk(real_joints[k], s)
                                                      for k, s in zip(idx, seams, strict=True)]))
        if constraints is not None:
            errs = [E.constraint_error(constraints[k], m) for k, m in zip(idx, motions, strict=True)]
            out["error_cm"] = float(max(v for e in errs for v in e.values() if v is not None))
        return out

    rows: dict[str, dict[str, float]] = {}
    inb = [E.inbetween(f[:KEEP_ENDS], f[-KEEP_ENDS:], len(f) - 2 * KEEP_ENDS) for f in real]
    com = [E.completion(f[:KEEP_START], len(f) - KEEP_START) for f in real]
    body = [E.body_part(f, "lower") for f in real]
    path: list[Any] = [None] * len(clips)
    for k in travel:
        path[k] = E.root_path(paths[k], len(real[k]))[0]
    seams_inb, seams_com = [E.seam_frames(c) for c in inb], [E.seam_frames(c) for c in com]
    middle, rest = slice(KEEP_ENDS, -KEEP_ENDS), slice(KEEP_START, 0)
    free = plain(every)
    rows["unedited generator"] = row(free, every)
    rows["unedited generator, middle frames"] = row(free, every, seams=seams_inb, part=middle)
    rows["baseline: linear in-betweening"] = row([linear_inbetween(f) for f in real], every, inb, seams_inb, middle)
    raw_inb, raw_com = generate(inb, every), generate(com, every)

    def smoothed(raw: list[np.ndarray], constraints: list[Any], spec: str) -> list[np.ndarray]:
        frames, near, far = parse_smooth(spec)
        return [E.smooth_seams(x, c, frames, near=near, far=far) for x, c in zip(raw, constraints, strict=True)]

    for spec in smooths:
        rows[f"in-betweening, smooth {spec}"] = row(smoothed(raw_inb, inb, spec), every, inb, seams_inb, middle)
    rows["unedited generator, frames after 2 s"] = row(free, every, seams=seams_com, part=rest)
    for spec in smooths:
        rows[f"completion, smooth {spec}"] = row(smoothed(raw_com, com, spec), every, com, seams_com, rest)
    pasted = []
    cols = E.joint_columns(E.LOWER_BODY)
    for f, g in zip(real, free, strict=True):
        x = g.copy()
        x[:, cols] = f[:, cols]
        pasted.append(x)
    rows["baseline: copy-paste lower body"] = row(pasted, every, body)
    rows["body part (lower kept)"] = row(generate(body, every, default=True), every, body)
    rows["unedited generator, travelling clips"] = row([free[k] for k in travel], travel)
    rows["root path (travelling clips)"] = row(generate(path, travel, default=True), travel, path)
    rows["real clips (seams at the in-betweening's)"] = row(real, every, seams=seams_inb)
    return rows


def measure(args: argparse.Namespace) -> dict[str, Any]:
    import torch

    from trustmotion.data.humanml3d import load_split
    from trustmotion.eval import DEFAULT_EVALUATOR
    from trustmotion.eval.evaluator import load_evaluator
    from trustmotion.generation.pipeline import load_generator

    for spec in args.smooth:  # before the first repetition's generation, not after it
        parse_smooth(spec)
    torch.set_num_threads(args.threads)
    gen = load_generator(args.model, precision=args.precision)
    evaluator = load_evaluator(DEFAULT_EVALUATOR)
    samples = load_split(args.data, args.split)
    store: dict[str, Any] = {"model": args.model, "generator": f"{gen.path.name} (step {gen.step})",
                             "split": args.split, "n": args.n, "smooths": args.smooth, "precision": args.precision,
                             "seed": args.seed,
                             "per_rep": [], "seconds": 0.0}
    if args.resume and args.store.is_file():
        old = json.loads(args.store.read_text())
        if any(old.get(k) != store[k] for k in ("model", "generator", "split", "n", "smooths", "precision", "seed")):
            raise SystemExit(f"{args.store} was measured with other settings; remove it or drop --resume")
        store["per_rep"], store["seconds"] = old["per_rep"], old["seconds"]
    t0 = time.perf_counter() - store["seconds"]
    for rep in range(len(store["per_rep"]), args.reps):
        clips = draw_clips(samples, args.n, np.random.default_rng([args.seed, rep]))
        store["per_rep"].append(measure_rep(gen, evaluator, clips, args.seed * 1000 + rep * 101, args.smooth,
                                            args.batch))
        store.update(reps=len(store["per_rep"]), seconds=time.perf_counter() - t0, machine=machine_info(),
                     command=command_line("edit.py", args.argv))
        tmp = args.store.with_suffix(".tmp")
        tmp.write_text(json.dumps(store, indent=1) + "\n")
        tmp.replace(args.store)
        print(f"repetition {rep + 1}/{args.reps} done ({store['seconds']:.0f} s)", file=sys.stderr)
    return store


COLUMNS = (("fid", "FID ↓", 3), ("r3", "R@3 ↑", 3), ("error_cm", "kept: largest error (cm)", 2),
           ("seam_jerk", "seam jerk (m/s³)", 3), ("seam_jerk_real", "real clip's jerk there", 3),
           ("jerk", "jerk, whole motion", 3))


def table(store: dict[str, Any]) -> str:
    """One store as its command and machine line and its table (RESULTS.md renders it: benchmarks/results_md.py)."""
    m = store["machine"]
    lines = [f"{store['generator']} on the {store['split']} split, {store['reps']} repetitions of {store['n']} clips "
             f"(mean ± 95% interval over repetitions); command: `{store['command']}`; {m['cpu']} ({m['cpu_flags']}), "
             f"{m['logical_cpus']} logical CPUs, torch {m['torch']}, {store['seconds'] / 60:.0f} min.", ""]
    rows = []
    for name in store["per_rep"][0]:
        cells: list[Any] = [name, int(store["per_rep"][0][name]["n"])]
        for key, _, digits in COLUMNS:
            vals = [r[name][key] for r in store["per_rep"] if key in r[name]]
            if not vals:
                cells.append("-")
            elif key == "error_cm":
                cells.append(f"{max(vals):.2g}")
            else:
                cells.append(fmt_ci(*mean_ci(vals), digits=digits))
        rows.append(cells)
    return "\n".join([*lines, markdown_table(["row", "clips", *[c[1] for c in COLUMNS]], rows)])


def report(stores: list[dict[str, Any]], paths: list[str]) -> str:
    out = ["# Motion editing", "", "Produced by `python benchmarks/edit.py report " + " ".join(paths) + "`; "
           "`benchmarks/edit.py`'s docstring says what each row and column is.", ""]
    for s in stores:
        out += [f"## {s['model']} ({s['split']})", "", table(s), ""]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("measure")
    m.add_argument("--model", default="dip")
    m.add_argument("--data", type=Path, default=DEFAULT_DATA)
    m.add_argument("--split", default="test")
    m.add_argument("--n", type=int, default=128)
    m.add_argument("--reps", type=int, default=5)
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--smooth", nargs="+", default=["0", "20:0.01:10"],
                   help="seam smoothing, frames[:near:far] each (0: none), a row each (applied to the same generated "
                        "motions); body part and root path rows use the default")
    m.add_argument("--precision", default="fp32")
    m.add_argument("--batch", type=int, default=64)
    m.add_argument("--threads", type=int, default=2)
    m.add_argument("--store", type=Path, required=True)
    m.add_argument("--resume", action="store_true")
    r = sub.add_parser("report")
    r.add_argument("stores", type=Path, nargs="+")
    r.add_argument("--out", type=Path)
    args = p.parse_args(argv)
    args.argv = argv
    if args.cmd == "measure":
        measure(args)
        return 0
    text = report([json.loads(s.read_text()) for s in args.stores], [str(s) for s in args.stores])
    if args.out:
        args.out.write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
