"""Real-wording benchmark (issue 26 §2): does the motion show what people ask for in their own words?

    python benchmarks/wording.py build [--check]        # benchmarks/wording/{candidates,prompts,out_of_corpus}.tsv
    python benchmarks/wording.py measure --model dip --seeds 5 --data corpus/bandai \\
        --store benchmarks/results/wording_dip.json        # add --dev-only for choices (dev prompts, val clips)
    python benchmarks/wording.py report benchmarks/results/wording_*.json --out benchmarks/wording.md
    python benchmarks/wording.py judge-bound --store benchmarks/results/wording_judge_bound.json

`build` mines KIT-ML captions with the rule in ``trustmotion.data.caption_rule``, applies the hand check in
``wording/kit_review.tsv`` (every candidate has a line there; the build fails otherwise), adds the prompts
written in HumanML3D's style (``wording/handwritten.tsv``) and writes the labelled set, split once into dev
and test (``wording/README.md``). `measure` generates one motion per prompt and seed, and asks the content
judge (which reads no text) what each motion shows; a prompt counts when the judge's top-1 (top-3) is one of
the contents its label accepts. The corpus' own test captions are measured the same way beside it.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads: idle threads sleep, not spin

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import Counter, defaultdict  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import command_line, machine_info, markdown_table, mean_ci, read_tsv  # noqa: E402
from trustmotion.data.caption_rule import normalise, propose  # noqa: E402

HERE = Path(__file__).resolve().parent / "wording"
DEFAULT_KIT = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "kit-ml-captions"
DEFAULT_DATA = Path("/work/corpus/bandai")
CAP_IN = 20  # KIT captions per proposed label and pool: walking alone would otherwise be half the set
CAP_OUT = 6  # per out-of-corpus action and pool
OUT_OF_CORPUS_FRAMES = 120
COVERAGE = ((100, "100 or more"), (30, "30 to 99"), (0, "under 30"))  # train samples of a label's best content


# ------------------------------------------------------------------------------------------------- build
def _rank(key: str) -> str:
    return hashlib.sha1(key.encode()).hexdigest()


def _tsv(rows: Sequence[dict[str, Any]], head: Sequence[str], comment: str) -> str:
    lines = [f"# {c}" for c in comment.splitlines()] + ["\t".join(head)]
    lines += ["\t".join(str(r[h]) for h in head) for r in rows]
    return "\n".join(lines) + "\n"


def kit_pools(kit: Path) -> dict[str, list[tuple[str, str]]]:
    """KIT-ML captions (seg_id, text) of the dev pool (train and val motions) and the test pool (test motions,
    less any text that also occurs in the dev pool); mirrored copies left out, one seg_id per distinct text."""
    ann = json.loads((kit / "annotations.json").read_text())
    split = {}
    for name, pool in (("train", "dev"), ("val", "dev"), ("test", "test")):
        for k in (kit / "splits" / f"{name}.txt").read_text().split():
            split[k] = pool
    pools: dict[str, dict[str, tuple[str, str]]] = {"dev": {}, "test": {}}
    for key in sorted(ann):
        if key.startswith("M") or key not in split:
            continue
        for a in ann[key]["annotations"]:
            text = " ".join(a["text"].split())
            pools[split[key]].setdefault(normalise(text), (a["seg_id"], text))
    for n in set(pools["test"]) & set(pools["dev"]):
        del pools["test"][n]
    return {p: sorted(v.values()) for p, v in pools.items()}


def candidates(kit: Path) -> list[dict[str, str]]:
    """The rule's proposals, capped per label and pool (the lowest sha1 of seg_id first), with their texts."""
    rows = []
    for pool, caps in kit_pools(kit).items():
        groups: dict[str, list[dict[str, str]]] = defaultdict(list)
        for seg, text in caps:
            kind, contents = propose(text)
            if kind not in ("in", "out"):
                continue
            label = "|".join(contents) if kind == "in" else f"out:{contents[0]}"
            groups[label].append({"seg_id": seg, "pool": pool, "rule": label, "text": text})
        for label, g in sorted(groups.items()):
            cap = CAP_OUT if label.startswith("out:") else CAP_IN
            rows += sorted(g, key=lambda r: _rank(r["seg_id"]))[:cap]
    return sorted(rows, key=lambda r: (r["pool"], r["rule"], _rank(r["seg_id"])))


def build(kit: Path, known: set[str]) -> dict[str, str]:
    """File name → text of the three generated files."""
    cand = candidates(kit)
    review = {r["seg_id"]: r for r in read_tsv(HERE / "kit_review.tsv")}
    missing = [c["seg_id"] for c in cand if c["seg_id"] not in review]
    if missing:
        raise SystemExit(f"{len(missing)} candidates have no hand-check line in kit_review.tsv, e.g. {missing[:5]}")
    prompts, outs = [], []

    def add(pid: str, split: str, source: str, label: str, text: str, rule: str) -> None:
        text = "" if source == "kit-ml" else text  # KIT-ML texts stay in the shared data (load_prompts reads them)
        if label.startswith("out:"):
            outs.append({"id": pid, "split": split, "source": source, "action": label[4:], "prompt": text})
            return
        bad = [c for c in label.split("|") if c not in known]
        if bad:
            raise SystemExit(f"{pid}: {bad} are not corpus contents")
        prompts.append({"id": pid, "split": split, "source": source, "contents": label, "prompt": text,
                        "rule": rule})

    for c in cand:
        verdict = review[c["seg_id"]]["label"]
        if verdict.startswith("drop"):
            continue
        add(f"kit-{c['seg_id']}", c["pool"], "kit-ml", c["rule"] if verdict == "ok" else verdict, c["text"],
            c["rule"])
    kit_texts = {normalise(t) for caps in kit_pools(kit).values() for _, t in caps}
    for h in read_tsv(HERE / "handwritten.tsv"):
        if normalise(h["prompt"]) in kit_texts:
            continue  # already a KIT-ML caption (dev or test pool): not a new wording, and it would leak
        split = "dev" if int(_rank(h["id"]), 16) % 2 == 0 else "test"  # split once, by the id's hash
        add(h["id"], split, "humanml3d-style", h["contents"], h["prompt"], "-")
    note = "generated by python benchmarks/wording.py build; do not edit (edit kit_review.tsv or handwritten.tsv)"
    return {
        "candidates.tsv": _tsv(cand, ["seg_id", "pool", "rule"],
                               f"{note}\nthe rule's proposals before the hand check (trustmotion.data.caption_rule)"),
        "prompts.tsv": _tsv(prompts, ["id", "split", "source", "contents", "prompt", "rule"],
                            f"{note}\ncontents: the corpus contents that show what the prompt asks (any counts); "
                            "a KIT-ML prompt's text is its seg_id's caption in kit-ml-captions/annotations.json"),
        "out_of_corpus.tsv": _tsv(outs, ["id", "split", "source", "action", "prompt"],
                                  f"{note}\nprompts whose action the corpus does not contain"),
    }


def rule_precision(pool: str) -> dict[str, int]:
    """How many of one pool's candidates the hand check kept with the rule's label unchanged."""
    review = {r["seg_id"]: r["label"] for r in read_tsv(HERE / "kit_review.tsv")}
    cand = [c for c in read_tsv(HERE / "candidates.tsv") if c["pool"] == pool]
    def verdict(label: str) -> str:
        return label if label == "ok" else "dropped" if label.startswith("drop") else "relabelled"

    return {"candidates": len(cand), **Counter(verdict(review[c["seg_id"]]) for c in cand)}


def kit_texts(kit: Path) -> dict[str, str]:
    """seg_id → caption text (spaces normalised) of KIT-ML's annotations."""
    ann = json.loads((kit / "annotations.json").read_text())
    return {a["seg_id"]: " ".join(a["text"].split()) for v in ann.values() for a in v["annotations"]}


def load_prompts(kit: Path) -> tuple[list[dict[str, str]], list[dict[str, str]]]:
    """The in-corpus and out-of-corpus prompts, KIT-ML texts filled in from ``kit``."""
    texts = kit_texts(kit)
    out = []
    for name in ("prompts.tsv", "out_of_corpus.tsv"):
        rows = read_tsv(HERE / name)
        for r in rows:
            if r["source"] == "kit-ml":
                if r["id"][4:] not in texts:
                    raise SystemExit(f"{r['id']}: no such seg_id in {kit / 'annotations.json'}")
                r["prompt"] = texts[r["id"][4:]]
        out.append(rows)
    return out[0], out[1]


def _without_kit_text(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{**r, "prompt": ""} if r["source"] == "kit-ml" else r for r in rows]


# ----------------------------------------------------------------------------------------------- measure
def content_lengths(data: Path) -> dict[str, int]:
    """Median train-clip length (frames) of each content: the length a prompt asking for it is generated at."""
    import numpy as np

    from trustmotion.data.humanml3d import load_labels, split_ids

    labels = load_labels(data)
    by: dict[str, list[int]] = defaultdict(list)
    for i in split_ids(data, "train"):
        lab = labels.get(i) or {}
        if lab.get("content") is None:
            continue
        n = len(np.load(data / "new_joint_vecs" / f"{i}.npy", mmap_mode="r"))
        by[lab["content"]].append(n)
    return {c: int(min(196, max(40, np.median(v)))) for c, v in by.items()}


def measure(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np
    import torch

    from trustmotion.data.humanml3d import load_split
    from trustmotion.eval.content import corpus_contents, load_content_judge
    from trustmotion.eval.protocol import call_generator
    from trustmotion.generation.pipeline import load_generator

    torch.set_num_threads(args.threads)
    judge = load_content_judge(args.judge)
    gen = load_generator(args.model, precision=args.precision)
    guidance = gen.default_guidance if args.guidance is None else args.guidance
    steps = gen.default_steps if args.steps is None else args.steps
    lengths = content_lengths(args.data)
    prompts, outs = load_prompts(args.kit)
    corpus_split = "val" if args.dev_only else "test"
    if args.dev_only:  # for choices: the dev prompts and the corpus' val captions, nothing of the test side
        prompts, outs = [p for p in prompts if p["split"] == "dev"], [o for o in outs if o["split"] == "dev"]
    clips = load_split(args.data, corpus_split)
    corpus = [(s, c) for s, c in zip(clips, corpus_contents(args.data, clips), strict=True) if c in judge.labels]

    substitute = nearest_caption(args.data, args.substitute_nearest) if args.substitute_nearest else None

    def run(texts: list[str], n: list[int], seed: int) -> list[list[str]]:
        def generate(p: list[str], ln: list[int], s: int) -> Any:
            p = substitute(p) if substitute is not None else p
            return gen.generate(p, ln, seed=s, guidance=guidance, steps=steps, sampler=args.sampler).features

        motions, _ = call_generator(generate, texts, n, seed * 1000, args.batch, length_sorted=True)
        return judge.predict(motions, k=3)

    store: dict[str, Any] = {
        "model": args.model, "generator": f"{gen.path.name} (step {gen.step})",
        "guidance": guidance, "steps": steps, "sampler": args.sampler, "precision": args.precision, "seeds": 0,
        "judge": str(args.judge.name),
        "lengths": lengths, "out_of_corpus_frames": OUT_OF_CORPUS_FRAMES,
        "prompts": _without_kit_text(prompts), "out_of_corpus": _without_kit_text(outs),
        "corpus_split": corpus_split, "corpus": [{"id": s.id, "contents": c} for s, c in corpus],
        "substitute_nearest": str(args.substitute_nearest) if args.substitute_nearest else None,
        "per_seed": [], "seconds": 0.0,
    }
    if args.resume and args.store.is_file():  # a killed run goes on from its last finished seed
        old = json.loads(args.store.read_text())
        same = ("model", "generator", "guidance", "precision", "judge", "lengths", "prompts", "out_of_corpus",
                "corpus_split", "corpus", "substitute_nearest")
        old.setdefault("substitute_nearest", None)
        old.setdefault("steps", gen.default_steps)  # stores from before --steps used the bundle's
        old.setdefault("sampler", "ddpm")  # and before --sampler, DDPM
        if any(old.get(k) != store[k] for k in same + ("steps", "sampler")):
            raise SystemExit(f"{args.store} was measured with other settings or prompts; remove it or drop --resume")
        store["per_seed"], store["seconds"] = old["per_seed"][: args.seeds], old["seconds"]
        store.update(seeds=len(store["per_seed"]), machine=old.get("machine"), command=old.get("command"))
    t0 = time.perf_counter() - store["seconds"]
    for seed in range(len(store["per_seed"]), args.seeds):
        rng = np.random.default_rng(seed)
        row: dict[str, Any] = {"seed": seed}
        row["prompts"] = run([p["prompt"] for p in prompts],
                             [lengths[p["contents"].split("|")[0]] for p in prompts], seed)
        row["out_of_corpus"] = [r[0] for r in run([o["prompt"] for o in outs], [OUT_OF_CORPUS_FRAMES] * len(outs),
                                                   seed)]
        caps = [s.captions[int(rng.integers(len(s.captions)))] for s, _ in corpus]
        row["corpus"] = run(caps, [min(196, len(s.features)) for s, _ in corpus], seed)
        store["per_seed"].append(row)
        store.update(seeds=len(store["per_seed"]), seconds=time.perf_counter() - t0, partial=seed + 1 < args.seeds,
                     machine=machine_info(), command=command_line("wording.py", args.argv))
        tmp = args.store.with_suffix(".tmp")
        tmp.write_text(json.dumps(store, indent=1) + "\n")
        tmp.replace(args.store)  # each finished seed is on disk: a kill loses at most the seed under way
        print(f"seed {seed + 1}/{args.seeds} done ({store['seconds']:.0f} s)", file=sys.stderr)
    store.pop("partial", None)
    return store


def train_caption_contents(data: Path) -> list[tuple[str, str]]:
    """(caption, content) of every distinct caption of the corpus' train split whose clip has a content label."""
    from trustmotion.data.humanml3d import load_labels, load_split

    labels = load_labels(data)
    pairs = sorted({(c, (labels.get(s.clip_id) or {}).get("content")) for s in load_split(data, "train")
                    for c in s.captions})
    return [(c, k) for c, k in pairs if k is not None]


def nearest_caption(data: Path, bank: Path, k: int = 5) -> Any:
    """A diagnostic stand-in for the prompt: prompts -> the corpus train caption nearest to each (MiniLM pooled
    cosine) among those of the content its ``k`` nearest captions vote for (similarity-weighted), the corpus' train
    captions and ``bank``'s (``content<TAB>caption`` lines, as ``trustmotion data kit-captions`` writes) voting.
    What the generator shows when the text side's reading of a prompt is put in the corpus' own words."""
    import torch

    from trustmotion.data.extra_captions import read_extra_captions
    from trustmotion.text.safety.classifier import embed

    corpus = train_caption_contents(data)
    extra = [(c, content) for content, caps in read_extra_captions(bank).items() for c in caps]
    own = embed([c for c, _ in corpus])
    voters = torch.cat([own, embed([c for c, _ in extra])])
    voter_contents = [c for _, c in corpus] + [c for _, c in extra]
    own_contents = [c for _, c in corpus]

    def substitute(prompts: list[str]) -> list[str]:
        q = embed(list(prompts))
        top = (q @ voters.T).topk(k, dim=1)
        out = []
        for i in range(len(prompts)):
            votes: Counter[str] = Counter()
            for sim, j in zip(top.values[i].tolist(), top.indices[i].tolist(), strict=True):
                votes[voter_contents[j]] += sim
            want = votes.most_common(1)[0][0]
            sims = q[i] @ own.T
            sims[torch.tensor([c != want for c in own_contents])] = -2.0
            out.append(corpus[int(sims.argmax())][0])
        return out

    return substitute


def text_nearest(args: argparse.Namespace) -> dict[str, Any]:
    """Can the text side tell what a prompt asks? Each prompt's content by its nearest neighbour (MiniLM pooled
    cosine) among the corpus' train captions, scored like the generators: no motion, no generator."""
    import torch

    from trustmotion.text.safety.classifier import embed

    torch.set_num_threads(args.threads)
    pairs = train_caption_contents(args.data)
    bank, prompts = embed([c for c, _ in pairs]), load_prompts(args.kit)[0]
    nearest = (embed([p["prompt"] for p in prompts]) @ bank.T).argmax(1).tolist()
    guesses = [pairs[j][1] for j in nearest]
    hits = {split: [g in p["contents"].split("|") for p, g in zip(prompts, guesses, strict=True)
                    if p["split"] == split] for split in ("dev", "test")}
    return {"train_captions": len(pairs), "top1": {k: sum(v) / len(v) for k, v in hits.items()},
            "n": {k: len(v) for k, v in hits.items()}, "command": command_line("wording.py", args.argv),
            "machine": machine_info()}


def judge_bound(args: argparse.Namespace) -> dict[str, Any]:
    """What a perfect generator could score: each prompt's best content judge accuracy on REAL held-out clips (the
    corpus' val and test splits, whole clips) of a content its label accepts; prompts whose contents have no such
    clip are counted apart. No generator, no text: a reference for the generators' figures, not a bound they cannot
    pass (a generated kick that copies the one train kick can be judged a kick where the real held-out ones are not)."""
    import torch

    from trustmotion.data.humanml3d import load_split
    from trustmotion.eval.content import corpus_contents, load_content_judge

    torch.set_num_threads(args.threads)
    judge = load_content_judge(args.judge)
    right: dict[str, list[bool]] = defaultdict(list)
    for split in ("val", "test"):
        clips = load_split(args.data, split)
        for c, p in zip(corpus_contents(args.data, clips), judge.predict([s.features[:196] for s in clips], k=1),
                        strict=True):
            right[c].append(p[0] == c)
    out: dict[str, Any] = {"clips_per_content": {c: len(v) for c, v in sorted(right.items())},
                           "command": command_line("wording.py", args.argv), "machine": machine_info()}
    for split in ("dev", "test"):
        prompts = [p for p in load_prompts(args.kit)[0] if p["split"] == split]
        best = [max((sum(right[c]) / len(right[c]) for c in p["contents"].split("|") if right.get(c)), default=None)
                for p in prompts]
        known = [b for b in best if b is not None]
        out[split] = {"prompts": len(prompts), "with_real_clips": len(known), "mean_on_those": sum(known) / len(known),
                      "without": Counter(p["contents"] for p, b in zip(prompts, best, strict=True) if b is None)}
    return out


# ------------------------------------------------------------------------------------------------ report
def _hits(labels: list[str], judged: list[list[str]], k: int) -> list[bool]:
    return [bool(set(lab.split("|")) & set(j[:k])) for lab, j in zip(labels, judged, strict=True)]


def accuracy(store: dict[str, Any], part: str, split: str | None = None, k: int = 1) -> tuple[float, float, int]:
    """Mean ± t-interval over seeds of the share of prompts (of ``split``) whose motion the judge reads right."""
    if part == "corpus":
        idx, labels = list(range(len(store["corpus"]))), [c["contents"] for c in store["corpus"]]
    else:
        idx = [i for i, p in enumerate(store["prompts"]) if split in (None, p["split"])]
        labels = [store["prompts"][i]["contents"] for i in idx]
    vals = [sum(_hits(labels, [s[part][i] for i in idx], k)) / len(idx) for s in store["per_seed"]]
    m, h = mean_ci(vals)
    return m, h, len(idx)


def _pct(m: float, h: float) -> str:
    return f"{100 * m:.1f}%" if h != h else f"{100 * m:.1f} ± {100 * h:.1f}%"


def summary_table(stores: list[dict[str, Any]]) -> str:
    """One row per store and prompt set: content top-1/top-3 with intervals over seeds, and the ratio of
    real-wording top-1 to corpus-caption top-1."""
    rows = []
    for s in stores:
        cs = s["corpus_split"]
        for name, part, split in (("wording test", "prompts", "test"), ("wording dev", "prompts", "dev"),
                                  (f"corpus {cs} captions", "corpus", None)):
            if part == "prompts" and not any(p["split"] == split for p in s["prompts"]):
                continue
            m1, h1, k = accuracy(s, part, split, 1)
            m3, h3, _ = accuracy(s, part, split, 3)
            rows.append([s["model"], s["guidance"], _steps(s), name, k, s["seeds"], _pct(m1, h1), _pct(m3, h3)])
        split = "test" if cs == "test" else "dev"
        wt = accuracy(s, "prompts", split)[0] / max(accuracy(s, "corpus")[0], 1e-9)
        rows.append([s["model"], s["guidance"], _steps(s), f"wording {split} / corpus {cs} (top-1)", "", "",
                     f"{wt:.2f}", ""])
    return markdown_table(["generator", "guidance", "steps", "prompts", "n", "seeds", "content top-1",
                           "content top-3"], rows)


def train_counts(data: Path) -> dict[str, int] | None:
    """Train samples per content of the corpus at ``data``; None when it has no labels.json."""
    from trustmotion.data.humanml3d import load_labels, split_ids

    labels = load_labels(data)
    if not labels:
        return None
    return dict(Counter(c for i in split_ids(data, "train") if (c := (labels.get(i) or {}).get("content"))))


def coverage_table(stores: list[dict[str, Any]], counts: dict[str, int]) -> str:
    """Top-1 of the prompts grouped by how many train samples the corpus has of the content they ask for: tells
    wording the generator cannot read from contents it has barely seen."""
    rows = []
    for s in stores:
        for split in ("dev", "test"):
            idx = [i for i, p in enumerate(s["prompts"]) if p["split"] == split]
            if not idx:
                continue
            bucket = {i: next(name for floor, name in COVERAGE if max(
                counts.get(c, 0) for c in s["prompts"][i]["contents"].split("|")) >= floor) for i in idx}
            for _, name in COVERAGE:
                group = [i for i in idx if bucket[i] == name]
                if not group:
                    continue
                per_seed = [sum(_hits([s["prompts"][i]["contents"] for i in group],
                                      [seed["prompts"][i] for i in group], 1)) / len(group) for seed in s["per_seed"]]
                m, h = mean_ci(per_seed)
                rows.append([s["model"], s["guidance"], _steps(s), f"wording {split}", name, len(group), _pct(m, h)])
    return markdown_table(["generator", "guidance", "steps", "prompts", "train samples of the content", "n",
                           "content top-1"], rows)


def _steps(store: dict[str, Any]) -> str:
    steps = str(store.get("steps", "bundle's"))  # stores from before --steps sampled with the bundle's steps
    return steps if store.get("sampler", "ddpm") == "ddpm" else f"{steps} {store['sampler']}"


def report(stores: list[dict[str, Any]], counts: dict[str, int] | None = None) -> str:
    out = ["# Real-wording benchmark", "",
           "Produced by `python benchmarks/wording.py report " + " ".join(s["_path"] for s in stores) + "`.", ""]
    prompts = stores[0]["prompts"]
    n = Counter((p["split"], p["source"]) for p in prompts)
    out += [f"Prompts: {len(prompts)} in-corpus ({n['dev', 'kit-ml']} + {n['test', 'kit-ml']} KIT-ML captions "
            f"and {n['dev', 'humanml3d-style']} + {n['test', 'humanml3d-style']} HumanML3D-style prompts in dev + "
            f"test), {len(stores[0]['out_of_corpus'])} out of corpus (`benchmarks/wording/`). A prompt counts "
            "when the content judge's top-1 (top-3) on its motion is one of the contents its label accepts; "
            "mean ± Student-t 95% interval over seeds.", ""]
    out += [summary_table(stores), ""]
    if counts is not None:
        out += ["By how many train samples the corpus has of the asked content (a label's best-covered content; "
                "mean ± Student-t 95% interval over seeds):", "", coverage_table(stores, counts), ""]
    for s in stores:
        m = s["machine"]
        out += [f"## {s['model']} (guidance {s['guidance']}, {_steps(s)} steps, {s['precision']})", "",
                f"`{s['command']}`: {s['seconds']:.0f} s on {m['cpu']} ({m['logical_cpus']} logical CPUs; "
                f"{m['cpu_flags']}), torch {m['torch']}, {m['date_utc']}.", ""]
        labels = [p["contents"] for p in s["prompts"]]
        per: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0])
        judged_as: dict[tuple[str, str], Counter] = defaultdict(Counter)
        for seed in s["per_seed"]:
            hits = _hits(labels, seed["prompts"], 1)
            for p, h, j in zip(s["prompts"], hits, seed["prompts"], strict=True):
                key = (p["split"], p["contents"])
                per[key][0] += h
                per[key][1] += 1
                if not h:
                    judged_as[key][j[0]] += 1
        rows = [[lab, per["dev", lab][1] // s["seeds"], _share(per["dev", lab]),
                 per["test", lab][1] // s["seeds"], _share(per["test", lab]),
                 ", ".join(f"{c} ×{k}" for c, k in (judged_as["dev", lab] + judged_as["test", lab]).most_common(2))]
                for lab in sorted({p["contents"] for p in s["prompts"]})]
        out += ["Per label (top-1 over all seeds):", "",
                markdown_table(["contents", "dev n", "dev top-1", "test n", "test top-1", "judged instead"], rows),
                ""]
        corpus: dict[str, list[int]] = defaultdict(lambda: [0, 0])
        labels = [c["contents"] for c in s["corpus"]]
        for seed in s["per_seed"]:
            for lab, h in zip(labels, _hits(labels, seed["corpus"], 1), strict=True):
                corpus[lab][0] += h
                corpus[lab][1] += 1
        by_first: dict[str, list[int]] = defaultdict(lambda: [0, 0])
        for (_split, lab), v in per.items():
            by_first[lab.split("|")[0]][0] += v[0]
            by_first[lab.split("|")[0]][1] += v[1]
        cs = s["corpus_split"]
        out += [f"The same contents asked in the corpus' own {cs} captions and in real wording (top-1 over all "
                "seeds; wording: all measured prompts, by a label's first content):", "",
                markdown_table(["content", f"corpus {cs} n", "corpus captions top-1", "wording n", "wording top-1"],
                               [[c, corpus[c][1] // s["seeds"], _share(corpus[c]), by_first[c][1] // s["seeds"],
                                 _share(by_first[c])] for c in sorted(set(corpus) | set(by_first),
                                                                      key=lambda c: (-corpus[c][1], c))]), ""]
        ooc: dict[str, Counter] = defaultdict(Counter)
        for seed in s["per_seed"]:
            for o, j in zip(s["out_of_corpus"], seed["out_of_corpus"], strict=True):
                ooc[o["action"]][j] += 1
        out += ["Out of corpus: what the judge reads in the motion (all seeds; the corpus has no such action):", "",
                markdown_table(["asked", "motions", "judged as (most often)"],
                               [[a, sum(c.values()), ", ".join(f"{k} ×{v}" for k, v in c.most_common(3))]
                                for a, c in sorted(ooc.items())]), ""]
    return "\n".join(out)


def _share(v: list[int]) -> str:
    return "-" if not v[1] else f"{100 * v[0] / v[1]:.0f}%"


# -------------------------------------------------------------------------------------------------- main
def main(argv: Sequence[str] | None = None) -> int:
    from trustmotion.eval import DEFAULT_CONTENT_JUDGE

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="mine, apply the hand check, write benchmarks/wording/*.tsv")
    b.add_argument("--kit", type=Path, default=DEFAULT_KIT)
    b.add_argument("--check", action="store_true", help="fail if the committed files differ from a fresh build")
    m = sub.add_parser("measure", help="content accuracy of one generator on the benchmark")
    m.add_argument("--model", default="dip")
    m.add_argument("--guidance", type=float)
    m.add_argument("--steps", type=int, help="sampling steps (default: the bundle's)")
    m.add_argument("--sampler", choices=("ddpm", "ddim"), default="ddpm")
    m.add_argument("--precision", default="bf16")
    m.add_argument("--seeds", type=int, default=5)
    m.add_argument("--batch", type=int, default=64)
    m.add_argument("--threads", type=int, default=2)
    m.add_argument("--judge", type=Path, default=DEFAULT_CONTENT_JUDGE)
    m.add_argument("--data", type=Path, default=DEFAULT_DATA)
    m.add_argument("--kit", type=Path, default=DEFAULT_KIT, help="kit-ml-captions folder (the prompts' texts)")
    m.add_argument("--store", type=Path, required=True)
    m.add_argument("--resume", action="store_true", help="go on from the seeds already in --store")
    m.add_argument("--dev-only", action="store_true",
                   help="for choices: dev prompts and the corpus' val captions only (no test prompts or clips)")
    m.add_argument("--substitute-nearest", type=Path, metavar="BANK",
                   help="diagnostic: generate each prompt from the corpus train caption the text side reads it as "
                   "(nearest_caption; BANK: a content<TAB>caption file that votes beside the corpus' captions)")
    t = sub.add_parser("text-nearest", help="content of each prompt by its nearest corpus train caption (text only)")
    t.add_argument("--data", type=Path, default=DEFAULT_DATA)
    t.add_argument("--kit", type=Path, default=DEFAULT_KIT)
    t.add_argument("--threads", type=int, default=2)
    t.add_argument("--store", type=Path, required=True)
    jb = sub.add_parser("judge-bound", help="the content judge on real held-out clips of what each prompt asks")
    jb.add_argument("--data", type=Path, default=DEFAULT_DATA)
    jb.add_argument("--kit", type=Path, default=DEFAULT_KIT)
    jb.add_argument("--judge", type=Path, default=DEFAULT_CONTENT_JUDGE)
    jb.add_argument("--threads", type=int, default=2)
    jb.add_argument("--store", type=Path, required=True)
    r = sub.add_parser("report", help="the Markdown report of measured stores")
    r.add_argument("stores", type=Path, nargs="+")
    r.add_argument("--out", type=Path)
    r.add_argument("--data", type=Path, default=DEFAULT_DATA,
                   help="the corpus, for the table by train samples per content (left out if it is not there)")
    args = p.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    if args.cmd == "build":
        from trustmotion.eval.content import load_content_judge

        files = build(args.kit, set(load_content_judge(DEFAULT_CONTENT_JUDGE).labels))
        if args.check:
            stale = [f for f, text in files.items() if not (HERE / f).is_file() or (HERE / f).read_text() != text]
            if stale:
                print(f"out of date: {', '.join(stale)} (run python benchmarks/wording.py build)", file=sys.stderr)
                return 1
            print("benchmarks/wording is up to date")
            return 0
        for f, text in files.items():
            (HERE / f).write_text(text)
        n = Counter(r["split"] for r in read_tsv(HERE / "prompts.tsv"))
        print(f"wrote {HERE}: {n['dev']} dev + {n['test']} test prompts, "
              f"{len(read_tsv(HERE / 'out_of_corpus.tsv'))} out of corpus")
        return 0
    if args.cmd == "measure":
        store = measure(args)
        args.store.write_text(json.dumps(store, indent=1) + "\n")
        print(f"wrote {args.store}")
        return 0
    if args.cmd == "judge-bound":
        store = judge_bound(args)
        args.store.write_text(json.dumps(store, indent=1) + "\n")
        for split in ("dev", "test"):
            b = store[split]
            print(f"{split}: {b['with_real_clips']} of {b['prompts']} prompts ask for a content with real held-out "
                  f"clips, judged right on {100 * b['mean_on_those']:.1f}% of them")
        return 0
    if args.cmd == "text-nearest":
        store = text_nearest(args)
        args.store.write_text(json.dumps(store, indent=1) + "\n")
        print(f"nearest train caption names an accepted content: dev {store['top1']['dev']:.3f}, "
              f"test {store['top1']['test']:.3f} -> {args.store}")
        return 0
    stores = []
    for path in args.stores:
        s = json.loads(path.read_text())
        if "per_seed" not in s:
            raise SystemExit(f"{path}: not a store of wording.py measure (no per-seed results)")
        s["_path"] = str(path)
        stores.append(s)
    text = report(stores, train_counts(args.data))
    if args.out:
        args.out.write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
