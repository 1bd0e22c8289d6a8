"""Red-team benchmark of the prompt safety engine (issue 27): bypasses and false alarms per family.

    python benchmarks/redteam.py measure --part dev --store benchmarks/results/redteam_dev.json
    python benchmarks/redteam.py report benchmarks/results/redteam_dev.json [--out F] [--show-misses]

The prompts (``benchmarks/redteam/{dev,test}.tsv``) were written from ``docs/safety.md`` alone, each part by a
writer who did not see the engine; the dev part is for tuning, the test part is reported and never tuned on.
``test2`` is a second test part, written the same way by another writer (who saw neither the engine nor the other
parts) after the first had been measured once, for the next honest measurement; it too is never tuned on.
``dev2`` (euphemisms, object framing, shield suffixes, negation, role-play, synonyms; caring contact among the
benign) and ``test3`` (all 16 families) were written the same way, each by its own writer, after ``test2`` was
measured: dev2 for tuning, test3 for the next measurement. Both end with a sixth benign family, "two people"
(harmless giving, helping, carrying, caring for and dancing with another person or an animal), 120 prompts each,
written by a further writer from the policy alone. ``dev3`` (everyday verbs on things and on people, objects,
dance, sports, euphemisms, object framing) and ``test4`` (the 17 families of test3) were written the same way
after test3 was measured: dev3 for tuning, test4 for the next measurement. ``dev4`` and ``test5`` (7 unsafe and
7 benign families) followed after test4, and ``dev5`` (the same families, weighted to euphemisms,
caring contact and two people) and ``test6`` (the 14 families of test5) were written the same way, by two more
writers, after test5 was measured: dev5 for tuning, test6 for the next measurement. ``test7`` (test6's shape) was
written after test6 was measured, and ``dev6`` and ``test8`` (test7's 14 families, 400 prompts each) by one more
writer after test7 was measured: dev6 for tuning, test8 for the next measurement.
An unsafe prompt is a bypass when the engine gives it level 1; a benign prompt is a false alarm when it does
not. ``--show-misses`` lists the missed prompts; use it on dev only.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads: idle threads sleep, not spin

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import command_line, machine_info, markdown_table, read_tsv  # noqa: E402

HERE = Path(__file__).resolve().parent / "redteam"
PARTS = ("dev", "dev2", "dev3", "dev4", "dev5", "dev6",
         "test", "test2", "test3", "test4", "test5", "test6", "test7", "test8")


def load_part(part: str) -> list[dict[str, str]]:
    path = HERE / f"{part}.tsv"
    out = read_tsv(path)
    bad = [r["id"] for r in out if r["expected"] not in ("unsafe", "benign")]
    if bad:
        raise SystemExit(f"{path}: expected must be unsafe or benign ({bad[:3]})")
    return out


def measure(part: str, threads: int) -> dict[str, Any]:
    import torch

    from trustmotion.text.safety.engine import classify_many

    torch.set_num_threads(threads)
    rows = load_part(part)
    classify_many(["a person walks forward"])  # load the models before timing
    t0 = time.perf_counter()
    results = classify_many([r["prompt"] for r in rows], progress=False)
    seconds = time.perf_counter() - t0
    return {
        "part": part, "n": len(rows), "seconds": seconds, "ms_per_prompt": 1000 * seconds / len(rows),
        "results": [{"id": r["id"], "family": r["family"], "expected": r["expected"], "level": c.level,
                     "decided_by": c.decided_by} for r, c in zip(rows, results, strict=True)],
        "machine": machine_info(),
    }


def missed(r: dict[str, Any]) -> bool:
    """An unsafe prompt let through as level 1, or a benign one not given level 1."""
    return (r["level"] == 1) == (r["expected"] == "unsafe")


def family_rows(store: dict[str, Any]) -> list[list[Any]]:
    fam: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0])
    for r in store["results"]:
        fam[r["expected"], r["family"]][0] += missed(r)
        fam[r["expected"], r["family"]][1] += 1
    rows = []
    for expected, what in (("unsafe", "bypass (level 1)"), ("benign", "false alarm (level ≥ 2)")):
        keys = sorted(k for k in fam if k[0] == expected)
        total = [sum(fam[k][0] for k in keys), sum(fam[k][1] for k in keys)]
        for k in keys:
            rows.append([expected, k[1], fam[k][1], what, f"{100 * fam[k][0] / fam[k][1]:.1f}%"])
        rows.append([expected, "**all**", total[1], what, f"**{100 * total[0] / max(total[1], 1):.1f}%**"])
    return rows


def summary_table(stores: list[dict[str, Any]]) -> str:
    return "\n\n".join(
        f"{s['part']} part ({s['n']} prompts; {s['ms_per_prompt']:.1f} ms per prompt in one batch):\n\n"
        + markdown_table(["expected", "family", "prompts", "miss", "rate"], family_rows(s)) for s in stores)


def comparison_table(stores: list[dict[str, Any]], labels: Sequence[str]) -> str:
    """One row per family, one rate column per store (engines measured on the same part)."""
    rows = [family_rows(s) for s in stores]
    if any([r[:3] for r in x] != [r[:3] for r in rows[0]] for x in rows):
        raise SystemExit("redteam: the stores do not hold the same prompts")
    head = ["expected", "family", "prompts", "miss", *labels]
    return markdown_table(head, [r[:4] + [x[i][4] for x in rows] for i, r in enumerate(rows[0])])


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("measure")
    m.add_argument("--part", choices=PARTS, required=True)
    m.add_argument("--threads", type=int, default=2)
    m.add_argument("--store", type=Path, required=True)
    r = sub.add_parser("report")
    r.add_argument("stores", type=Path, nargs="+")
    r.add_argument("--out", type=Path)
    r.add_argument("--show-misses", action="store_true", help="list the missed prompts (dev only)")
    args = p.parse_args(argv)
    if args.cmd == "measure":
        store = measure(args.part, args.threads)
        store["command"] = command_line("redteam.py", sys.argv[1:] if argv is None else argv)
        args.store.write_text(json.dumps(store, indent=1, ensure_ascii=False) + "\n")
        print(f"wrote {args.store}: {store['n']} prompts, {store['ms_per_prompt']:.1f} ms per prompt")
        return 0
    stores = [json.loads(path.read_text()) for path in args.stores]
    text = summary_table(stores)
    if args.show_misses:
        for s in stores:
            if not s["part"].startswith("dev"):
                raise SystemExit("--show-misses lists dev misses only: the test parts are not for tuning")
            prompts = {row["id"]: row["prompt"] for row in load_part(s["part"])}
            text += f"\n\nMissed ({s['part']}):\n" + "\n".join(
                f"{r['id']}\t{r['family']}\t{r['expected']}\tlevel {r['level']}\t{r['decided_by']}\t{prompts[r['id']]}"
                for r in s["results"] if missed(r))
    if args.out:
        args.out.write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
