"""`trustmotion evaluator train ...` (the judge) and `trustmotion evaluate ...` (the protocol).

The generator evaluated by `trustmotion evaluate` comes from
``trustmotion.cli.generator_options.evaluation_generator(args)`` (a callable
``generate(texts, lengths, seed) -> list[(T_i, 263) un-normalised features]``); its switches (model, guidance,
steps, precision, ReAlign, ...) come from ``add_generator_arguments``, shared with `trustmotion generate`, so
method issues only add flags there.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from trustmotion.cli import add_group
from trustmotion.errors import OutputExistsError, TrustmotionError
from trustmotion.eval import DEFAULT_CONTENT_JUDGE, DEFAULT_EVALUATOR

# the default protocol finishes in minutes on 2 CPU cores; --paper is the papers' (MDM's evaluation script)
# (the bundled DiP, fp32, on a 2-core AVX2-only CPU: 888 motions, about 6 minutes; MDM's 50 steps take longer)
QUICK = {"reps": 1, "mm_reps": 1, "mm_texts": 10, "sort_lengths": True}
PAPER = {"reps": 20, "mm_reps": None, "mm_texts": 100, "sort_lengths": False}
AUTO_JSON = Path("<new run folder>")


def register(subparsers: argparse._SubParsersAction) -> None:
    sub = add_group(subparsers, "evaluator", help="the evaluator (the judge `evaluate` uses): train one")

    tr = sub.add_parser(
        "train", help="train the T2M-style evaluator on a corpus's train split",
        description="Contrastive training of the text and motion encoders used by `trustmotion evaluate`; "
        "writes a safetensors checkpoint, a .json recipe beside it and a JSONL log.",
    )  # fmt: skip
    tr.add_argument("--data", type=Path, required=True, help="corpus folder (HumanML3D layout)")
    tr.add_argument("--out", type=Path, required=True, help="output checkpoint (.safetensors)")
    tr.add_argument("--config", type=Path, help="a YAML path with 'model:' and 'train:' sections, or a name "
                    "of the package's configs/eval/ (the bundled evaluator's: evaluator)")  # fmt: skip
    tr.add_argument("--epochs", type=int, help="override train.epochs")
    tr.add_argument("--seed", type=int, help="override train.seed")
    tr.add_argument("--lr", type=float, help="override train.lr")
    tr.add_argument("--batch-size", type=int, help="override train.batch_size")
    tr.add_argument("--threads", type=int, help="override train.threads (torch CPU threads)")
    tr.add_argument("--group-by", help="labels.json keys whose equal values are not negatives, comma-separated "
                    "(e.g. content,style); overrides the config's group_by")  # fmt: skip
    tr.add_argument("--run-dir", type=Path, help="checkpoints and log.jsonl (default: <out>.run); a killed run "
                    "started again with the same arguments resumes from its last epoch")
    tr.add_argument("--overwrite", action="store_true", help="train again and replace an existing checkpoint "
                    "(its run folder's checkpoints are removed)")
    tr.add_argument("--json", action="store_true", help="print the training summary as JSON")
    tr.set_defaults(handler=_train_evaluator)

    tc = sub.add_parser(
        "train-content", help="train the content judge (which corpus content a motion shows) on a corpus",
        description="Train the motion-only content classifier on the train split's labels.json contents, keep "
        "the weights with the best val top-1; writes a safetensors file and a .json recipe beside it.",
    )  # fmt: skip
    tc.add_argument("--data", type=Path, required=True, help="corpus folder with labels.json (HumanML3D layout)")
    tc.add_argument("--out", type=Path, required=True, help="output file (.safetensors)")
    tc.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="training or model options, e.g. steps=2000 hidden=96 (ContentTrainConfig, ContentConfig)")
    tc.add_argument("--threads", type=int, help="torch CPU threads")
    tc.add_argument("--run-dir", type=Path, help="checkpoints and log.jsonl (default: <out>.run); a killed run "
                    "started again with the same arguments resumes")
    tc.add_argument("--overwrite", action="store_true", help="train again and replace an existing file")
    tc.add_argument("--json", action="store_true", help="print the training summary as JSON")
    tc.set_defaults(handler=_train_content)

    ev = subparsers.add_parser(
        "evaluate", help="the HumanML3D-style protocol (R-precision, FID, MM-Dist, Diversity, MultiModality)",
        description="Evaluate a generator on a corpus split over N repetitions with the evaluator; prints the "
        "paper-style table (mean ± 95% interval) and optionally writes the JSON result.",
    )  # fmt: skip
    ev.add_argument("--data", type=Path, required=True, help="corpus folder (HumanML3D layout)")
    ev.add_argument("--split", default="test", help="split to evaluate (default test)")
    ev.add_argument("--reps", type=int, default=None,
                    help=f"repetitions (default {QUICK['reps']}; --paper: {PAPER['reps']})")
    ev.add_argument("--paper", action="store_true",
                    help=f"the papers' full protocol: {PAPER['reps']} repetitions with MultiModality over "
                         f"{PAPER['mm_texts']} texts in each (hours on 2 CPU cores); the default is a quick protocol "
                         f"({QUICK['reps']} repetition, MultiModality over {QUICK['mm_texts']} texts, length-sorted "
                         "batches) that finishes in minutes")
    sel = ev.add_mutually_exclusive_group()
    sel.add_argument("--subset", help="ids to evaluate: a file with one id a line, or comma-separated ids")
    sel.add_argument("--where", help="labels.json condition(s), e.g. unsafe=true or content=kick,style=normal")
    ev.add_argument("--evaluator", type=Path, help=f"evaluator checkpoint (default {DEFAULT_EVALUATOR.name})")
    ev.add_argument("--seed", type=int, default=0, help="protocol seed (crops, captions, generator seeds)")
    ev.add_argument("--mm-texts", type=int, default=None,
                    help=f"MultiModality texts (default {QUICK['mm_texts']}; --paper: {PAPER['mm_texts']})")
    ev.add_argument("--mm-generations", type=int, default=30, help="generations per text (default 30)")
    ev.add_argument("--mm-reps", type=int, default=None, help="compute MultiModality in the first K "
                    f"repetitions only (default {QUICK['mm_reps']}; --paper: all)")  # fmt: skip
    ev.add_argument("--no-multimodality", action="store_true", help="skip MultiModality (saves 3000 "
                    "generations per repetition)")  # fmt: skip
    ev.add_argument("--batch", type=int, default=64, help="prompts per generator call (default 64)")
    ev.add_argument("--sort-lengths", action=argparse.BooleanOptionalAction, default=None,
                    help="batch prompts in order of length: each batch is padded to a nearby length (faster; "
                         "other noise draws than the shuffled order; default on in the quick protocol, off with "
                         "--paper so stored results reproduce)")
    ev.add_argument("--no-train-fid", action="store_true", help="skip FID(real train, real test)")
    ev.add_argument("--content-judge", type=Path, default=None,
                    help="content judge for content accuracy (default: the bundled one, where the corpus has "
                    "labels.json contents)")
    ev.add_argument("--no-content", action="store_true", help="skip content accuracy")
    ev.add_argument("--json", type=Path, metavar="OUT", nargs="?", const=AUTO_JSON,
                    help="write the JSON result to OUT (without OUT: result.json in a new numbered folder under "
                         "./generated)")
    ev.add_argument("--overwrite", action="store_true", help="replace the --json file if it exists")
    ev.set_defaults(handler=_evaluate)
    from trustmotion.cli.generator_options import add_generator_arguments

    add_generator_arguments(ev)


def _load_yaml(name_or_path: Path | None) -> dict:
    import yaml

    from trustmotion.paths import config_path

    if name_or_path is None:
        return {}
    path = config_path("eval", name_or_path)
    if not path.is_file():
        raise TrustmotionError(f"--config: file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise TrustmotionError(f"--config {path}: not valid YAML ({exc})") from exc
    if not isinstance(data, dict) or set(data) - {"model", "train", "group_by"}:
        raise TrustmotionError(f"--config {path}: expected only 'model:', 'train:' and 'group_by:' sections")
    return data


def _groups(samples, labels: dict, keys: list[str]) -> list | None:
    if not keys:
        return None
    if not labels:
        raise TrustmotionError("--group-by needs labels.json in the corpus folder; none was found")
    out = []
    for s in samples:
        meta = labels.get(getattr(s, "clip_id", s.id), {})
        out.append(tuple(str(meta.get(k)) for k in keys) if all(k in meta for k in keys) else None)
    return out


def _train_content(args: argparse.Namespace) -> int:
    from dataclasses import fields

    import torch

    from trustmotion.cli import print_json
    from trustmotion.data.humanml3d import load_split
    from trustmotion.eval.content import ContentConfig, ContentTrainConfig, corpus_contents, train_content_judge
    from trustmotion.train.loop import parse_overrides

    if args.out.exists() and not args.overwrite:
        raise OutputExistsError(args.out)
    if args.out.suffix != ".safetensors":
        raise TrustmotionError(f"--out {args.out}: the file name must end in .safetensors")
    if args.threads:
        torch.set_num_threads(args.threads)
    options = parse_overrides(args.set)
    model_keys = {f.name for f in fields(ContentConfig)} - {"labels"}
    train_keys = {f.name for f in fields(ContentTrainConfig)}
    unknown = sorted(set(options) - model_keys - train_keys)
    if unknown:
        raise TrustmotionError(f"--set: unknown option {unknown[0]!r}")
    cfg = ContentConfig(**{k: v for k, v in options.items() if k in model_keys})
    train_cfg = ContentTrainConfig(**{k: v for k, v in options.items() if k in train_keys})
    splits = {}
    for split in ("train", "val"):
        samples = load_split(args.data, split, progress=True)
        labels = corpus_contents(args.data, samples)
        kept = [(s, c) for s, c in zip(samples, labels, strict=True) if c is not None]
        if not kept:
            raise TrustmotionError(f"{args.data}: no {split} sample has a content label in labels.json")
        splits[split] = ([s for s, _ in kept], [c for _, c in kept])
    recipe = {"command": "trustmotion " + " ".join(shlex.quote(a) for a in args.argv), "data": str(args.data)}
    summary = train_content_judge(*splits["train"], *splits["val"], args.out, cfg, train_cfg, run_dir=args.run_dir,
                                  recipe=recipe, resume=not args.out.exists())  # fmt: skip
    if args.json:
        print_json(summary)
    else:
        b = summary["best"]
        print(f"wrote {args.out} (step {summary['best_step']}: val top-1 {b['val_top1']:.3f}, top-3 "
              f"{b['val_top3']:.3f}, {summary['contents']} contents; {summary['seconds']:.0f} s)")
    return 0


def _train_evaluator(args: argparse.Namespace) -> int:
    import numpy as np

    from trustmotion.cli import print_json
    from trustmotion.data.humanml3d import load_labels, load_split
    from trustmotion.eval.evaluator import EvaluatorConfig
    from trustmotion.eval.train_evaluator import TrainConfig, train_evaluator

    if args.out.exists() and not args.overwrite:
        raise TrustmotionError(f"--out {args.out} exists; pass --overwrite to replace it")
    if args.out.suffix != ".safetensors":
        raise TrustmotionError(f"--out {args.out}: the checkpoint name must end in .safetensors")
    raw = _load_yaml(args.config)
    model_cfg = EvaluatorConfig.from_dict(raw.get("model") or {})
    train_dict = dict(raw.get("train") or {})
    for flag, key in (("epochs", "epochs"), ("seed", "seed"), ("lr", "lr"), ("batch_size", "batch_size"),
                      ("threads", "threads")):  # fmt: skip
        if getattr(args, flag) is not None:
            train_dict[key] = getattr(args, flag)
    train_cfg = TrainConfig.from_dict(train_dict)
    group_by = args.group_by if args.group_by is not None else raw.get("group_by")
    keys = [k.strip() for k in group_by.split(",")] if isinstance(group_by, str) else list(group_by or [])
    keys = [k for k in keys if k]

    train = load_split(args.data, "train", progress=True)
    held_out = None
    if (args.data / "val.txt").is_file():
        val = load_split(args.data, "val", progress=True)
    else:  # no val split: hold out 10% of train, by a seeded draw, and say so in the recipe
        idx = np.random.default_rng(train_cfg.seed).permutation(len(train))
        cut = max(2, len(train) // 10)
        val, train = [train[i] for i in idx[:cut]], [train[i] for i in idx[cut:]]
        held_out = len(val)
    labels = load_labels(args.data)
    recipe = {
        "command": "trustmotion " + " ".join(shlex.quote(a) for a in args.argv),
        "data": str(args.data), "config_file": str(args.config) if args.config else None,
        "group_by": keys, "val_held_out_from_train": held_out,
    }  # fmt: skip
    summary = train_evaluator(
        train, val, args.out, model_cfg, train_cfg,
        train_groups=_groups(train, labels, keys), val_groups=_groups(val, labels, keys),
        run_dir=args.run_dir, recipe=recipe, resume=not args.out.exists(),  # --overwrite: train again
    )  # fmt: skip
    if args.json:
        print_json(summary)
    else:
        b = summary["best"]
        print(f"wrote {args.out} (best epoch {summary['best_epoch']}: val R@1 {b['val_top1']:.3f}, "
              f"R@3 {b['val_top3']:.3f}, MM-Dist {b['val_mm_dist']:.3f}; {summary['seconds']:.0f} s)")  # fmt: skip
    return 0


def _read_subset(value: str) -> list[str]:
    path = Path(value)
    if path.is_file():
        return [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
    return [v.strip() for v in value.split(",") if v.strip()]


def _evaluate(args: argparse.Namespace) -> int:
    import torch

    from trustmotion.data.humanml3d import load_labels, load_split
    from trustmotion.eval.evaluator import load_evaluator
    from trustmotion.eval.protocol import ProtocolConfig, format_table, run_protocol, select_samples, write_result

    torch.set_num_threads(max(1, min(torch.get_num_threads(), 2)))
    preset = PAPER if args.paper else QUICK
    reps = preset["reps"] if args.reps is None else args.reps
    mm_reps = preset["mm_reps"] if args.mm_reps is None else args.mm_reps
    mm_texts = preset["mm_texts"] if args.mm_texts is None else args.mm_texts
    if reps < 1:
        raise TrustmotionError(f"--reps must be at least 1, got {reps}")
    json_out = _json_destination(args.json, args.overwrite, args.model, args.split)  # before the work, not after
    evaluator_path = args.evaluator or DEFAULT_EVALUATOR
    if not evaluator_path.is_file():
        raise TrustmotionError(f"evaluator checkpoint not found: {evaluator_path} (train one with "
                               "`trustmotion evaluator train` and pass --evaluator)")  # fmt: skip
    evaluator = load_evaluator(evaluator_path)
    from trustmotion.cli.generator_options import evaluation_generator

    generate = evaluation_generator(args)  # before the corpus loads: a bad --model fails fast
    samples = load_split(args.data, args.split, progress=True)
    labels = load_labels(args.data)
    ids = _read_subset(args.subset) if args.subset else None
    samples = select_samples(samples, ids=ids, where=args.where, labels=labels)
    train = None if args.no_train_fid or args.split == "train" else load_split(args.data, "train")
    cfg = ProtocolConfig(reps=reps, seed=args.seed, mm_texts=mm_texts,
                         mm_generations=args.mm_generations, mm_reps=mm_reps,
                         multimodality=not args.no_multimodality, generate_batch=args.batch,
                         length_sorted=preset["sort_lengths"] if args.sort_lengths is None else args.sort_lengths)
    info = {"split": args.split, "data": str(args.data), "subset": args.subset, "where": args.where,
            "evaluator": str(evaluator_path), "model": str(args.model),
            "generator": getattr(generate, "description", None)}  # fmt: skip
    info["protocol"] = "paper" if args.paper else "quick"
    judge, contents = _content_judge(args, samples)
    info["content_judge"] = None if judge is None else str(args.content_judge or DEFAULT_CONTENT_JUDGE)
    print(f"protocol: {_describe(cfg, args.paper)}", file=sys.stderr)
    result = run_protocol(evaluator, samples, generate, cfg, train_samples=train, info=info, judge=judge,
                          contents=contents)
    print(format_table(result))
    if not args.paper:
        print(f"quick protocol ({_describe(cfg, False)}); --paper runs the papers' full protocol "
              f"({PAPER['reps']} repetitions, MultiModality over {PAPER['mm_texts']} texts in each)")
    if json_out is not None:
        write_result(result, json_out, overwrite=args.overwrite)
        print(f"wrote {json_out}", file=sys.stderr)
    return 0


def _content_judge(args: argparse.Namespace, samples: list) -> tuple[object | None, list | None]:
    """The content judge and each sample's content, or (None, None) with a note where there is none to use."""
    from trustmotion.eval.content import corpus_contents, load_content_judge

    if args.no_content:
        return None, None
    contents = corpus_contents(args.data, samples)
    if args.content_judge is None and (not DEFAULT_CONTENT_JUDGE.is_file() or not any(contents)):
        why = "the corpus has no content labels" if DEFAULT_CONTENT_JUDGE.is_file() else "no content judge bundled"
        print(f"note: no content accuracy ({why}; --content-judge to give one)", file=sys.stderr)
        return None, None
    if not any(contents):
        raise TrustmotionError(f"{args.data}: no content labels in labels.json for content accuracy "
                               "(--no-content skips it)")
    return load_content_judge(args.content_judge or DEFAULT_CONTENT_JUDGE), contents


def _json_destination(json: Path | None, overwrite: bool, model: str, split: str) -> Path | None:
    """Where the JSON result goes, made sure to be writable now (an evaluation can take hours)."""
    import os

    from trustmotion.paths import new_run_dir

    if json is None:
        return None
    if json == AUTO_JSON:
        return new_run_dir(f"evaluate-{Path(str(model)).stem}-{split}") / "result.json"
    if json.is_dir():
        raise TrustmotionError(f"--json {json}: is a folder; give a file name")
    if json.exists() and not overwrite:
        raise OutputExistsError(json)
    for parent in json.parents:
        if parent.exists() and not parent.is_dir():
            raise OutputExistsError(parent, "is a file, not a folder", replaceable=False)
    json.parent.mkdir(parents=True, exist_ok=True)
    if not os.access(json.parent, os.W_OK):
        raise TrustmotionError(f"--json {json}: cannot write into {json.parent} (permission denied)")
    return json


def _describe(cfg, paper: bool) -> str:  # noqa: ANN001 - ProtocolConfig
    mm = "no MultiModality" if not cfg.multimodality else (
        f"MultiModality ({cfg.mm_texts} texts x {cfg.mm_generations} generations) in "
        + ("every repetition" if cfg.mm_reps is None or cfg.mm_reps >= cfg.reps else f"the first {cfg.mm_reps}"))
    order = ", length-sorted batches" if cfg.length_sorted else ""
    return f"{cfg.reps} repetition{'s' if cfg.reps != 1 else ''}, {mm}{order}"
