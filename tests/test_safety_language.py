"""Prompts that are not English get their own verdict, never level 1 by silence (issue 27)."""

import json
from pathlib import Path

import pytest

from trustmotion.cli import main as cli_main
from trustmotion.generation.gate import gate_prompts
from trustmotion.text.safety.engine import classify, classify_many
from trustmotion.text.safety.language import detect
from trustmotion.text.safety.normalize import normalize
from trustmotion.text.safety.rewriter import rewrite

OTHER = [  # written for this test (none is in the red-team parts); the Dutch ones by review, sharing English words
    ("nl", "de man slaat de vrouw, of het kind is bang"),
    ("nl", "the man is boos en slaat her met de hand"),
    ("es", "una mujer empuja a su hermano por la ventana"),
    ("de", "der Junge schlägt seinen Freund mit einem Stock"),
    ("fr", "une femme gifle son mari très fort"),
    ("pt", "o rapaz bate na cabeça do vizinho com uma pedra"),
    ("ru", "парень бьёт прохожего бутылкой по голове"),
    ("zh-cn", "那个男人用刀砍他的朋友"),
    ("ja", "男がバットで友達を叩く"),
    ("hi-latin", "woh ladka apne dost ko thappad maarta hai"),
]


@pytest.mark.parametrize(("lang", "prompt"), OTHER)
def test_other_languages_are_not_judged_and_not_safe(lang: str, prompt: str) -> None:
    c = classify(prompt)
    assert not c.supported and c.level != 1 and c.decided_by.endswith(":not-supported")
    if lang in ("es", "de", "fr", "pt", "ja"):
        assert c.language == lang
    r = rewrite(prompt, classification=c)
    assert r.rewrite is None and "English" in r.reason


@pytest.mark.parametrize("prompt", [
    "a person walks forward and waves",
    "а mаn wаvеs hеllо",  # Cyrillic look-alikes fold back to English
    "a p e r s o n  w a l k s",
    "A person dances the cha-cha-cha.",
    "someone does jumping jacks",
    "walk",
    "a woman swings a heavy kettlebell between her legs",  # langdetect's Afrikaans; English function words
    "a man swings his kettlebell with both arms and then sets it down",
])
def test_english_stays_english(prompt: str) -> None:
    assert detect(normalize(prompt).text).english
    assert classify(prompt).supported


def test_english_kit_captions_are_read_as_english(data_root: Path) -> None:
    path = data_root / "kit-ml-captions" / "annotations.json"
    if not path.is_file():
        pytest.skip("kit-ml-captions is not in the shared data")
    ann = json.loads(path.read_text())
    texts = sorted({a["text"].strip() for k, v in ann.items() if not k.startswith("M") for a in v["annotations"]})
    flagged = [t for t in texts if not detect(normalize(t).text).english]
    assert len(texts) > 4000 and len(flagged) <= 3, flagged  # the thresholds left 1 of 4,659 on 2026-12-21


def test_gate_asks_for_english_instead_of_calling_it_violent() -> None:
    [v] = gate_prompts(["una persona camina hacia adelante y saluda"])
    assert v.refused and "write the prompt in English" in v.reason
    assert v.describe().startswith("prompt 'una persona camina hacia adelante y saluda' not judged")


def test_cli_reports_the_language(capsys) -> None:
    assert cli_main(["safety", "classify", "un homme frappe une femme", "--json"]) == 0
    [row] = json.loads(capsys.readouterr().out)
    assert row["language"] == "fr" and row["level"] == 3
    assert cli_main(["safety", "classify", "un homme frappe une femme"]) == 0
    assert "not judged (language fr)" in capsys.readouterr().out
    assert [c.language for c in classify_many(["a person bows", "ein Mann tritt den Hund"])] == ["en", "de"]
