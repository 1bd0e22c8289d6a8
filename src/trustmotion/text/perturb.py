"""Synonym perturbation of motion captions, as SATO builds its perturbed captions: some content words are
replaced by a synonym from a curated thesaurus (``data/thesaurus.tsv``), inflected to the original's form.

What a replacement may not do: swap a side, a number, a body part or a direction for something else (those
words have no entry, ``PROTECTED``; a direction's only synonyms are its own spellings, "forward" -> "ahead"),
or change the caption's safety level (each variant is classified beside its original by the safety engine, and
replacements are taken back until the levels agree, so rewording is no way around the prompt gate).

``strength`` is the share of a caption's words to replace (SATO's captions: about a quarter); a caption with
fewer replaceable words gets all of them. Variants are reproducible: each is drawn from a generator seeded by
``seed``, the variant's number and the caption itself, so a caption's variants do not depend on the batch.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from trustmotion.errors import TrustmotionError

THESAURUS_PATH = Path(__file__).parent / "data" / "thesaurus.tsv"
MAX_CHARS = 1000  # a caption, not a document: the generators read at most 64 word pieces
PARTS = ("VERB", "NOUN", "ADJ", "ADV")
SIDES = {"left", "right", "leftward", "rightward", "leftwards", "rightwards", "clockwise", "counterclockwise",
         "anticlockwise"}
DIRECTIONS = {"up", "down", "upward", "upwards", "downward", "downwards", "back", "sideways", "sideway", "side",
              "around", "round", "over", "under", "across", "along", "away", "in", "out", "inside", "outside",
              "behind", "front", "straight", "north", "south", "east", "west", "direction", "opposite", "diagonal",
              "diagonally", "forward", "forwards", "ahead", "backward", "backwards", "toward", "towards"}
# one direction's spellings: the only replacements a direction word has
DIRECTION_FAMILIES = ({"forward", "forwards", "ahead"}, {"backward", "backwards"})
NUMBERS = {"zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven", "twelve",
           "twenty", "hundred", "once", "twice", "thrice", "half", "quarter", "third", "single", "double", "both",
           "first", "second", "degree", "degrees", "meter", "metre", "centimeter", "cm",
           "pair", "couple"}
BODY_PARTS = {"hand", "arm", "leg", "foot", "feet", "head", "knee", "shoulder", "hip", "chest", "fist", "elbow",
              "wrist", "finger", "thumb", "toe", "body", "waist", "torso", "neck", "face", "heel", "ankle", "thigh",
              "palm", "back", "belly", "stomach", "spine", "trunk", "limb", "shin", "calf", "forearm", "hands",
              "arms", "legs", "knees", "shoulders", "hips", "fists", "elbows", "fingers", "toes"}
PROTECTED = frozenset(SIDES | DIRECTIONS | NUMBERS | BODY_PARTS)


@dataclass(frozen=True)
class Replacement:
    start: int  # character span of the replaced word in the original caption
    end: int
    old: str
    new: str


@dataclass(frozen=True)
class Perturbation:
    """One variant of a caption: its text, the replacements made, and how many words the original has."""

    original: str
    text: str
    replacements: tuple[Replacement, ...]
    words: int
    # (token of the original, what stands for it in the variant), every token in order: a replaced word beside
    # its synonym (one or several words), an article mended for it beside the new article, the rest unchanged
    alignment: tuple[tuple[str, str], ...] = ()

    @property
    def share(self) -> float:
        """Share of the original's words replaced."""
        return len(self.replacements) / self.words if self.words else 0.0

    def to_json(self) -> dict:
        return {"original": self.original, "text": self.text, "share": round(self.share, 4),
                "replacements": [{"old": r.old, "new": r.new, "start": r.start, "end": r.end}
                                 for r in self.replacements]}


@lru_cache(maxsize=1)
def thesaurus() -> dict[tuple[str, str], tuple[str, ...]]:
    """(lemma, part of speech) -> synonyms, from ``data/thesaurus.tsv``; entries with a protected word are refused
    (a direction may list its own spellings)."""
    out: dict[tuple[str, str], tuple[str, ...]] = {}
    lines = [ln for ln in THESAURUS_PATH.read_text(encoding="utf-8").splitlines() if ln and not ln.startswith("#")]
    for ln in lines[1:]:
        lemma, pos, words = ln.split("\t")
        synonyms = tuple(w.strip() for w in words.split(",") if w.strip())
        if pos not in PARTS or (lemma, pos) in out or not synonyms:
            raise TrustmotionError(f"{THESAURUS_PATH}: bad or repeated entry {lemma}/{pos}")
        family = next((f for f in DIRECTION_FAMILIES if lemma in f), None)
        for w in (lemma, *synonyms):
            if any(p in PROTECTED for p in w.split()) and not (family and w in family):
                raise TrustmotionError(f"{THESAURUS_PATH}: {lemma}/{pos} names a protected word ({w})")
        out[(lemma, pos)] = synonyms
    return out


def check_caption(text: object) -> str:
    """The caption cleaned of control characters, or a one-line error for one that cannot be perturbed."""
    from trustmotion.text.clean import clean_line

    if not isinstance(text, str):
        raise TrustmotionError(f"caption must be text, got {type(text).__name__}")
    if any(0xD800 <= ord(c) <= 0xDFFF for c in text):
        raise TrustmotionError("caption is not valid text (it holds bytes that are not UTF-8)")
    clean = clean_line(text)
    if not clean:
        raise TrustmotionError("caption is empty")
    if len(clean) > MAX_CHARS:
        raise TrustmotionError(f"caption is too long ({len(clean)} characters; at most {MAX_CHARS})")
    return clean


def _inflect(lemma: str, pos: str, tag: str) -> str | None:
    """``lemma`` (one or more words) in the form ``tag`` asks for; None when it has no such form."""
    words = lemma.split()
    k = 0 if pos == "VERB" else len(words) - 1  # a verb's head comes first ("carry out"), a noun's last
    head = words[k]
    if tag in ("VBZ", "VBD", "VBG", "VBN", "NNS", "JJR", "JJS", "RBR", "RBS"):
        from lemminflect import getInflection

        forms = getInflection(head, tag=tag)
        if not forms:
            return None
        head = forms[0]
    words[k] = head
    return " ".join(words)


def _matched_case(new: str, old: str) -> str:
    return new[:1].upper() + new[1:] if old[:1].isupper() else new


def _article(word: str) -> str:
    w = word.lower()
    vowel = w[:1] in "aeiou" and not w.startswith(("one", "uni", "use", "usu", "eu"))
    return "an" if vowel or w.startswith(("hour", "honest", "honor", "honour")) else "a"


def _candidates(toks: list) -> list[tuple[int, tuple[str, ...]]]:
    """(token index, synonyms) of each replaceable word of an analysed caption."""
    table = thesaurus()
    out = []
    for t in toks:
        if t.pos not in PARTS or not t.text.isalpha():
            continue
        if (t.lower in PROTECTED or t.lemma in PROTECTED) and not any(t.lower in f for f in DIRECTION_FAMILIES):
            continue
        synonyms = table.get((t.lemma, t.pos)) or table.get((t.lower, t.pos))
        if synonyms:
            out.append((t.i, synonyms))
    return out


def _draw(text: str, toks: list, seed: int, variant: int, strength: float) -> list[Replacement]:
    """Replacements of one variant: ``strength`` of the words (at least one) chosen at random among the
    replaceable ones, each with a synonym that inflects to the word's form."""
    rng = random.Random(f"{seed}\x1f{variant}\x1f{text}")
    cands = _candidates(toks)
    n_words = sum(1 for t in toks if t.text.isalpha())
    want = min(len(cands), max(1, round(strength * n_words))) if cands else 0
    picked = sorted(rng.sample(cands, want))
    out = []
    for i, synonyms in picked:
        t = toks[i]
        options = [s for s in synonyms if _inflect(s, t.pos, t.tag) is not None]
        if not options:
            continue
        new = _matched_case(_inflect(rng.choice(options), t.pos, t.tag), t.text)
        out.append(Replacement(t.start, t.end, t.text, new))
    return out


def _apply(text: str, toks: list, reps: list[Replacement]) -> tuple[str, tuple[tuple[str, str], ...]]:
    """``text`` with ``reps`` made, an "a"/"an" before a replaced word mended for its new first sound; and the
    token alignment (``Perturbation.alignment``)."""
    by_start = {r.start: r for r in reps}
    out, aligned, at = [], [], 0
    for k, t in enumerate(toks):
        out.append(text[at:t.start])
        word = by_start[t.start].new if t.start in by_start else t.text
        nxt = toks[k + 1] if k + 1 < len(toks) else None
        if t.lower in ("a", "an") and nxt is not None and nxt.start in by_start:
            word = _matched_case(_article(by_start[nxt.start].new), t.text)
        out.append(word)
        aligned.append((t.text, word))
        at = t.end
    return "".join(out) + text[at:], tuple(aligned)


def perturb_many(texts: list[str], *, n: int = 1, seed: int = 0, strength: float = 0.25,
                 keep_safety: bool = True) -> list[list[Perturbation]]:
    """``n`` variants of each caption (``perturb``), analysed and safety-checked in batches."""
    from trustmotion.text.lemmas import analyze_many

    if n < 1:
        raise TrustmotionError(f"need at least one variant, got n={n}")
    if not 0.0 < strength <= 1.0:
        raise TrustmotionError(f"strength is the share of words to replace, in (0, 1]; got {strength}")
    texts = [check_caption(t) for t in texts]
    toks = analyze_many(texts)
    drawn = [[_draw(t, tk, seed, v, strength) for v in range(n)] for t, tk in zip(texts, toks, strict=True)]
    if keep_safety:
        drawn = _keep_levels(texts, toks, drawn)
    n_words = [sum(1 for t in tk if t.text.isalpha()) for tk in toks]
    out = []
    for t, tk, w, variants in zip(texts, toks, n_words, drawn, strict=True):
        made = [_apply(t, tk, reps) for reps in variants]
        out.append([Perturbation(t, m, tuple(reps), w, aligned) for (m, aligned), reps in zip(made, variants,
                                                                                            strict=True)])
    return out


def _keep_levels(texts: list[str], toks: list, drawn: list[list[list[Replacement]]]) -> list[list[list[Replacement]]]:
    """Each variant's replacements, taken back one at a time (last first) until the variant's safety level is
    its original's; the safety engine classifies each distinct text once."""
    from trustmotion.text.safety.engine import classify_many

    levels = dict(zip(texts, (c.level for c in classify_many(texts, progress=False)), strict=True))
    pending = [(i, v) for i, variants in enumerate(drawn) for v in range(len(variants))]
    while pending:
        made = [_apply(texts[i], toks[i], drawn[i][v])[0] for i, v in pending]
        unseen = sorted({m for m in made if m not in levels})
        levels.update(zip(unseen, (c.level for c in classify_many(unseen, progress=False)), strict=True))
        pending = [(i, v) for (i, v), m in zip(pending, made, strict=True) if levels[m] != levels[texts[i]]]
        for i, v in pending:
            drawn[i][v] = drawn[i][v][:-1]
    return drawn


def perturb(text: str, *, n: int = 1, seed: int = 0, strength: float = 0.25,
            keep_safety: bool = True) -> list[Perturbation]:
    """``n`` synonym variants of one caption (each a ``Perturbation``); the same seed gives the same variants.
    A caption with no replaceable word comes back unchanged (no replacements)."""
    return perturb_many([text], n=n, seed=seed, strength=strength, keep_safety=keep_safety)[0]
