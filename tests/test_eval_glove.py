"""GloVe vectors, POS classes and caption tokens of the evaluator's text side."""

from __future__ import annotations

import numpy as np
import pytest
from spacy.parts_of_speech import IDS

from trustmotion.eval.glove import (
    N_POS,
    POS_CLASSES,
    POS_INDEX,
    SPACY_TO_CLASS,
    VIP_WORDS,
    TextVectorizer,
    caption_tokens,
    load_glove,
    pos_class,
    spacy_tokens,
)


@pytest.fixture(scope="module")
def glove():
    return load_glove()


def test_glove_loads_real_vectors(glove):
    assert glove.dim == 50 and len(glove.index) == 400_000
    assert glove.cosine("walk", "run") > glove.cosine("walk", "banana") + 0.3
    assert glove.cosine("kick", "punch") > glove.cosine("kick", "violin")
    np.testing.assert_allclose(glove["the"][:3], [0.418, 0.24968, -0.41242], atol=1e-5)  # GloVe 6B 50d row 0


def test_pos_mapping_covers_every_spacy_tag():
    assert set(IDS) <= set(SPACY_TO_CLASS)
    assert set(SPACY_TO_CLASS.values()) <= set(POS_CLASSES) and N_POS == 15
    for own in ("VERB", "NOUN", "DET", "ADP", "NUM", "AUX", "PRON", "ADJ", "ADV"):
        assert SPACY_TO_CLASS[own] == own
    assert SPACY_TO_CLASS["PROPN"] == "OTHER" and SPACY_TO_CLASS["PUNCT"] == "OTHER"


def test_motion_words_override_their_tag():
    assert pos_class("left", "ADJ") == POS_INDEX["Loc_VIP"]
    assert pos_class("kick", "NOUN") == POS_INDEX["Act_VIP"]
    assert pos_class("knee", "NOUN") == POS_INDEX["Body_VIP"]
    assert pos_class("person", "NOUN") == POS_INDEX["NOUN"]
    assert pos_class("zzz", "WEIRD") == POS_INDEX["OTHER"]
    assert all(len(v) >= 10 for v in VIP_WORDS.values())


def test_spacy_tokens_follow_humanml3d_rules():
    toks = spacy_tokens("A person walks forward, then turns left.")
    words = [t.split("/")[0] for t in toks]
    assert words == ["a", "person", "walk", "forward", "then", "turn", "left"]  # lemmas, "left" kept
    assert toks[2] == "walk/VERB" and all("/" in t for t in toks)


def test_caption_line_tokens_are_used_when_present():
    line = "a man jogs#a/DET man/NOUN jog/VERB#0.0#0.0"
    assert caption_tokens(line) == ["a/DET", "man/NOUN", "jog/VERB"]
    assert caption_tokens("a man jogs", ["x/NOUN"]) == ["x/NOUN"]
    assert caption_tokens("a man jogs##0.0#0.0") == spacy_tokens("a man jogs")


def test_vectorizer_length_excludes_padding_and_handles_oov(glove):
    v = TextVectorizer(glove)
    words, pos, lengths = v.batch([["a/DET", "man/NOUN", "run/VERB"], ["qwzxv/NOUN"]])
    assert lengths.tolist() == [5, 3]  # sos + words + eos; padding never counted
    assert words.shape == (2, 5, 50) and pos.shape == (2, 5, 15)
    np.testing.assert_allclose(words[1, 1], glove["unk"])  # out of vocabulary -> unk / OTHER
    assert pos[1, 1].argmax() == POS_INDEX["OTHER"]
    np.testing.assert_allclose(words[1, 3:], np.tile(glove["unk"], (2, 1)))  # padding is unk
    assert pos[0, 3].argmax() == POS_INDEX["Act_VIP"] and pos[0, 2].argmax() == POS_INDEX["NOUN"]
    long = v.encode(["walk/VERB"] * 30)
    assert long[2] == 22  # 20 words kept, plus sos and eos
