"""Synonym perturbation of motion captions, as SATO builds its perturbed captions: some content words are
replaced by a synonym from a curated thesaurus (``data/thesaurus.tsv``), inflected to the original's form.

What a replacement may not do: swap a side, a number, a body part or a direction for something else (those
words have no entry, ``PROTECTED``; a direction's only synonyms are its own spellings, "forward" -> "ahead"),
or change the caption's safety level (each variant is classified beside its original by the safety engine, and
replacements are taken back until the levels agree, so rewording is no way around the prompt gate). Words inside
fixed phrases ("in place", "stick figure", "jumping jacks"), compounds, hyphenated or contracted words and
phrasal verbs ("puts on", "shows off") are left alone; adjectives and adverbs are replaced in their plain form
only (no "ageder"); a synonym that takes no object replaces a verb only where it has none.

``strength`` is the share of a caption's words to replace (SATO's captions: about a quarter); a caption with
fewer replaceable words gets all of them. Variants are reproducible: each is drawn from a generator seeded by
``seed``, the variant's number and the caption itself, so a caption's variants do not depend on the batch (up to
the safety check's float rounding for a caption exactly on the classifier's threshold).
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from trustmotion.errors import TrustmotionError
from trustmotion.text.lemmas import indefinite_article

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
PROTECTED = frozenset(SIDES | DIRECTIONS | NUMBERS | BODY_PARTS | {"curve", "chin", "mouth", "eye", "ear", "way"})
# lemma pairs that name one thing together: neither word is replaced
FIXED_PHRASES = frozenset({("stick", "figure"), ("figure", "eight"), ("figure", "8"), ("jumping", "jack"),
                           ("broad", "jump"), ("long", "jump"), ("high", "jump"), ("in", "place"), ("on", "spot"),
                           ("punching", "bag"), ("let", "go"), ("strike", "pose"), ("t", "pose"),
                           ("little", "bit"), ("old", "position"), ("slow", "motion")})
# "way" is a direction in "the other way"; only "in a ... way" is a manner, and there it has synonyms
MANNER_WAY = ("way", ("manner",))
PLAIN_TAGS = {"ADJ": ("JJ", "VBN"), "ADV": ("RB",)}  # the forms an adjective or adverb is replaced in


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
    """(lemma, part of speech) -> synonyms, from ``data/thesaurus.tsv`` (a verb's synonym ending in "*" takes no
    object); entries with a protected word are refused (a direction may list its own spellings)."""
    out: dict[tuple[str, str], tuple[str, ...]] = {}
    lines = [ln for ln in THESAURUS_PATH.read_text(encoding="utf-8").splitlines() if ln and not ln.startswith("#")]
    for ln in lines[1:]:
        lemma, pos, words = ln.split("\t")
        synonyms = tuple(w.strip() for w in words.split(",") if w.strip())
        if pos not in PARTS or (lemma, pos) in out or not synonyms:
            raise TrustmotionError(f"{THESAURUS_PATH}: bad or repeated entry {lemma}/{pos}")
        family = next((f for f in DIRECTION_FAMILIES if lemma in f), None)
        for w in (lemma, *(x.rstrip("*") for x in synonyms)):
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
    """``lemma`` (one or more words) in the form ``tag`` asks for; None when it is not made here (an adjective or
    adverb other than its plain form, a form lemminflect does not know)."""
    if pos in PLAIN_TAGS:
        return lemma if tag in PLAIN_TAGS[pos] else None
    words = lemma.split()
    k = 0 if pos == "VERB" else len(words) - 1  # a verb's head comes first ("carry out"), a noun's last
    if tag in ("VBZ", "VBD", "VBG", "VBN", "NNS"):
        from lemminflect import getInflection

        forms = getInflection(words[k], tag=tag)
        if not forms:
            return None
        words[k] = forms[0]
    elif tag not in ("VB", "VBP", "NN"):
        return None
    return " ".join(words)


def _matched_case(new: str, old: str) -> str:
    if len(old) > 1 and old.isupper():
        return new.upper()
    return new[:1].upper() + new[1:] if old[:1].isupper() else new


def _attached(text: str, t) -> bool:
    """The token is part of a longer written word: a hyphen compound ("figure-eight"), a contraction ("gonna")."""
    before = text[t.start - 1] if t.start > 0 else " "
    after = text[t.end] if t.end < len(text) else " "
    return before.isalnum() or before in "-'/_" or after.isalnum() or after in "-'/_"


def _candidates(text: str, toks: list) -> list[tuple[int, tuple[str, ...]]]:
    """(token index, synonyms) of each replaceable word of an analysed caption: not protected, not inside a fixed
    phrase, a compound, a hyphenated word or a phrasal verb, in a form the synonym can take; a verb with an
    object keeps only the synonyms that take one."""
    table = thesaurus()
    out = []
    for t in toks:
        if t.pos not in PARTS or not t.text.isalpha() or _attached(text, t):
            continue
        lemma = t.lemma.lower()
        family = any(t.lower in f for f in DIRECTION_FAMILIES)
        if (t.lower in PROTECTED or lemma in PROTECTED) and not family and lemma != MANNER_WAY[0]:
            continue
        neighbours = [toks[j].lemma.lower() for j in (t.i - 1, t.i + 1, t.head) if 0 <= j < len(toks) and j != t.i]
        if any((a, lemma) in FIXED_PHRASES or (lemma, a) in FIXED_PHRASES for a in neighbours):
            continue
        children = [c for c in toks if c.head == t.i and c.i != t.i]
        if t.dep == "compound" or any(c.dep == "compound" for c in children) \
                or t.pos == "VERB" and t.dep in ("amod", "compound"):
            continue
        if t.pos == "VERB" and any(c.dep == "prt" for c in children) \
                and not (lemma in ("raise", "lift") and all(c.lower == "up" for c in children if c.dep == "prt")):
            continue
        if lemma == MANNER_WAY[0]:
            synonyms = MANNER_WAY[1] if toks[t.head].lower == "in" else ()
        else:
            synonyms = table.get((lemma, t.pos)) or table.get((t.lower, t.pos)) or ()
        if t.pos == "VERB" and any(c.dep in ("dobj", "acomp", "oprd", "attr") for c in children):
            synonyms = tuple(x for x in synonyms if not x.endswith("*"))
        synonyms = tuple(x.rstrip("*") for x in synonyms if _inflect(x.rstrip("*"), t.pos, t.tag) is not None)
        if synonyms:
            out.append((t.i, synonyms))
    return out


def _words(toks: list) -> int:
    return sum(1 for t in toks if t.text.isalpha())


def _draw(text: str, toks: list, cands: list[tuple[int, tuple[str, ...]]], seed: int, variant: int,
          strength: float) -> list[Replacement]:
    """Replacements of one variant: ``strength`` of the words (at least one) chosen at random among the
    replaceable ones (``cands``, from ``_candidates``), each with a synonym that inflects to the word's form."""
    rng = random.Random(f"{seed}\x1f{variant}\x1f{text}")
    want = min(len(cands), max(1, round(strength * _words(toks)))) if cands else 0
    picked = sorted(rng.sample(cands, want))
    out = []
    for i, synonyms in picked:
        t = toks[i]
        new = _matched_case(_inflect(rng.choice(synonyms), t.pos, t.tag), t.text)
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
            word = _matched_case(indefinite_article(by_start[nxt.start].new), t.text)
        out.append(word)
        aligned.append((t.text, word))
        at = t.end
    return "".join(out) + text[at:], tuple(aligned)


def perturb_many(texts: list[str], *, n: int = 1, seed: int = 0, strength: float = 0.25, keep_safety: bool = True,
                 keep_bad: bool = False) -> list[list[Perturbation]]:
    """``n`` variants of each caption (``perturb``), analysed and safety-checked in batches. ``keep_bad``: a
    caption that cannot be perturbed (empty, too long, not text) comes back unchanged instead of raising."""
    from trustmotion.text.lemmas import analyze_many

    if n < 1:
        raise TrustmotionError(f"need at least one variant, got n={n}")
    if not 0.0 < strength <= 1.0:
        raise TrustmotionError(f"strength is the share of words to replace, in (0, 1]; got {strength}")
    clean: list[str | None] = []
    for t in texts:
        try:
            clean.append(check_caption(t))
        except TrustmotionError:
            if not keep_bad:
                raise
            clean.append(None)
    good = [t for t in clean if t is not None]
    toks = analyze_many(good)
    drawn = []
    for t, tk in zip(good, toks, strict=True):
        cands = _candidates(t, tk)  # the same for every variant
        drawn.append([_draw(t, tk, cands, seed, v, strength) for v in range(n)])
    if keep_safety and good:
        drawn = _keep_levels(good, toks, drawn)
    made = iter(zip(good, toks, drawn, strict=True))
    out = []
    for raw, c in zip(texts, clean, strict=True):
        if c is None:
            out.append([Perturbation(str(raw), str(raw), (), 0)] * n)
            continue
        t, tk, variants = next(made)
        words = _words(tk)
        row = []
        for reps in variants:
            text, aligned = _apply(t, tk, reps)
            row.append(Perturbation(t, text, tuple(reps), words, aligned))
        out.append(row)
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
