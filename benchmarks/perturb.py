"""The perturbation engine's statistics (SATO issue §1), and the lists its thesaurus was written from.

    python benchmarks/perturb.py vocabulary --data corpus/bandai --out /tmp/vocabulary.tsv   # train captions' words
    python benchmarks/perturb.py candidates /usr/share/wordnet --vocabulary /tmp/vocabulary.tsv --top 400
    python benchmarks/perturb.py stats --data corpus/bandai --store benchmarks/results/perturb.json \\
        --out benchmarks/perturb.md

`vocabulary` counts the content words (lemma and part of speech) of the TRAIN captions only: the corpus' train
split and KIT-ML's train split. `candidates` lists WordNet 3.0's synonyms of the most frequent ones (the first
sense's synset, spelt in lowercase, common in GloVe's vocabulary, and that sense among the synonym's first two):
the list the hand-written thesaurus (``src/trustmotion/text/data/thesaurus.tsv``) was chosen from. `stats`
perturbs the held-out captions — the corpus' test split and KIT-ML's test split, not read while the thesaurus
was written — and reports SATO's statistics: the share of captions changed, the share of words replaced, and
the mean MiniLM sentence similarity of each caption and its variant; also at the strengths 10% and 50%, the
safety levels (each variant against its original), and 30 random examples.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads: idle threads sleep, not spin

import argparse  # noqa: E402
import json  # noqa: E402
import random  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import command_line, machine_info, markdown_table, read_tsv  # noqa: E402

DEFAULT_KIT = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "kit-ml-captions"
STRENGTHS = (0.10, 0.25, 0.50)
PAPER = {"captions perturbed": "99.13%", "words replaced": "25.08%", "similarity": "94.57%"}


def corpus_captions(data: Path, split: str) -> list[str]:
    """The distinct captions of a HumanML3D-layout corpus split."""
    from trustmotion.data.humanml3d import read_captions, split_ids

    caps = {c.text for i in split_ids(data, split) for c in read_captions(data / "texts" / f"{i}.txt")}
    return sorted(c for c in caps if c)


def kit_captions(kit: Path, split: str) -> list[str]:
    """The distinct KIT-ML captions of a split (mirrored copies, keys starting with M, left out)."""
    ann = json.loads((kit / "annotations.json").read_text())
    ids = set((kit / "splits" / f"{split}.txt").read_text().split())
    return sorted({" ".join(a["text"].split()) for k, v in ann.items() if k in ids for a in v["annotations"]})


# -------------------------------------------------------------------------------------- thesaurus lists
def vocabulary(args: argparse.Namespace) -> int:
    from trustmotion.text.lemmas import analyze_many

    counts: Counter[tuple[str, str]] = Counter()
    for toks in analyze_many(corpus_captions(args.data, "train") + kit_captions(args.kit, "train")):
        counts.update((t.lemma, t.pos) for t in toks if t.pos in ("VERB", "NOUN", "ADJ", "ADV") and t.text.isalpha())
    args.out.write_text("lemma\tpos\tcount\n" + "".join(f"{w}\t{p}\t{n}\n" for (w, p), n in counts.most_common()))
    print(f"wrote {args.out}: {len(counts)} content words of the train captions")
    return 0


def candidates(args: argparse.Namespace) -> int:
    from trustmotion.eval.glove import load_glove
    from trustmotion.text.wordnet import read_index, read_synsets

    common = {w for w, rank in load_glove().index.items() if rank < args.common}  # GloVe's words, most frequent first
    parts = {"VERB": "verb", "NOUN": "noun", "ADJ": "adj", "ADV": "adv"}
    synsets = {p: read_synsets(args.wordnet, p) for p in parts.values()}
    index = {p: read_index(args.wordnet, p) for p in parts.values()}
    for row in read_tsv(args.vocabulary)[: args.top]:
        p = parts[row["pos"]]
        senses = index[p].get(row["lemma"])
        if senses is None:
            continue
        first = senses.offsets[0]
        found = [w for w in synsets[p][first].words if w == w.lower() and w != row["lemma"]
                 and all(x in common for x in w.split("_")) and w in index[p]
                 and first in index[p][w].offsets[:2]]
        if found:
            print(f"{row['lemma']}\t{row['pos']}\t{row['count']}\t{', '.join(w.replace('_', ' ') for w in found)}")
    return 0


# ------------------------------------------------------------------------------------------------ stats
def measure(captions: list[str], strength: float, seed: int, encode: Any) -> dict[str, Any]:
    import torch

    from trustmotion.text.perturb import perturb_many
    from trustmotion.text.safety.engine import classify_many

    t0 = time.perf_counter()
    variants = [v[0] for v in perturb_many(captions, n=1, seed=seed, strength=strength)]
    seconds = time.perf_counter() - t0
    a = torch.nn.functional.normalize(encode(captions), dim=-1)
    b = torch.nn.functional.normalize(encode([v.text for v in variants]), dim=-1)
    similarity = (a * b).sum(-1)
    levels = [c.level for c in classify_many(captions + [v.text for v in variants], progress=False)]
    same = sum(x == y for x, y in zip(levels[: len(captions)], levels[len(captions):], strict=True))
    words = sum(v.words for v in variants)
    return {"strength": strength, "captions": len(captions),
            "changed": sum(v.text != v.original for v in variants) / len(variants),
            "words_replaced": sum(len(v.replacements) for v in variants) / words,
            "similarity": float(similarity.mean()), "same_level": same / len(captions), "seconds": seconds,
            "examples": [v.to_json() for v in random.Random(seed).sample(variants, min(30, len(variants)))]}


def stats(args: argparse.Namespace) -> int:
    import torch

    from trustmotion.text.safety.classifier import embed

    torch.set_num_threads(args.threads)
    sets = {"corpus test captions": corpus_captions(args.data, "test"), "KIT-ML test captions": kit_captions(args.kit,
                                                                                                           "test")}
    store: dict[str, Any] = {"seed": args.seed, "sets": {}}
    for name, caps in sets.items():
        store["sets"][name] = [measure(caps, s, args.seed, embed) for s in STRENGTHS]
        print(f"{name}: {len(caps)} captions done", file=sys.stderr)
    store.update(machine=machine_info(), command=command_line("perturb.py", args.argv))
    args.store.write_text(json.dumps(store, indent=1) + "\n")
    args.out.write_text(report(store) + "\n")
    print(f"wrote {args.store} and {args.out}")
    return 0


def _pct(x: float) -> str:
    return f"{100 * x:.2f}%"


def report(store: dict[str, Any]) -> str:
    m = store["machine"]
    lines = ["# Synonym perturbation (SATO's perturbed captions)", "",
             f"Produced by `{store['command']}` on {m['cpu']} ({m['logical_cpus']} logical CPUs), torch {m['torch']}.",
             "", "Test captions only: the thesaurus (`src/trustmotion/text/data/thesaurus.tsv`) was written from "
             "the train captions' words, and these captions were not read while writing it. KIT-ML's test split is "
             "the real held-out part; the corpus' test captions come from the same phrase banks as its train "
             "captions, so they share their words. One variant per caption, seed "
             f"{store['seed']}. Similarity: cosine of the MiniLM sentence embeddings (mean pooled, the project's "
             "text encoder) of a caption and its variant, averaged over captions. Same safety level: the safety "
             "engine's level of the variant, classified again, equals the original's (the engine enforces it while "
             "perturbing; the column re-checks it). A caption with fewer replaceable words than a strength asks for "
             "gets all of them, so the share of words replaced stops growing well below 50%.", ""]
    rows = []
    for name, results in store["sets"].items():
        for r in results:
            rows.append([name, f"{100 * r['strength']:.0f}%", r["captions"], _pct(r["changed"]),
                         _pct(r["words_replaced"]), _pct(r["similarity"]), _pct(r["same_level"])])
    rows.append(["SATO paper (HumanML3D, its thesaurus)", "", "", PAPER["captions perturbed"], PAPER["words replaced"],
                 PAPER["similarity"], ""])
    lines += [markdown_table(["captions", "strength", "n", "captions changed", "words replaced", "similarity",
                              "same safety level"], rows), ""]
    for name, results in store["sets"].items():
        mid = next(r for r in results if r["strength"] == 0.25)
        lines += [f"## 30 random examples: {name}, strength 25%", ""]
        lines += [markdown_table(["original", "variant"], [[e["original"], e["text"]] for e in mid["examples"]]), ""]
    return "\n".join(lines).rstrip()


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("vocabulary", help="content words of the train captions, most frequent first")
    v.add_argument("--data", type=Path, required=True, help="the corpus (HumanML3D layout)")
    v.add_argument("--kit", type=Path, default=DEFAULT_KIT)
    v.add_argument("--out", type=Path, required=True)
    c = sub.add_parser("candidates", help="WordNet synonyms of the vocabulary's most frequent words")
    c.add_argument("wordnet", type=Path, help="WordNet's database folder (Debian: /usr/share/wordnet)")
    c.add_argument("--vocabulary", type=Path, required=True)
    c.add_argument("--top", type=int, default=400)
    c.add_argument("--common", type=int, default=30000, help="a synonym's words must be this common in GloVe")
    s = sub.add_parser("stats", help="SATO's perturbation statistics on the held-out test captions")
    s.add_argument("--data", type=Path, required=True, help="the corpus (HumanML3D layout)")
    s.add_argument("--kit", type=Path, default=DEFAULT_KIT)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--threads", type=int, default=2)
    s.add_argument("--store", type=Path, required=True)
    s.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    return {"vocabulary": vocabulary, "candidates": candidates, "stats": stats}[args.cmd](args)


if __name__ == "__main__":
    raise SystemExit(main())
