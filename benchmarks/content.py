"""The content judge on real clips (issue 26 §1): top-1/top-3, per-content accuracy, the confusion matrix.

Each whole clip of a corpus split (its first 196 frames) is judged; its content label comes from the corpus'
labels.json. The store keeps every clip's judged probabilities' top 3, so the report can be rebuilt from it.

    python benchmarks/content.py --data corpus/bandai --split test \\
        --store benchmarks/results/content_test.json --out benchmarks/content.md
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads: idle threads sleep, not spin

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from collections import Counter  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import command_line, machine_info, markdown_table  # noqa: E402

DEFAULT_DATA = Path("/work/corpus/bandai")


def measure(judge_path: Path, data: Path, splits: Sequence[str]) -> dict[str, Any]:
    """Per split: each labelled clip's id, asked content and the judge's top 3."""
    import numpy as np

    from trustmotion.data.humanml3d import load_split
    from trustmotion.eval.content import corpus_contents, load_content_judge

    judge = load_content_judge(judge_path)
    side = judge_path.with_suffix(".json")
    recipe = json.loads(side.read_text(encoding="utf-8")) if side.is_file() else {}
    out: dict[str, Any] = {"judge": str(judge_path), "labels": list(judge.labels), "splits": {},
                           "trained": {k: recipe.get(k) for k in ("command", "result", "parameters")}}
    for split in splits:
        samples = load_split(data, split)
        contents = corpus_contents(data, samples)
        kept = [(s, c) for s, c in zip(samples, contents, strict=True) if c is not None]
        probs = judge.probabilities([s.features for s, _ in kept])
        top = np.argsort(-probs, axis=1)[:, :3]
        out["splits"][split] = [{"id": s.id, "content": c, "top3": [judge.labels[j] for j in row]}
                                for (s, c), row in zip(kept, top, strict=True)]  # fmt: skip
    return out


def report(store: dict[str, Any]) -> str:
    """The Markdown report of a ``measure`` store."""
    lines = [f"Judge `{Path(store['judge']).name}` ({len(store['labels'])} contents); whole clips (first 196 "
             "frames) of each split, their content from the corpus' labels.json.", ""]
    trained = store.get("trained") or {}
    if trained.get("command"):
        result = trained.get("result") or {}
        lines += [f"Trained by `{trained['command']}`: {trained.get('parameters')} parameters, best val top-1 at "
                  f"step {result.get('best_step')} of {result.get('steps_run')}, {result.get('seconds')} s of "
                  "training (recipe in the judge's .json sidecar).", ""]
    machine = store.get("machine")
    if machine:
        lines += [f"Measured on {machine['cpu']} ({machine['logical_cpus']} logical CPUs; {machine['cpu_flags']}), "
                  f"torch {machine['torch']}, {machine['date_utc']}.", ""]
    overall = []
    for split, clips in store["splits"].items():
        n = len(clips)
        top1 = sum(c["top3"][0] == c["content"] for c in clips) / n
        top3 = sum(c["content"] in c["top3"] for c in clips) / n
        overall.append([split, n, f"{100 * top1:.1f}%", f"{100 * top3:.1f}%"])
    lines += [markdown_table(["split", "clips", "top-1", "top-3"], overall), ""]
    for split, clips in store["splits"].items():
        if split != "test":
            continue
        counts = Counter(c["content"] for c in clips)
        rows = []
        for content, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])):
            mine = [c for c in clips if c["content"] == content]
            judged = Counter(c["top3"][0] for c in mine if c["top3"][0] != content)
            rows.append([content, n, f"{100 * sum(c['top3'][0] == content for c in mine) / n:.1f}%",
                         f"{100 * sum(content in c['top3'] for c in mine) / n:.1f}%",
                         ", ".join(f"{k} ×{v}" for k, v in judged.most_common(3)) or "-"])  # fmt: skip
        lines += [f"### Per content ({split})", "",
                  markdown_table(["content", "clips", "top-1", "top-3", "judged instead (most often)"], rows), ""]
        names = [c for c, _ in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))]
        judged_names = names + sorted({c["top3"][0] for c in clips} - set(names))
        matrix = [[content, *(sum(1 for c in clips if c["content"] == content and c["top3"][0] == j)
                              for j in judged_names)] for content in names]  # fmt: skip
        lines += [f"### Confusion matrix ({split}; rows: the clip's content, columns: the judge's top-1)", "",
                  markdown_table(["content", *judged_names], matrix), ""]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from trustmotion.eval import DEFAULT_CONTENT_JUDGE

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--judge", type=Path, default=DEFAULT_CONTENT_JUDGE)
    p.add_argument("--data", type=Path, default=DEFAULT_DATA)
    p.add_argument("--split", nargs="+", default=["val", "test"])
    p.add_argument("--store", type=Path, help="write the measured store (JSON) here")
    p.add_argument("--from-store", type=Path, help="report a stored measurement instead of measuring")
    p.add_argument("--out", type=Path, help="write the Markdown report here (default: print it)")
    args = p.parse_args(argv)
    if args.from_store:
        store = json.loads(args.from_store.read_text(encoding="utf-8"))
    else:
        store = {**measure(args.judge, args.data, args.split), "machine": machine_info(),
                 "command": command_line("content.py", argv)}  # fmt: skip
        if args.store:
            args.store.write_text(json.dumps(store, indent=1) + "\n", encoding="utf-8")
    text = "# Content judge\n\n" + f"Produced by `{store['command']}`.\n\n" + report(store)
    if args.out:
        args.out.write_text(text, encoding="utf-8")
        print(f"wrote {args.out}", file=sys.stderr)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
