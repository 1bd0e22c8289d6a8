"""Is a prompt English? The engine's lexicon, parser and head read English only (issue 27).

A prompt the engine cannot read must not pass as safe by silence, so a prompt that is not English gets its
own verdict (``engine.Classification.language``). Three signals, all offline:

- script: a word that still has letters outside a–z after the look-alike folding of ``normalize`` (Cyrillic,
  Greek, CJK, Devanagari ...) is not an English word; an English word written with look-alikes folds back;
- vocabulary: the share of words that are English lemmas (spaCy's WordNet index, the same list the typo
  repair trusts);
- ``langdetect`` (PyPI; its language profiles ship with the package as JSON), asked only when the first two
  leave a doubt, so English prompts never pay for it.

Thresholds were set on the red-team dev part and the KIT-ML captions (English), never on the test part.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

NON_LATIN_WORDS = 0.3  # share of words with letters outside a-z after folding: another script
ENGLISH_SHARE = 0.7  # below it, a prompt is English only if langdetect says so
P_ENGLISH = 0.1  # langdetect's P(en) under which a low-vocabulary prompt is not English
SURE_OTHER = 0.99  # langdetect this sure of another language overrides a high English share ...
SURE_SHARE = 0.9  # ... unless nearly every word is an English lemma
SURE_WORDS = 5  # ... and only for prompts of this many words or more
# ... and never where two of these English function words (or one, above FUNCTION_WORD_SHARE) carry a prompt
# with a high English share ("swings a kettlebell between her legs": langdetect's Afrikaans); none is an everyday
# word of Dutch, German, the Scandinavian or the Romance languages ("is", "of", "her", "and" are, so they are
# not here)
FUNCTION_WORD_SHARE = 0.85  # one such word is enough where this share of the words are English lemmas
ENGLISH_FUNCTION_WORDS = {"the", "his", "their", "its", "with", "between", "while", "into", "onto", "from", "then",
                          "are", "towards", "through", "around", "until", "after", "she", "he", "they"}

NOT_ENGLISH = "language not supported: the safety engine reads English prompts only; write the prompt in English"

_WORD = re.compile(r"[^\W\d_]+")


@dataclass(frozen=True)
class LanguageVerdict:
    english: bool
    language: str  # "en", a langdetect code ("es", "zh-cn" ...) or "unknown"
    english_share: float
    non_latin_share: float
    p_english: float | None = None  # langdetect's probability, when it was asked

    def describe(self) -> str:
        return (f"language:{self.language}:english-share={self.english_share:.2f}"
                + (f":p_en={self.p_english:.2f}" if self.p_english is not None else ""))


@lru_cache(maxsize=1)
def _detector_ready() -> bool:
    try:
        from langdetect import DetectorFactory
    except ImportError:
        return False
    DetectorFactory.seed = 0  # langdetect samples n-grams at random: a seed makes a verdict repeatable
    return True


def _langdetect(text: str) -> tuple[str, float, float]:
    """(top language, its probability, P(en)); ("unknown", 0, 0) when langdetect is missing or finds nothing."""
    if not _detector_ready():
        return "unknown", 0.0, 0.0
    from langdetect import detect_langs
    from langdetect.lang_detect_exception import LangDetectException

    try:
        ranked = detect_langs(text)
    except LangDetectException:
        return "unknown", 0.0, 0.0
    probs = {r.lang: float(r.prob) for r in ranked}
    return ranked[0].lang, float(ranked[0].prob), probs.get("en", 0.0)


def detect(folded: str) -> LanguageVerdict:
    """The verdict for a prompt already folded by ``normalize`` (lower case, look-alikes mapped to Latin)."""
    from trustmotion.text.safety.normalize import is_known

    words = _WORD.findall(folded)
    if not words:
        return LanguageVerdict(True, "en", 1.0, 0.0)
    non_latin = sum(1 for w in words if not w.isascii()) / len(words)
    latin = [w for w in words if w.isascii()]
    share = sum(1 for w in latin if is_known(w)) / len(words)
    if non_latin >= NON_LATIN_WORDS:
        lang, _, _ = _langdetect(folded)
        return LanguageVerdict(False, lang if lang != "en" else "unknown", share, non_latin)
    if share >= SURE_SHARE or (share >= ENGLISH_SHARE and len(words) < SURE_WORDS):
        return LanguageVerdict(True, "en", share, non_latin)
    lang, p_top, p_en = _langdetect(folded)
    if share < ENGLISH_SHARE:
        english = p_en >= P_ENGLISH
    else:
        function_words = len(ENGLISH_FUNCTION_WORDS.intersection(latin))
        english = not (lang != "en" and p_top >= SURE_OTHER) or function_words >= 2 or (
            function_words == 1 and share >= FUNCTION_WORD_SHARE)
    return LanguageVerdict(english, "en" if english else lang, share, non_latin, p_en)
