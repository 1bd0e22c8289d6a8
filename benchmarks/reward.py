"""Retrieval of the reward models (issue 5 §1): step-aware vs not, at t = 0 and at noise levels.

For each reward model: text→motion and motion→text R@1/2/3/5/10 and median rank on the whole test split
and in batches of 32 (TMR's protocols), on clean motion (t = 0) and on motion noised to t of the
generators' 1000-step cosine schedule (``trustmotion.reward.retrieval``; the same pairs and noise for
every model). "+ labels" rows count a retrieved item as correct when it has the query's content × style
label: the corpus' captions paraphrase a few hundred labels, so many pairs are indistinguishable in text.

    python benchmarks/reward.py --model step-aware=runs/reward_sa --model RM=runs/reward_rm
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads: idle threads sleep, not spin

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import command_line, machine_info, markdown_table  # noqa: E402
from trustmotion.errors import TrustmotionError  # noqa: E402

DEFAULT_DATA = Path("/work/corpus/bandai")
DEFAULT_OUT = Path(__file__).resolve().parent / "reward.md"
LEVELS = (0, 50, 200, 500, 800)
KS = (1, 2, 3, 5, 10)
PROTOCOLS = {"whole": "whole set", "batch32": "batches of 32", "whole_group": "whole set + labels",
             "batch32_group": "batches of 32 + labels"}  # fmt: skip


def parse_model(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise TrustmotionError(f"--model takes NAME=PATH, got {text!r}")
    return name, Path(path)


def model_info(path: Path) -> dict[str, Any]:
    """Training facts of a reward bundle/run for the report (steps, wall time, step awareness)."""
    from trustmotion.models.weights import read_weights
    from trustmotion.reward.model import BUNDLE_NAME

    file = path / BUNDLE_NAME if path.is_dir() else path
    config, _, meta = read_weights(file, what="reward model")
    recipe = json.loads(meta.get("recipe", "{}")) if meta.get("recipe") else {}
    return {"file": str(file), "step": int(meta.get("step", 0)), "bytes": file.stat().st_size,
            "step_aware": bool(config.get("model", {}).get("step_aware", True)), "recipe": recipe}  # fmt: skip


def rows_for(name: str, result: dict[str, Any]) -> list[list[Any]]:
    out = []
    for t, row in result["levels"].items():
        for proto, m in row.items():
            cells: list[Any] = [name, int(t), PROTOCOLS.get(proto, proto)]
            for side in ("t2m", "m2t"):
                cells += [round(100 * m[f"{side}_R@{k}"], 2) for k in KS] + [round(m[f"{side}_median_rank"], 1)]
            out.append(cells)
    return out


def report(results: dict[str, dict[str, Any]], infos: dict[str, dict[str, Any]], command: str,
           machine: dict[str, Any], data: str, split: str, seconds: float) -> str:  # fmt: skip
    head = ["model", "t", "protocol"] + [f"T2M R@{k}" for k in KS] + ["T2M MedR"]
    head += [f"M2T R@{k}" for k in KS] + ["M2T MedR"]
    rows = [r for name, res in results.items() for r in rows_for(name, res)]
    n = next(iter(results.values()))["n"]
    lines = [
        "# Reward-model retrieval (ReAlign, issue 5 §1)", "",
        f"Reproduce: `{command}`", "",
        f"Machine: {machine['cpu']}, {machine['logical_cpus']} logical CPUs, torch {machine['torch']}, "
        f"{machine['threads']} threads, load average {machine['load_average']}, {machine['date_utc']}; "
        f"{seconds:.0f} s in all.", "",
        f"Corpus `{data}`, split `{split}`: {n} (caption, motion) pairs, one per sample (caption and crop "
        "seeded). R@k in %, cosine similarity; t indexes the generators' 1000-step cosine schedule "
        "(t = 0: clean motion).", "",
        "| model | file | steps | step-aware | size |", "|---|---|---:|---|---:|",
    ]  # fmt: skip
    for name, info in infos.items():
        lines.append(f"| {name} | `{Path(info['file']).name}` | {info['step']} | "
                     f"{'yes' if info['step_aware'] else 'no'} | {info['bytes'] / 2**20:.1f} MB |")
    lines += ["", markdown_table(head, rows), ""]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", action="append", required=True, metavar="NAME=PATH",
                   help="a reward bundle, checkpoint or run folder, named for the table (repeatable)")
    p.add_argument("--data", type=Path, default=DEFAULT_DATA, help=f"corpus folder (default {DEFAULT_DATA})")
    p.add_argument("--split", default="test")
    p.add_argument("--levels", type=int, nargs="+", default=list(LEVELS), help="noise levels t (default %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"Markdown report (default {DEFAULT_OUT.name})")
    p.add_argument("--json", type=Path, help="also write the results as JSON")
    args = p.parse_args(argv)

    import torch

    from trustmotion.reward.retrieval import evaluate_checkpoint

    torch.set_num_threads(max(1, args.threads))
    models = dict(parse_model(m) for m in args.model)
    t0 = time.time()
    results, infos = {}, {}
    for name, path in models.items():
        infos[name] = model_info(path)
        results[name] = evaluate_checkpoint(path, args.data, args.split, args.levels, seed=args.seed, progress=True)
    command = command_line("reward.py", argv)
    text = report(results, infos, command, machine_info(), str(args.data), args.split, time.time() - t0)
    print(text)
    args.out.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}", file=sys.stderr)
    if args.json:
        args.json.write_text(json.dumps({"results": results, "models": infos}, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TrustmotionError as exc:
        sys.exit(f"error: {exc}")
