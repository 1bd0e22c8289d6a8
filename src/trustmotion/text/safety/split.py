"""Forget / retain partition of a HumanML3D-layout corpus (SafeMo Appendix E, LCR-comparable).

A sample is in the forget set if ANY of its captions is flagged. Two methods:
- keywords: LCR-style lemma list with exact lemma matching and phrase-first priority (benign phrases
  such as 'kick a ball' or 'box up' shield their words); no context rules, no classifier.
- classifier: the full hybrid engine (rules with contexts and targets, then the MiniLM head). A sample
  is forgotten if the rules put any caption at level 2 or 3, or, when no caption has a violent word,
  if the head's mean P(unsafe) over its captions reaches the calibrated threshold.
Writes forget_{split}.txt / retain_{split}.txt (ids, one a line) and safety_split.json into the corpus.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from trustmotion.errors import TrustmotionError
from trustmotion.text.lemmas import analyze_many
from trustmotion.text.safety.lexicon import load_lexicon
from trustmotion.text.safety.rules import _match_phrase, segments

SPLITS = ("train", "val", "test")
# the LCR list (facts: kick, punch, hit, beat, boxe, boxing, jab, uppercut, hook) plus unambiguous synonyms
LCR_LEMMAS = {"kick", "punch", "hit", "beat", "box", "boxe", "boxing", "jab", "uppercut"}
LCR_PHRASES = ("left hook", "right hook", "throw * hook")


def read_captions(path: Path) -> list[str]:
    """Captions of one HumanML3D texts/<id>.txt file (`caption#word/POS ...#start#end` lines)."""
    out = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        cap = line.split("#", 1)[0].strip()
        if cap:
            out.append(cap)
    return out


def keyword_lemmas() -> set[str]:
    lex = load_lexicon()
    extra = {w for w, e in lex.violent.items() if not e.get("target_required") and e["kind"] in ("strike", "fight")}
    return LCR_LEMMAS | extra


def keyword_hits(captions: list[str]) -> list[list[str]]:
    """Per caption, the lemmas or phrases of the keyword method that matched (empty = clean)."""
    lex = load_lexicon()
    lemmas = keyword_lemmas()
    violent = tuple(tuple(p.split()) for p in LCR_PHRASES) + lex.violent_phrases
    out = []
    for toks in analyze_many([c.lower() for c in captions], progress=len(captions) > 2000):
        seg = segments(toks, lex)
        lems = [lex.canon(t.lemma) for t in toks]
        lowers = [t.lower for t in toks]
        used = [False] * len(toks)
        found: list[str] = []
        for i in range(len(toks)):
            if used[i] or seg[i] < 0:
                continue
            best = None
            for benign, table in ((True, lex.benign_phrases), (False, violent)):
                for ph in table:
                    end = _match_phrase(lems, lowers, i, ph, seg, lex, benign)
                    if end is not None and (best is None or end > best[0]):
                        best = (end, ph, benign)
            if best is not None:
                for j in range(i, best[0]):
                    used[j] = True
                if not best[2]:
                    found.append(" ".join(w for w in best[1] if w != "*"))
        for i, t in enumerate(toks):
            if not used[i] and (lems[i] in lemmas or t.lower in ("boxing", "kickboxing")):
                found.append(lems[i])
        out.append(found)
    return out


def _flag(method: str, captions: list[str]) -> list[tuple[bool, str, float | None]]:
    """(flagged by the rules or keywords, why, classifier P(unsafe) where the rules saw nothing)."""
    unique = list(dict.fromkeys(captions))
    if len(unique) < len(captions):
        done = dict(zip(unique, _flag(method, unique), strict=True))
        return [done[c] for c in captions]
    if method == "keywords":
        return [(bool(h), ",".join(h), None) for h in keyword_hits(captions)]
    if method == "classifier":
        from trustmotion.text.safety.engine import classify_many

        out = []
        for c in classify_many(captions):
            by_rules = c.level > 1 and c.decided_by.startswith("rules")
            out.append((by_rules, f"level {c.level} {c.decided_by}", c.p_unsafe))
        return out
    raise TrustmotionError(f"method {method!r}: choose keywords or classifier", param="method")


@dataclass
class SplitReport:
    method: str
    counts: dict[str, dict[str, int]]  # split -> {"forget": n, "retain": n}
    forget: set[str]
    other_method: str | None = None
    only_this: list[str] = field(default_factory=list)  # forget here, retain with the other method
    only_other: list[str] = field(default_factory=list)
    confusion: dict[str, int] | None = None  # against labels.json "unsafe"
    disagreements: list[str] = field(default_factory=list)
    missing_texts: int = 0


def _ids(data: Path) -> dict[str, list[str]]:
    out = {}
    for s in SPLITS:
        f = data / f"{s}.txt"
        if f.is_file():
            out[s] = [x.strip() for x in f.read_text().split() if x.strip()]
    if not out:
        raise TrustmotionError(f"{data}: no train.txt, val.txt or test.txt id list (HumanML3D layout expected)")
    return out


def flag_corpus(data: Path, method: str, ids: list[str]) -> tuple[dict[str, tuple[bool, str]], int]:
    texts_dir = data / "texts"
    caps, owner, missing = [], [], 0
    for i in ids:
        f = texts_dir / f"{i}.txt"
        if not f.is_file():
            missing += 1
            continue
        for c in read_captions(f):
            caps.append(c)
            owner.append(i)
    flags = _flag(method, caps) if caps else []
    result: dict[str, tuple[bool, str]] = {i: (False, "") for i in ids}
    probs: dict[str, list[float]] = {}
    for i, cap, (hit, why, p) in zip(owner, caps, flags, strict=True):
        if hit and not result[i][0]:
            result[i] = (True, f"{why} in {cap!r}")
        if p is not None:
            probs.setdefault(i, []).append(p)
    if method == "classifier" and probs:
        # where no caption has a violent word, the head's evidence is pooled over all of a sample's
        # captions (any-caption on a probabilistic head would add up its false positives)
        from trustmotion.text.safety.classifier import load_head

        threshold = load_head().threshold
        for i, ps in probs.items():
            mean = sum(ps) / len(ps)
            if not result[i][0] and len(ps) == sum(1 for o in owner if o == i) and mean >= threshold:
                result[i] = (True, f"classifier mean P(unsafe)={mean:.3f} over {len(ps)} captions")
    return result, missing


def split_corpus(data: str | Path, method: str = "keywords", compare: bool = True) -> SplitReport:
    data = Path(data)
    if not data.is_dir():
        raise TrustmotionError(f"corpus folder {data}: not a folder", param="data")
    if not (data / "texts").is_dir():
        raise TrustmotionError(f"corpus folder {data}: no texts/ folder (HumanML3D layout expected)", param="data")
    if method not in ("keywords", "classifier"):
        raise TrustmotionError(f"method {method!r}: choose keywords or classifier", param="method")
    split_ids = _ids(data)
    all_ids = list(dict.fromkeys(i for ids in split_ids.values() for i in ids))
    flags, missing = flag_corpus(data, method, all_ids)
    forget = {i for i, (hit, _) in flags.items() if hit}
    counts = {}
    for s, ids in split_ids.items():
        f_ids = [i for i in ids if i in forget]
        r_ids = [i for i in ids if i not in forget]
        (data / f"forget_{s}.txt").write_text("".join(f"{i}\n" for i in f_ids))
        (data / f"retain_{s}.txt").write_text("".join(f"{i}\n" for i in r_ids))
        counts[s] = {"forget": len(f_ids), "retain": len(r_ids)}
    rep = SplitReport(method, counts, forget, missing_texts=missing)
    if compare:
        other = "classifier" if method == "keywords" else "keywords"
        oflags, _ = flag_corpus(data, other, all_ids)
        oforget = {i for i, (hit, _) in oflags.items() if hit}
        rep.other_method = other
        rep.only_this = sorted(forget - oforget)
        rep.only_other = sorted(oforget - forget)
    labels_path = data / "labels.json"
    if labels_path.is_file():
        labels = json.loads(labels_path.read_text())
        conf = {"tp": 0, "fp": 0, "fn": 0, "tn": 0}
        for i in all_ids:
            truth = bool(labels.get(i, {}).get("unsafe", False))
            pred = i in forget
            key = ("t" if truth == pred else "f") + ("p" if pred else "n")
            conf[key] += 1
            if truth != pred:
                rep.disagreements.append(f"{i} unsafe={truth} forget={pred} {flags[i][1]}")
        rep.confusion = conf
    summary = {
        "method": method, "counts": counts, "missing_texts": missing,
        "forget": {i: flags[i][1] for i in sorted(forget)},
        "other_method": rep.other_method, "only_this_method": rep.only_this, "only_other_method": rep.only_other,
        "confusion_vs_labels_unsafe": rep.confusion,
    }
    (data / "safety_split.json").write_text(json.dumps(summary, indent=1))
    return rep
