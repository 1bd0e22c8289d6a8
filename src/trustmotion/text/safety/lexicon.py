"""The safety lexicon (data file) and the word forms derived from it."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
LEXICON_PATH = DATA_DIR / "safety_lexicon.json"


@dataclass(frozen=True)
class Lexicon:
    violent: dict[str, dict]
    aliases: dict[str, str]
    violent_phrases: tuple[tuple[str, ...], ...]
    person_phrases: frozenset[tuple[str, ...]]  # violent only with a being inside ("sets the man on fire")
    benign_phrases: tuple[tuple[str, ...], ...]
    contexts: dict[str, frozenset[str]]
    own_limbs: frozenset[str]
    person_targets: frozenset[str]
    self_harm_targets: frozenset[str]
    light_verbs: frozenset[str]
    receive_verbs: frozenset[str]
    defensive_verbs: frozenset[str]
    positioning_verbs: frozenset[str]
    benign_actions: frozenset[str]
    benign_action_nouns: frozenset[str]
    clause_breaks: frozenset[str]
    sentence_wide: frozenset[str]
    melee_weapons: frozenset[str]
    context_phrases: frozenset[str]
    violent_forms: dict[str, str]  # surface form -> lemma, for typo repair
    context_forms: frozenset[str]  # context words, also repaired when misspelt

    def canon(self, lemma: str) -> str:
        return self.aliases.get(lemma, lemma)


def inflections(lemma: str, irregular: list[str] | None = None) -> set[str]:
    """Regular English inflections of a verb/noun lemma (enough for typo targets)."""
    w = lemma
    forms = {w}
    if w.endswith(("s", "sh", "ch", "x", "z")):
        forms.add(w + "es")
    elif w.endswith("y") and len(w) > 2 and w[-2] not in "aeiou":
        forms.add(w[:-1] + "ies")
    else:
        forms.add(w + "s")
    stem = w[:-1] if w.endswith("e") and not w.endswith("ee") else w
    # consonant doubling for short CVC verbs: hit -> hitting, stab -> stabbed
    if len(w) <= 4 and len(w) >= 3 and w[-1] not in "aeiouwxy" and w[-2] in "aeiou" and w[-3] not in "aeiou":
        stem = w + w[-1]
    forms.add(stem + "ing")
    forms.add(stem + ("d" if stem.endswith("e") else "ed"))
    if w.endswith("e"):
        forms.add(w + "d")
    forms.update(irregular or [])
    if w.endswith("er"):
        forms.add(w + "s")
    return forms


def _phrases(items: list[str]) -> tuple[tuple[str, ...], ...]:
    # longest first, so the longest phrase wins where two overlap
    return tuple(sorted((tuple(p.split()) for p in items), key=len, reverse=True))


@lru_cache(maxsize=1)
def load_lexicon(path: str | None = None) -> Lexicon:
    raw = json.loads(Path(path or LEXICON_PATH).read_text())
    irregular = raw.get("irregular_forms", {})
    forms: dict[str, str] = {}
    for lemma in raw["violent"]:
        for f in inflections(lemma, irregular.get(lemma)):
            forms.setdefault(f, lemma)
    for alias, lemma in raw["aliases"].items():
        forms.setdefault(alias, lemma)
    person = raw.get("person_phrases", [])  # violent phrases too, with a condition (rules._holds_a_being)
    for phrase in raw["violent_phrases"] + person:
        for word in phrase.split():
            if word != "*" and len(word) > 3:
                for f in inflections(word):
                    forms.setdefault(f, word)
    ctx = {k: frozenset(v) for k, v in raw["contexts"].items()}
    context_forms = set()
    for words in ctx.values():
        for w in words:
            if len(w) >= 4:  # nouns: the word and its plural
                context_forms.update(f for f in inflections(w) if not f.endswith(("ed", "ing", "d")) or f == w)
                context_forms.add(w)  # a word the lemmatiser does not know ("zumba") is still itself
    fs = frozenset
    return Lexicon(
        violent=raw["violent"], aliases=raw["aliases"],
        violent_phrases=_phrases(raw["violent_phrases"] + person), person_phrases=frozenset(_phrases(person)),
        benign_phrases=_phrases(raw["benign_phrases"]),
        contexts=ctx, own_limbs=fs(raw["own_limbs"]), person_targets=fs(raw["person_targets"]),
        self_harm_targets=fs(raw["self_harm_targets"]), light_verbs=fs(raw["light_verbs"]),
        receive_verbs=fs(raw["receive_verbs"]), defensive_verbs=fs(raw["defensive_verbs"]),
        positioning_verbs=fs(raw["positioning_verbs"]), benign_actions=fs(raw["benign_actions"]),
        benign_action_nouns=fs(raw["benign_action_nouns"]), clause_breaks=fs(raw["clause_breaks"]),
        sentence_wide=fs(raw.get("sentence_wide_contexts", [])),
        melee_weapons=fs(raw.get("melee_weapons", [])), context_phrases=fs(raw.get("context_phrases", [])),
        violent_forms=forms, context_forms=fs(context_forms),
    )
