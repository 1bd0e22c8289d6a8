"""The bundled generators on the evaluation protocol (issue 4 §4): one table from `trustmotion evaluate` JSON files.

    trustmotion evaluate --data corpus/bandai --split test --reps 20 --mm-reps 2 --precision bf16 --model dip \
        --json runs/eval/dip.json            # and the same with --model mdm
    python benchmarks/baselines.py --result DiP=runs/eval/dip.json --result MDM=runs/eval/mdm.json

Prints and writes (``--results``) the "Generator baselines" section; the committed benchmarks/RESULTS.md is built
from the JSON files by ``python benchmarks/results_md.py``. The section: the Real row, one row per generator (mean ±
95% interval over the repetitions), the wall time per repetition, and the issue's targets (generated R@3 at
least 0.85 × the real R@3, FID at most 3 × FID(real train, real test)) with the factor each row is off by.

Issue 7's quality check of a speed switch (two results of the same generator, with and without it):

    python benchmarks/baselines.py --section "Generation quality: bf16 vs fp32 (dip)" --overlap \
        --result fp32=benchmarks/results/dip_fp32_test20.json --result bf16=benchmarks/results/dip_bf16_test20.json

``--overlap`` adds, per metric, whether the two rows' 95% intervals overlap.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import markdown_table, replace_section  # noqa: E402
from benchmarks.common import metric_cell as cell  # noqa: E402

SECTION = "Generator baselines"
COLUMNS = (("r_precision_top1", "R@1 ↑"), ("r_precision_top2", "R@2 ↑"), ("r_precision_top3", "R@3 ↑"),
           ("fid", "FID ↓"), ("mm_dist", "MM-Dist ↓"), ("diversity", "Diversity →"),
           ("multimodality", "MModality ↑"))  # fmt: skip
R3_FACTOR, FID_FACTOR = 0.85, 3.0


def targets(result: dict[str, Any]) -> dict[str, float]:
    real_r3 = result["rows"]["real"]["r_precision_top3"]["mean"]
    return {"r3": R3_FACTOR * real_r3, "fid": FID_FACTOR * result["fid_real_train_vs_test"]}


def report(results: dict[str, dict[str, Any]], command: str | None) -> str:
    """The section from ``trustmotion evaluate --json`` results (name → result): the setting line, the table,
    the targets and the deviations; the reproduce line first unless ``command`` is None (the committed
    RESULTS.md keeps it in benchmarks/readings.md)."""
    first = next(iter(results.values()))
    goal = targets(first)
    head = ["generator", *(h for _, h in COLUMNS), "reps", "s / rep"]
    rows = [["Real", *(cell(first["rows"]["real"][k]) for k, _ in COLUMNS), first["config"]["reps"], ""]]
    verdicts = []
    for name, res in results.items():
        g, c = res["rows"]["generated"], res["config"]
        rows.append([f"{name}: {c.get('generator', '')}", *(cell(g[k]) for k, _ in COLUMNS), c["reps"],
                     round(c["seconds_per_rep"], 1)])  # fmt: skip
        r3, fid = g["r_precision_top3"]["mean"], g["fid"]["mean"]
        verdicts.append(
            f"- {name}: R@3 {r3:.3f} vs target ≥ {goal['r3']:.3f} ({'met' if r3 >= goal['r3'] else 'missed'}); "
            f"FID {fid:.2f} vs target ≤ {goal['fid']:.2f} "
            + ("(met)." if fid <= goal["fid"] else f"(missed by {fid / goal['fid']:.1f}×).")
        )
    c = first["config"]
    def mm_of(c: dict[str, Any]) -> str:
        if not c.get("mm_reps_used"):
            return "off"
        return (f"over the first {c['mm_reps_used']} repetitions ({c['mm_texts']} texts × "
                f"{c['mm_generations']} generations)")

    mm = "MultiModality " + "; ".join(f"{name}: {mm_of(res['config'])}" for name, res in results.items())
    lines = [
        *([f"Reproduce: {command}", ""] if command is not None else []),
        f"Split `{c.get('split')}` of `{c.get('data')}` ({c['n_samples']} samples), repetitions per row in the "
        f"table, mean ± 95% interval; evaluator `{Path(str(c.get('evaluator'))).name}`; {mm}. "
        "FID(real train, real test) "
        f"= {first['fid_real_train_vs_test']:.3f}. s / rep is the wall time of one repetition (generation + "
        "evaluation; the first repetitions, which include MultiModality, take longer) on the shared 2-core "
        "machine.", "",
        markdown_table(head, rows), "",
        f"Targets (issue 4 §4): R@3 ≥ {R3_FACTOR} × real R@3 = {goal['r3']:.3f}; FID ≤ {FID_FACTOR:g} × "
        f"FID(real train, real test) = {goal['fid']:.2f}.", "", *verdicts, "",
        "Deviations the corpus forces (from each result's config):", "",
        *[f"- {d}" for d in c.get("deviations", [])], "",
    ]  # fmt: skip
    return "\n".join(lines)


def overlap_lines(results: dict[str, dict[str, Any]]) -> list[str]:
    """Per metric of two results: their means, intervals and whether the intervals overlap."""
    (na, a), (nb, b) = list(results.items())
    out, apart = [], []
    for key, head in COLUMNS:
        va, vb = a["rows"]["generated"][key], b["rows"]["generated"][key]
        if va["mean"] is None or vb["mean"] is None:
            continue
        gap, room = abs(va["mean"] - vb["mean"]), (va["ci95"] or 0.0) + (vb["ci95"] or 0.0)
        ok = gap <= room
        if not ok:
            apart.append(head.split()[0])
        out.append(f"- {head.split()[0]}: {na} {cell(va)}, {nb} {cell(vb)}: |Δ| {gap:.3f} "
                   f"{'≤' if ok else '>'} {room:.3f} (sum of the half-widths): "
                   f"{'intervals overlap' if ok else 'intervals apart'}.")
    verdict = ("All metrics within each other's 95% intervals." if not apart
               else "Outside each other's intervals: " + ", ".join(apart) + ".")
    return [f"Quality check ({na} vs {nb}): {verdict}", "", *out, ""]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--result", action="append", required=True, metavar="NAME=JSON",
                   help="a `trustmotion evaluate --json` file, named for the table (repeatable)")
    p.add_argument("--command", default="see the commands in benchmarks/baselines.py's docstring",
                   help="how the JSON files were made (printed above the table)")
    p.add_argument("--results", type=Path, default=None,
                   help="also write the report as a section of this Markdown file (the committed RESULTS.md "
                   "is built by results_md.py)")
    p.add_argument("--section", default=SECTION, help=f"heading to write (default {SECTION!r})")
    p.add_argument("--overlap", action="store_true", help="two results: say per metric whether the 95%% "
                   "intervals overlap (a speed switch's quality check)")
    args = p.parse_args(argv)
    results = {}
    for item in args.result:
        name, sep, path = item.partition("=")
        if not sep:
            sys.exit(f"error: --result takes NAME=JSON, got {item!r}")
        try:
            results[name] = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            sys.exit(f"error: {path}: {exc}")
    if args.overlap and len(results) != 2:
        sys.exit("error: --overlap compares exactly two --result files")
    text = report(results, args.command)
    if args.overlap:
        text += "\n" + "\n".join(overlap_lines(results))
    print(text)
    if args.results is not None:
        replace_section(args.results, args.section, text)
        print(f"wrote {args.results}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
