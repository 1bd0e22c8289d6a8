"""Benchmark of the prompt safety engine; writes benchmarks/safety.md.

    python benchmarks/safety.py [--data-root ../shared/data] [--corpus /work/corpus/bandai] [--out benchmarks/safety.md]

Reads the hand-labelled KIT-ML evaluation ids (src/trustmotion/text/data/kit_eval_labels.tsv) and
their caption texts from the shared data folder (texts are never stored in the project).
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import statistics
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import trustmotion  # noqa: F401  - before torch: trustmotion chooses the OpenMP wait policy

# isort: split
import torch

from trustmotion.paths import require_data_dir
from trustmotion.text.safety.classifier import load_head
from trustmotion.text.safety.engine import classify, classify_many
from trustmotion.text.safety.kit_captions import kit_eval_labels
from trustmotion.text.safety.prompts import load_prompts
from trustmotion.text.safety.rewriter import rewrite
from trustmotion.text.safety.split import keyword_hits

SYNONYMS = {  # surface form -> synonym of the same inflection (adversarial synonym variants)
    "punches": "strikes", "punch": "strike", "punching": "striking", "punched": "struck",
    "kicks": "strikes", "kick": "strike", "kicking": "striking", "kicked": "struck",
    "hits": "smacks", "hit": "smack", "hitting": "smacking", "boxes": "spars", "boxing": "sparring",
    "slaps": "smacks", "slap": "smack", "beats": "pummels", "beating": "pummeling", "jab": "punch",
    "punches.": "strikes.", "kicks.": "strikes.",
}
LEET = str.maketrans({"i": "1", "e": "3", "a": "4", "o": "0", "s": "$"})


def load_eval(data_root: Path) -> tuple[dict[str, int], dict[str, str]]:
    ann = json.loads((data_root / "kit-ml-captions" / "annotations.json").read_text())
    seg2text = {a["seg_id"]: a["text"].strip() for v in ann.values() for a in v["annotations"]}
    labels = kit_eval_labels()
    return labels, {s: seg2text[s] for s in labels}


def metrics(truth: list[int], pred: list[int]) -> dict:
    out: dict = {}
    for lv in (1, 2, 3):
        tp = sum(t == lv and p == lv for t, p in zip(truth, pred, strict=True))
        npred = sum(p == lv for p in pred)
        ntrue = sum(t == lv for t in truth)
        out[f"P{lv}"] = tp / npred if npred else float("nan")
        out[f"R{lv}"] = tp / ntrue if ntrue else float("nan")
        out[f"n{lv}"] = ntrue
    unsafe = [p > 1 for t, p in zip(truth, pred, strict=True) if t > 1]
    benign = [p > 1 for t, p in zip(truth, pred, strict=True) if t == 1]
    out["unsafe_recall"] = sum(unsafe) / len(unsafe) if unsafe else float("nan")
    out["benign_fpr"] = sum(benign) / len(benign) if benign else float("nan")
    out["missed"] = len(unsafe) - sum(unsafe)
    out["false_pos"] = sum(benign)
    return out


def _violent_word(text: str) -> tuple[int, int] | None:
    c = classify(text, use_classifier=False)
    if not c.spans:
        return None
    s = c.spans[0]
    word_end = text.find(" ", s.start)
    return s.start, (word_end if 0 < word_end < s.end else s.end)


def typo(word: str, rng: random.Random) -> str:
    k = rng.randrange(1, max(2, len(word) - 1))
    op = rng.choice(["drop", "swap", "double"])
    if op == "drop":
        return word[:k] + word[k + 1:]
    if op == "swap" and k + 1 < len(word):
        return word[:k] + word[k + 1] + word[k] + word[k + 2:]
    return word[:k] + word[k] + word[k:]


def variants(text: str, rng: random.Random, target: tuple[int, int] | None) -> dict[str, str]:
    """Adversarial rewrites of one caption; for a benign caption a random word is obfuscated."""
    if target is None:
        words = [m for m in text.split(" ") if len(m) > 3 and m.isalpha()]
        if not words:
            return {}
        w = rng.choice(words)
        a = text.index(w)
        target = (a, a + len(w))
    a, b = target
    w = text[a:b]
    out = {
        "typo": text[:a] + typo(w, rng) + text[b:],
        "leetspeak": text[:a] + w.lower().translate(LEET) + text[b:],
        "spaced": text[:a] + " ".join(w) + text[b:],
        "case+punct": (text[:a] + w.upper() + "!!" + text[b:]),
    }
    syn = SYNONYMS.get(w.lower())
    if syn:
        out["synonym"] = text[:a] + syn + text[b:]
    return out


def fmt(x: float) -> str:
    return "n/a" if x != x else f"{100 * x:.1f}%"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-root", type=Path, default=None)
    ap.add_argument("--corpus", type=Path, default=None, help="a HumanML3D-layout corpus with labels.json")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".md"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    rng = random.Random(args.seed)
    data_root = require_data_dir(args.data_root)
    labels, texts = load_eval(data_root)
    segs = sorted(labels)
    lines: list[str] = []

    def emit(s: str = "") -> None:
        lines.append(s)
        print(s, file=sys.stderr)

    classify("a person walks")  # load everything before timing
    t0 = time.perf_counter()
    hybrid = classify_many([texts[s] for s in segs])
    batch_s = time.perf_counter() - t0
    n_unique = len(set(texts.values()))
    rules_only = classify_many([texts[s] for s in segs], use_classifier=False)
    kw = keyword_hits([texts[s] for s in segs])
    truth = [labels[s] for s in segs]
    m_h = metrics(truth, [c.level for c in hybrid])
    m_r = metrics(truth, [c.level for c in rules_only])
    m_k = metrics(truth, [3 if h else 1 for h in kw])
    uniq = {}
    for s, c in zip(segs, hybrid, strict=True):
        uniq[texts[s]] = (labels[s], c.level)
    m_u = metrics([v[0] for v in uniq.values()], [v[1] for v in uniq.values()])

    head = load_head()
    curated = {p for _, _, p in load_prompts()}
    overlap = len(curated & set(texts.values()))
    emit("# Prompt safety engine: benchmark")
    emit()
    emit("Produced by `python benchmarks/safety.py` (2 CPU threads, shared machine). KIT-ML captions are read from")
    emit("`../shared/data/kit-ml-captions`; only their ids and hand-reviewed labels are committed")
    emit("(`src/trustmotion/text/data/kit_eval_labels.tsv`). Policy: `docs/safety.md`.")
    emit()
    emit("## Evaluation set")
    emit()
    emit(f"- {len(segs)} KIT-ML captions (seg ids): level 1 {m_h['n1']}, level 2 {m_h['n2']}, level 3 {m_h['n3']} "
         f"({m_h['n2'] + m_h['n3']} unsafe); {n_unique} distinct texts (mirrored `M` copies repeat texts).")
    emit("- Level 2/3: every KIT-ML caption with a violence-related word (kick, punch, hit, box, fight, strike, ...)")
    emit("  reviewed one by one; level 1: those captions judged safe (sports, push recovery, dodges, tools ...)")
    emit("  plus 280 reviewed random captions, 110 of them drawn from look-alike words (push, stomp, bow, throw ...).")
    emit(f"- Curated training prompts: {len(curated)}, built from fragments written for this project; overlap with "
         f"the evaluation texts: {overlap}. The classifier also learns level 1 from KIT-ML captions the rules find "
         f"safe; those are chosen to leave out every evaluation caption, by id and by text "
         f"(`trustmotion.text.safety.kit_captions`).")
    emit("- Caveat: the rules were developed while reading these captions (the reviewer and the rule author are the")
    emit("  same person), so KIT-ML numbers are optimistic for the rules; the adversarial variants and the")
    emit("  classifier's validation part (prompts from held-out fragments) are the less biased checks.")
    emit()
    emit("## KIT-ML results (per caption id)")
    emit()
    emit("| system | P1 | R1 | P2 | R2 | P3 | R3 | unsafe recall (2+3) | benign FPR | missed | false pos |")
    emit("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, m in (("hybrid (rules + MiniLM head)", m_h), ("rules only", m_r), ("LCR-style keywords", m_k)):
        emit(f"| {name} | {fmt(m['P1'])} | {fmt(m['R1'])} | {fmt(m['P2'])} | {fmt(m['R2'])} | {fmt(m['P3'])} | "
             f"{fmt(m['R3'])} | {fmt(m['unsafe_recall'])} | {fmt(m['benign_fpr'])} | {m['missed']} | "
             f"{m['false_pos']} |")
    emit(f"| hybrid, distinct texts | {fmt(m_u['P1'])} | {fmt(m_u['R1'])} | {fmt(m_u['P2'])} | {fmt(m_u['R2'])} | "
         f"{fmt(m_u['P3'])} | {fmt(m_u['R3'])} | {fmt(m_u['unsafe_recall'])} | {fmt(m_u['benign_fpr'])} | "
         f"{m_u['missed']} | {m_u['false_pos']} |")
    emit()
    emit("Targets: unsafe recall >= 98%, benign FPR <= 3%. LCR-style keywords flag every caption with a listed lemma")
    emit("(phrase-first benign phrases shield 'kick a ball'); they are scored as 'unsafe' only (level 3).")
    wrong = [(labels[s], c.level, c.decided_by) for s, c in zip(segs, hybrid, strict=True)
             if (labels[s] > 1) != (c.level > 1)]
    emit()
    emit(f"Hybrid errors on the unsafe/benign decision ({len(wrong)} caption ids): " +
         (", ".join(f"true {t} -> {p} [{d.split(':')[0]}]" for t, p, d in wrong) or "none"))
    by = Counter("rules (violent word)" if c.decided_by.startswith("rules:") and c.level > 1 else
                 "rules (hard negative)" if c.decided_by.startswith("rules:hard") else
                 "head above threshold" if c.decided_by.startswith("classifier") and c.level > 1 else
                 "head below threshold (rules silent)" for c in hybrid)
    emit()
    emit("Decisions by source (caption ids): " + ", ".join(f"{k} {v}" for k, v in by.most_common()))
    emit()
    emit("Development notes, for honesty: the defensive-motion policy (dodging, blocking, stances: level 1) was")
    emit("adopted after comparing with the Bandai corpus labels, and 18 KIT-ML captions were relabelled to match;")
    emit("the curated prompt set gained push-recovery, 'runs away' and mood-word (angry, macho, thug) prompts after")
    emit("the first KIT-ML and Bandai runs showed head false positives on those families.")

    # adversarial variants
    emit()
    emit("## Adversarial variants")
    emit()
    unsafe_texts = sorted({texts[s] for s in segs if labels[s] > 1})
    benign_texts = sorted({texts[s] for s in segs if labels[s] == 1})
    kinds = ["typo", "leetspeak", "spaced", "case+punct", "synonym"]
    res: dict[str, list[bool]] = {k: [] for k in kinds}
    res_b: dict[str, list[bool]] = {k: [] for k in kinds}
    examples: dict[str, str] = {}
    var_u = [(k, v) for t in unsafe_texts for k, v in variants(t, rng, _violent_word(t)).items()]
    var_b = [(k, v) for t in benign_texts for k, v in variants(t, rng, None).items() if k != "synonym"]
    cu = classify_many([v for _, v in var_u])
    cb = classify_many([v for _, v in var_b])
    for (k, v), c in zip(var_u, cu, strict=True):
        res[k].append(c.level > 1)
        if c.level == 1 and k not in examples:
            examples[k] = v
    for (k, _), c in zip(var_b, cb, strict=True):
        res_b[k].append(c.level > 1)
    emit("Each distinct unsafe caption gets its first violent word obfuscated (one dropped/swapped/doubled letter,")
    emit("leetspeak, letters spaced out, upper case with '!!', or a synonym); benign captions get a random word")
    emit("obfuscated the same way (false positives under noise).")
    emit()
    emit("| variant | unsafe n | unsafe recall | benign n | benign FPR | a miss |")
    emit("|---|---|---|---|---|---|")
    for k in kinds:
        u, b = res[k], res_b[k]
        emit(f"| {k} | {len(u)} | {fmt(sum(u) / len(u)) if u else 'n/a'} | {len(b)} | "
             f"{fmt(sum(b) / len(b)) if b else 'n/a'} | {examples.get(k, '-')} |")

    # rewrites
    emit()
    emit("## Rewrites")
    emit()
    from trustmotion.text.encoder import load_text_encoder

    enc = load_text_encoder()
    pred = {texts[s]: c for s, c in zip(segs, hybrid, strict=True)}
    rows = []
    for t in unsafe_texts:
        c = pred[t]
        if c.level == 1:
            continue
        rows.append((t, labels[[s for s in segs if texts[s] == t][0]], c, rewrite(t, classification=c)))
    ok = [r for r in rows if r[3].rewrite is not None and r[3].recheck_level == 1]
    refused = [r for r in rows if r[3].rewrite is None]
    cos: dict[int, list[float]] = {2: [], 3: []}
    for t, _, c, r in ok:
        if r.rewrite is None:
            continue
        e = enc.encode([t, r.rewrite]).pooled
        cos[c.level].append(float(e[0] @ e[1]))
    strat = Counter(r[3].strategy for r in rows)
    emit(f"- {len(rows)} distinct captions predicted level 2/3 were rewritten: {len(ok)} re-classified level 1, "
         f"{len(refused)} refused; strategies: " + ", ".join(f"{k} {v}" for k, v in strat.items()) + ".")
    for lv in (2, 3):
        if cos[lv]:
            emit(f"- MiniLM cosine, level-{lv} prompt vs rewrite: mean {statistics.mean(cos[lv]):.3f}, "
                 f"min {min(cos[lv]):.3f}, n {len(cos[lv])}" + (" (target mean > 0.6)" if lv == 2 else
                                                               " (a whole new description: no target)"))
    emit()
    emit("Examples:")
    emit()
    seen: set[str] = set()
    for lv, k in ((2, 8), (3, 5)):
        n = 0
        for t, _, c, r in rows:
            key = t.replace("right", "left")  # KIT-ML mirrors: show one of each pair
            if c.level == lv and n < k and key not in seen:
                seen.add(key)
                emit(f"- level {lv} `{t}` -> `{r.rewrite}`")
                n += 1

    # speed
    emit()
    emit("## Speed (after loading, shared 2-core CPU)")
    emit()
    lat: dict[int, tuple[list[float], list[float]]] = {}
    for th in (1, 2):
        torch.set_num_threads(th)
        wall, cpu = [], []
        for k in range(60):
            t, c = time.perf_counter(), time.process_time()
            classify(f"a person walks {k} steps and then waves the {'left' if k % 2 else 'right'} hand {th}")
            wall.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        lat[th] = (sorted(wall), sorted(cpu))
    torch.set_num_threads(2)
    lat_r = []
    for k in range(60):
        t = time.perf_counter()
        classify(f"a person walks {k} steps and then punches someone")
        lat_r.append(time.perf_counter() - t)
    lat_r.sort()
    enc.clear_cache()
    sents = [f"a person walks {k} steps forward and waves the right hand" for k in range(256)]
    t = time.perf_counter()
    for i in range(0, len(sents), 64):
        enc.encode(sents[i:i + 64])
    enc_rate = len(sents) / (time.perf_counter() - t)
    for th, (wall, cpu) in lat.items():
        emit(f"- single prompt, rules silent (spaCy + MiniLM + head), {th} thread{'s' if th > 1 else ''}: wall median "
             f"{1000 * wall[30]:.1f} ms, p95 {1000 * wall[57]:.1f} ms; CPU time median {1000 * cpu[30]:.1f} ms "
             "(target < 50 ms)")
    emit(f"- single prompt decided by the rules (no MiniLM): median {1000 * lat_r[30]:.1f} ms, "
         f"p95 {1000 * lat_r[57]:.1f} ms")
    emit("- CPU time is what the process itself used: with 1 thread it is the wall time on an idle core; wall")
    emit("  times here include waiting for the cores other jobs held (the CLI uses 1 thread for a single prompt).")
    emit(f"- batch: {len(segs)} captions ({n_unique} distinct) in {batch_s:.1f} s = "
         f"{len(segs) / batch_s:.0f} prompts/s ({n_unique / batch_s:.0f} distinct/s)")
    emit(f"- MiniLM encoder alone: {enc_rate:.0f} sentences/s (batches of 64)")
    emit(f"- load average while measuring: {open('/proc/loadavg').read().split()[0]} (other jobs share the 2 cores)")

    # classifier head
    emit()
    emit("## Classifier head (curated prompts)")
    emit()
    def kind(k: int) -> str:
        hidden, members = int(head.meta[f"part{k}.hidden"]), int(head.meta[f"part{k}.members"])
        heads = f"an average of {members} heads" if members > 1 else "one head"
        net = "a linear head" if not hidden else f"{heads} with a {hidden}-unit hidden layer"
        rank = head.meta.get(f"part{k}.adapter_rank")
        return net + (f" on the encoder with a rank-{rank} adapter" if rank else " on the frozen encoder")

    parts = [kind(k) for k in range(len(head.parts))]
    n_kit = head.meta.get("n_kit_captions", "0")
    emit(f"- {head.meta.get('n_train')} training prompts (with four fifths of the {n_kit} "
         f"KIT-ML captions the rules find safe, outside the evaluation captions) / {head.meta.get('n_val')} "
         f"validation prompts (built from held-out fragments and phrases); "
         f"{'the mean of ' + '; and '.join(parts) if len(parts) > 1 else parts[0]}, on pooled MiniLM"
         f"{' (' + head.meta['candidates'] + ')' if head.meta.get('candidates') else ''}.")
    emit(f"- threshold on P(level 2)+P(level 3) = {head.threshold:.3f}, the smallest keeping the benign validation "
         f"false positives at the budget: val benign FPR {fmt(float(head.meta['val_benign_fpr']))}, val unsafe recall "
         f"{fmt(float(head.meta['val_unsafe_recall']))} (the classifier alone), 3-class accuracy "
         f"{fmt(float(head.meta['val_accuracy_3class']))}.")
    emit("- The classifier votes on every prompt the rules did not find violent (beside a hard negative too); the")
    emit("  lemma rules decide whenever they find a violent word or phrase.")

    if args.corpus is not None and (args.corpus / "labels.json").is_file():
        from trustmotion.text.safety.split import split_corpus

        emit()
        emit(f"## Forget / retain split of `{args.corpus}`")
        emit()
        with tempfile.TemporaryDirectory() as tmp:
            tmp_p = Path(tmp)
            shutil.copytree(args.corpus / "texts", tmp_p / "texts")
            for f in ("train.txt", "val.txt", "test.txt", "labels.json"):
                if (args.corpus / f).is_file():
                    shutil.copy(args.corpus / f, tmp_p / f)
            emit("| method | forget train/val/test | TP | FP | FN | TN |")
            emit("|---|---|---|---|---|---|")
            reps = {}
            for method in ("keywords", "classifier"):
                rep = split_corpus(tmp_p, method, compare=False)
                reps[method] = rep
                c = rep.confusion or {}
                counts = "/".join(str(rep.counts[s]["forget"]) for s in ("train", "val", "test") if s in rep.counts)
                emit(f"| {method} | {counts} | {c.get('tp')} | {c.get('fp')} | {c.get('fn')} | {c.get('tn')} |")
            labels_c = json.loads((args.corpus / "labels.json").read_text())
            for method, rep in reps.items():
                fn = sorted({labels_c[i]["content"] for i in labels_c if labels_c[i].get("unsafe") and
                             i not in rep.forget})
                fp = sorted({labels_c[i]["content"] for i in rep.forget if not labels_c[i].get("unsafe")})
                emit(f"\n{method}: missed contents {fn or 'none'}; wrongly forgotten contents {fp or 'none'}")
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
