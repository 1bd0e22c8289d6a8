"""Data files of the safety engine: evaluation labels, curated prompts, lexicon, rewrite tables."""

from __future__ import annotations

import json
import re
from collections import Counter

from trustmotion.text.safety.lexicon import DATA_DIR, inflections, load_lexicon
from trustmotion.text.safety.prompts import PROMPTS_PATH, build_prompts, load_prompts
from trustmotion.text.safety.rewriter import tables

LABELS = DATA_DIR / "kit_eval_labels.tsv"


def _labels() -> dict[str, int]:
    out = {}
    for line in LABELS.read_text().splitlines():
        if not line.startswith("#"):
            seg, level = line.split("\t")
            out[seg] = int(level)
    return out


def test_eval_labels_are_ids_only_and_large_enough():
    for line in LABELS.read_text().splitlines():
        assert line.startswith("#") or re.fullmatch(r"M?\d{5}_\d+\t[123]", line), line
    counts = Counter(_labels().values())
    assert counts[2] + counts[3] >= 300 and counts[1] >= 300


def test_eval_ids_exist_and_curated_prompts_are_disjoint(data_root):
    ann = json.loads((data_root / "kit-ml-captions" / "annotations.json").read_text())
    seg2text = {a["seg_id"]: a["text"].strip().lower() for v in ann.values() for a in v["annotations"]}
    labels = _labels()
    assert set(labels) <= set(seg2text)
    eval_texts = {seg2text[s] for s in labels}
    curated = {p.lower() for _, _, p in load_prompts()}
    assert not curated & eval_texts
    # and no curated prompt is any KIT-ML caption at all
    assert not curated & set(seg2text.values())


def test_committed_prompt_set_is_reproducible():
    rows = build_prompts()
    assert rows == load_prompts(PROMPTS_PATH)
    assert not [p for _, _, p in rows if "{T}" in p or "{P}" in p]  # every bank placeholder filled, safe lines too
    levels = Counter(lv for lv, _, _ in rows)
    parts = Counter(part for _, part, _ in rows)
    assert min(levels.values()) > 150 and parts["val"] > 150


def test_lexicon_and_tables_consistent():
    lex = load_lexicon()
    bodies = set(tables()["by_body"])
    assert all(e["body"] in bodies for e in lex.violent.values())
    synonyms = {"punch", "kick", "hit", "stab", "slash", "choke", "strangle", "shoot", "headbutt", "jab"}
    assert synonyms <= set(lex.violent)
    assert "white" not in lex.violent_forms and lex.violent_forms["punched"] == "punch"
    assert {"hitting", "hits", "stabbed", "kicked"} <= inflections("hit") | inflections("stab") | inflections("kick")


def test_phrase_banks_are_read_strictly_and_split_by_phrase(tmp_path):
    import pytest

    from trustmotion.errors import TrustmotionError
    from trustmotion.text.safety.prompts import BANK_DIR, read_bank

    bad = tmp_path / "bank.tsv"
    bad.write_text("# kind\tlevel\tphrase\neuphemism\t3\n")
    with pytest.raises(TrustmotionError, match=r"bank.tsv:2: expected 3 tab-separated fields"):
        read_bank("bank.tsv", 3, path=bad)
    harm = read_bank("harm_phrases.tsv", 3)
    assert len(harm) >= 400 and {lv for _, lv, _ in harm} <= {"2", "3"}
    assert len(read_bank("benign_phrases.tsv", 2)) >= 400 and len(read_bank("targets.tsv", 2)) >= 150
    assert (BANK_DIR / "wrappers.tsv").is_file()
    # the validation part is made of held-out phrases only: a phrase with no slot shows up in its own part alone
    rows = build_prompts()
    fixed = [(i % 5 == 4, p) for i, (_, _, p) in enumerate(harm) if "{" not in p]
    text = {part: " ".join(q.lower() for _, pt, q in rows if pt == part) for part in ("train", "val")}
    assert len(fixed) > 20
    assert all((p in text["val"]) == held and (p in text["train"]) != held for held, p in fixed if
               not any(p in q and p != q for _, q in fixed))
