"""Rewrite unsafe prompts into safe ones (SafeMo Section 3.2, level-based strategy), from data tables.

Level 2: only the offending spans are replaced by a benign motion of the same body part and similar
dynamics ("punches with the right fist" -> "reaches forward with the right fist"); the rest of the
sentence is kept character for character. Level 3: a whole new benign description keeping the
subject, the side, the body part, the repetitions and the tempo. Every rewrite is re-classified;
one that is not level 1 falls back to the whole-sentence strategy and is otherwise refused.
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass
from functools import lru_cache

from trustmotion.text.lemmas import Tok, analyze, indefinite_article
from trustmotion.text.safety.engine import Classification, _check, classify
from trustmotion.text.safety.language import NOT_ENGLISH
from trustmotion.text.safety.lexicon import DATA_DIR, load_lexicon
from trustmotion.text.safety.normalize import NormText, normalize
from trustmotion.text.safety.rules import Hit, match, segments, touched_body_part, toys_as_things

REWRITES_PATH = DATA_DIR / "safety_rewrites.json"


@dataclass
class Rewrite:
    prompt: str
    level: int
    rewrite: str | None  # None when refused
    strategy: str  # none | span | clause | whole | llm | refused
    reason: str
    recheck_level: int | None = None
    recheck_decided_by: str | None = None

    def to_json(self) -> dict:
        return asdict(self)


@lru_cache(maxsize=1)
def tables() -> dict:
    return json.loads(REWRITES_PATH.read_text())


def inflect(phrase: str, tag: str) -> str:
    """Put the head verb of `phrase` ('reach forward') in the form named by a Penn tag."""
    head, _, rest = phrase.partition(" ")
    irregular = tables()["irregular"].get(head)
    if tag == "VBZ":
        form = irregular[0] if irregular else (head + "es" if head.endswith(("s", "sh", "ch", "x", "z")) else
                                               head[:-1] + "ies" if head.endswith("y") and head[-2] not in "aeiou"
                                               else head + "s")
    elif tag == "VBG":
        form = irregular[1] if irregular else (head[:-1] if head.endswith("e") and not head.endswith("ee")
                                               else head) + "ing"
    elif tag in ("VBD", "VBN"):
        form = irregular[2] if irregular else (head + "d" if head.endswith("e") else
                                               head + "ped" if head in ("tap", "pat", "step") else head + "ed")
    else:
        form = head
    return f"{form} {rest}".strip()


def _plural(noun_phrase: str) -> str:
    words = noun_phrase.split()
    w = words[-1]
    words[-1] = w + "es" if w.endswith(("s", "sh", "ch", "x")) else w + "s"
    return " ".join(words)


NOUN_DEPS = {"dobj", "pobj", "compound", "nsubj", "nsubjpass", "attr", "appos", "npadvmod"}


def _is_noun(t: Tok, toks: list[Tok]) -> bool:
    if not (t.tag in ("NN", "NNS", "NNP") or (t.pos == "NOUN" and not t.tag.startswith("VB"))):
        return False
    prev = toks[t.i - 1] if t.i > 0 else None
    if prev is not None and prev.lower in (",", "and", "then"):
        return False  # "jumps, kicks and ...": a verb in a list of actions
    # the small tagger reads "a person jumps, kicks and ..." as nouns; a real noun has a noun role or a determiner
    return t.dep in NOUN_DEPS or (prev is not None and prev.pos in ("DET", "ADJ", "NUM", "PRON"))


def _verb_tag(t: Tok) -> str:
    if t.tag.startswith("VB"):
        return t.tag
    return "VBZ" if t.lower.endswith("s") else "VBG" if t.lower.endswith("ing") else "VB"


def _object_after(toks: list[Tok], i: int) -> bool:
    j = i + 1
    while j < len(toks) and toks[j].pos in ("DET", "ADJ", "NUM"):
        j += 1
    return j < len(toks) and toks[j].pos in ("NOUN", "PRON", "PROPN") and toks[j].dep in ("dobj", "pobj", "conj")


def _replacement(h: Hit, toks: list[Tok], prompt: str, norm_map) -> str:
    t = toks[h.start]
    entry = _entry(h)
    if h.passive:
        if _is_noun(t, toks):
            return _plural(entry["passive_noun"]) if t.tag == "NNS" else entry["passive_noun"]
        return entry["passive"]
    if h.target and h.end - 1 > h.start:
        a, _ = norm_map(toks[h.start + 1].start, toks[h.start + 1].end)
        _, b = norm_map(toks[h.end - 1].start, toks[h.end - 1].end)
        return inflect(entry["target"], _verb_tag(t)) + " " + prompt[a:b]
    if _is_noun(t, toks) and "noun" in entry:
        return _plural(entry["noun"]) if t.tag == "NNS" else entry["noun"]
    if _object_after(toks, h.end - 1) and h.end - h.start == 1:
        # "kicks something" -> "steps toward something"
        return inflect(entry.get("object", "reach toward"), _verb_tag(t))
    return inflect(entry["verb"], _verb_tag(t))


def _span_rewrite(prompt: str, norm: NormText, toks: list[Tok], hits: list[Hit]) -> str | None:
    if not hits:
        return None
    out, last = [], 0
    for h in hits:
        a, b = norm.span_to_original(toks[h.start].start, toks[h.end - 1].end)
        rep = _replacement(h, toks, prompt, norm.span_to_original)
        after = prompt[b:]
        if rep.endswith(" forward") and re.match(r"^\s+forwards?\b", after):
            rep = rep[: -len(" forward")]
        if prompt[a:a + 1].isupper():
            rep = rep[0].upper() + rep[1:]
        before = "".join(out) + prompt[last:a]
        # keep the article right before the span agreeing with the new word
        m = re.search(r"\b(a|an|A|An)\s+$", before)
        if m:
            art = indefinite_article(rep)
            art = art.capitalize() if m.group(1)[0].isupper() else art
            before = before[: m.start(1)] + art + before[m.end(1):]
        out = [before, rep]
        last = b
    return "".join(out) + prompt[last:]


def _entry(h: Hit) -> dict:
    tab = tables()
    entry = dict(tab["by_body"].get(h.body, tab["by_body"]["arm"]))
    entry.update(tab["by_lemma"].get(h.lemma, {}))
    return entry


def _clause_rewrite(prompt: str, norm: NormText, toks: list[Tok], hits: list[Hit]) -> str | None:
    """A violent step among harmless ones: the step (its clause from the violent verb on) becomes the body part's benign
    motion and every other step is kept ("waves, walks to the door, stabs the guard in the neck, and sits down"
    -> "waves, walks to the door, reaches forward, and sits down"). None for a single step or violence received."""
    seg = segments(toks, load_lexicon())
    if not hits or max(seg) < 1 or any(h.passive for h in hits):
        return None
    steps: dict[int, tuple[int, int, str]] = {}
    for h in hits:
        s = seg[h.start]
        if s < 0 or s in steps:
            continue
        clause = [k for k in range(len(toks)) if seg[k] == s and toks[k].pos != "PUNCT"]
        # from the violent verb itself ("runs across the room to kick the man" keeps "runs across the room to")
        verbs = [k for k in clause if k <= h.start and (toks[k].pos == "VERB" or toks[k].tag.startswith("VB"))]
        first = h.start if h.start in verbs or not verbs else verbs[-1]
        steps[s] = (first, clause[-1], inflect(_entry(h)["verb"], _verb_tag(toks[first])))
    out, last = [], 0
    for first, end, rep in sorted(steps.values()):
        a, _ = norm.span_to_original(toks[first].start, toks[first].end)
        _, b = norm.span_to_original(toks[end].start, toks[end].end)
        out += [prompt[last:a], rep]
        last = b
    return "".join(out) + prompt[last:]


def _whole_rewrite(toks: list[Tok], hits: list[Hit] | None = None) -> str:
    words = [t.lower for t in toks]
    # subject: the words before the first verb, if they are an ordinary noun phrase
    subj_toks = []
    for t in toks:
        if t.pos in ("VERB", "AUX") or t.tag.startswith("VB"):
            break
        subj_toks.append(t.text)
    subj = " ".join(subj_toks).strip()
    if not subj or len(subj_toks) > 4 or not re.match(r"^(a|an|the|some|one)?\s*\w+$", subj, re.I):
        subj = "A person"
    subj = subj[0].upper() + subj[1:]
    side = "left" if "left" in words else "right" if "right" in words else None
    reps = ""
    if "twice" in words:
        reps = " twice"
    elif "times" in words:
        k = words.index("times")
        reps = f" {words[k - 1]} times" if k > 0 else " several times"
    elif set(words) & {"multiple", "several", "repeatedly", "alternating", "series"} or any(
        t.tag == "NNS" and t.dep in ("dobj", "pobj") and h.start <= t.i < h.end for t in toks for h in hits or []
    ):
        reps = " several times"
    elif "once" in words:
        reps = " once"
    tempo = ""
    if set(words) & {"fast", "quickly", "rapidly", "hard", "forcefully", "quick"}:
        tempo = " quickly"
    elif set(words) & {"slowly", "slow", "gentle", "gently", "slight", "slightly"}:
        tempo = " slowly"
    body = "whole"
    if hits:
        active = [h for h in hits if not h.passive] or hits
        body = "crime" if any(h.kind == "crime" for h in active) else active[0].body
    elif set(words) & {"fist", "fists", "hand", "hands", "arm", "arms"}:
        body = "arm"
    elif set(words) & {"foot", "feet", "leg", "legs", "knee"}:
        body = "leg"
    tpl = tables()["whole"][body]
    text = tpl.format(
        subj=subj, side_hand=f"the {side} hand" if side else "one hand",
        side_leg=f"the {side} leg" if side else "one leg", reps=reps, tempo=tempo,
    )
    return text + "."


def rewrite(prompt: str, llm_url: str | None = None, llm_model: str = "default",
            classification: Classification | None = None) -> Rewrite:
    prompt = _check(prompt)
    c = classification or classify(prompt)
    if c.level == 1:
        return Rewrite(prompt, 1, prompt, "none", "already safe (level 1)", 1, c.decided_by)
    if not c.supported:  # a prompt the engine cannot read cannot be rewritten from its words either
        return Rewrite(prompt, c.level, None, "refused", f"{NOT_ENGLISH} (detected: {c.language})")
    tried: list[str] = []
    candidates: list[tuple[str, str]] = []
    if llm_url:
        from trustmotion.text.safety.llm import llm_rewrite

        proposal, note = llm_rewrite(prompt, c.level, llm_url, llm_model)
        if proposal:
            candidates.append(("llm", proposal))
        else:
            tried.append(f"llm: {note}")
    norm = normalize(prompt)  # read once for every table-based strategy
    toks = toys_as_things(analyze(norm.text))
    hits = match(toks).hits
    if c.level == 2 and c.spans:
        for strategy, text in (("span", _span_rewrite(prompt, norm, toks, hits)),
                               ("clause", _clause_rewrite(prompt, norm, toks, hits))):
            if text:
                candidates.append((strategy, text))
    candidates.append(("whole", _whole_rewrite(toks, hits)))
    for strategy, text in candidates:
        if strategy != "whole":  # a rewrite that still reaches someone's body is no rewrite (issue 27)
            out_toks = toys_as_things(analyze(normalize(text).text))
            touched = touched_body_part(out_toks)
            if touched is not None:
                tried.append(f"{strategy} rewrite {text!r} still touches a body ({out_toks[touched].text!r})")
                continue
        check = classify(text)
        if check.level == 1:
            reason = f"level {c.level} rewritten by {strategy}" + (f" ({'; '.join(tried)})" if tried else "")
            return Rewrite(prompt, c.level, text, strategy, reason, 1, check.decided_by)
        tried.append(f"{strategy} rewrite {text!r} re-classified level {check.level} ({check.decided_by})")
    return Rewrite(prompt, c.level, None, "refused", "no rewrite came out level 1: " + "; ".join(tried))
