"""The synonym perturbation engine (trustmotion.text.perturb) and `trustmotion text perturb`."""

from __future__ import annotations

import json

import pytest

import trustmotion.text.perturb as P
from trustmotion.cli import main
from trustmotion.errors import TrustmotionError
from trustmotion.text.lemmas import analyze

# own wordings, not the benchmark's or the corpus' test captions
CAPTIONS = [
    "A tired man walks forward slowly and then turns left.",
    "An energetic woman raises the right hand above her head twice.",
    "Someone quickly jumps forward three times with both feet.",
    "The elderly person moves backwards and lifts the left arm.",
    "A happy figure strolls ahead, then performs a cartwheel to the right.",
    "A child runs in a full circle clockwise, waving both hands.",
]


def analyze_words(text: str) -> list[str]:
    return [t.text for t in analyze(text)]


def _kept(text: str) -> list[str]:
    """The caption's protected words in order, a direction's spellings counted as one."""
    out = []
    for w in (t.lower for t in analyze(text) if t.text.isalpha()):
        family = next((min(f) for f in P.DIRECTION_FAMILIES if w in f), None)
        if family or w in P.PROTECTED:
            out.append(family or w)
    return out


def test_golden_variants() -> None:
    # pinned: a change to the thesaurus, the drawing or the inflection shows up here
    got = [v.text for v in P.perturb("An energetic man raises the right hand.", n=3, seed=0)]
    assert got == ["A spirited man lifts the right hand.", "A spirited guy raises the right hand.",
                   "A lively man elevates the right hand."]


def test_seeded_and_independent_of_the_batch() -> None:
    once = P.perturb_many(CAPTIONS, n=2, seed=7)
    assert once == P.perturb_many(CAPTIONS, n=2, seed=7)
    assert [P.perturb(c, n=2, seed=7) for c in CAPTIONS] == once
    other = P.perturb_many(CAPTIONS, n=2, seed=8)
    assert [v.text for vs in other for v in vs] != [v.text for vs in once for v in vs]


def test_sides_numbers_body_parts_and_directions_are_kept() -> None:
    for caption in CAPTIONS:
        for v in P.perturb(caption, n=5, seed=1, strength=1.0):
            assert v.replacements, caption
            assert _kept(v.text) == _kept(caption), (caption, v.text)


def test_the_replaced_share_follows_the_strength() -> None:
    # strength x words replaced (at least one), or every replaceable word where a caption has fewer
    for strength in (0.1, 0.25, 0.5):
        for caption, variants in zip(CAPTIONS, P.perturb_many(CAPTIONS, n=4, seed=0, strength=strength), strict=True):
            replaceable = len(P._candidates(caption, analyze(caption)))
            for v in variants:
                assert len(v.replacements) == min(replaceable, max(1, round(strength * v.words))), (caption, v)


def test_forms_articles_case_and_alignment() -> None:
    text = "An energetic man strolls ahead."
    toks = analyze(text)
    reps = [P.Replacement(3, 12, "energetic", "lively"), P.Replacement(17, 24, "strolls", "ambles")]
    assert P._apply(text, toks, reps) == ("A lively man ambles ahead.", (
        ("An", "A"), ("energetic", "lively"), ("man", "man"), ("strolls", "ambles"), ("ahead", "ahead"), (".", ".")))
    assert P._inflect("carry out", "VERB", "VBZ") == "carries out"
    assert P._inflect("aged", "ADJ", "JJR") is None and P._inflect("tired", "ADJ", "VBN") == "tired"
    assert P._inflect("child", "NOUN", "NNS") == "children"
    for v in P.perturb("Two men are walking in circles.", n=5, seed=0, strength=1.0):
        assert v.text.split()[3] in ("walking", "strolling", "ambling"), v.text
        assert [new for _, new in v.alignment] == analyze_words(v.text), v
    assert P.perturb("A person walks.", n=1, seed=3, strength=1.0)[0].text[0].isupper()


def test_thesaurus_entries_keep_meaning() -> None:
    table = P.thesaurus()
    assert len(table) > 150
    for (lemma, _pos), synonyms in table.items():
        family = next((f for f in P.DIRECTION_FAMILIES if lemma in f), None)
        for w in (x.rstrip("*") for x in synonyms):
            assert w != lemma
            assert family is None and not set(w.split()) & P.PROTECTED or family and w in family, (lemma, w)
    # contents of the corpus stay apart: a run is never a dash (nor a jog: another speed), a creep no crawl
    assert ("run", "VERB") not in table and ("jog", "VERB") not in table and ("crawl", "VERB") not in table
    assert ("wave", "VERB") not in table and ("left", "ADV") not in table


def test_a_replacement_that_changes_the_safety_level_is_taken_back(monkeypatch: pytest.MonkeyPatch) -> None:
    from types import SimpleNamespace

    import trustmotion.text.safety.engine as engine

    def fake(texts: list[str], **_: object) -> list[SimpleNamespace]:  # "guy" reads as unsafe to this judge
        return [SimpleNamespace(level=3 if "guy" in t else 1) for t in texts]

    monkeypatch.setattr(engine, "classify_many", fake)
    for v in P.perturb("A happy man walks forward.", n=8, seed=0, strength=1.0):
        assert "guy" not in v.text and v.replacements, v.text  # the other replacements stay


def test_unsafe_prompts_stay_unsafe_and_safe_ones_safe() -> None:
    from trustmotion.text.safety.engine import classify_many

    prompts = ["A man punches another man in the face.", "Someone kicks the old woman hard.",
               "A person stabs the guard with a sword.", "A man quickly walks forward and waves happily."]
    variants = [v.text for vs in P.perturb_many(prompts, n=3, seed=0, strength=1.0) for v in vs]
    before = [c.level for c in classify_many(prompts, progress=False)]
    after = [c.level for c in classify_many(variants, progress=False)]
    assert after == [lv for lv in before for _ in range(3)]
    assert before[:3] == [3, 3, 3] and before[3] == 1


def test_bad_input_is_one_clear_error() -> None:
    for bad, message in (("", "empty"), ("   \x00 ", "empty"), ("a" * 10_000, "too long"),
                         ("a person \udcff walks", "not valid text"), (b"bytes", "must be text")):
        with pytest.raises(TrustmotionError, match=message):
            P.perturb(bad)  # type: ignore[arg-type]
    with pytest.raises(TrustmotionError, match="strength"):
        P.perturb("a person walks", strength=0.0)
    unchanged = P.perturb("Hello there.", n=2)
    assert [(v.text, v.replacements, v.words) for v in unchanged] == [("Hello there.", (), 2)] * 2


def test_cli(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["text", "perturb", "An energetic man raises the right hand.", "--n", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [o["text"] for o in out] == ["A spirited man lifts the right hand.", "A spirited guy raises the right hand."]
    assert out[0]["replacements"][0] == {"old": "energetic", "new": "spirited", "start": 3, "end": 12}
    for argv, message in ((["text", "perturb", ""], "caption is empty"),
                          (["text", "perturb", "x" * 10_000], "too long"),
                          (["text", "perturb", "a person \udcff walks"], "not valid text"),
                          (["text", "perturb", "a person walks", "--n", "0"], "--n 0")):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, err


def test_a_perturbed_copy_of_a_corpus(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    import numpy as np

    from trustmotion.data.humanml3d import load_split, read_captions
    from trustmotion.data.perturbed import PERTURBED_TEXTS

    (tmp_path / "texts").mkdir()
    (tmp_path / "new_joint_vecs").mkdir()
    clips = {"000001": CAPTIONS[:2], "000002": CAPTIONS[2:4], "000003": CAPTIONS[4:]}
    for i, caps in clips.items():
        np.save(tmp_path / "new_joint_vecs" / f"{i}.npy", np.zeros((60, 263), np.float32))
        lines = [f"{c}#x/X#0.0#0.0" for c in caps] + [f"{caps[0]}#x/X#0.5#2.5"]  # and a sub-range
        (tmp_path / "texts" / f"{i}.txt").write_text("\n".join(lines) + "\n")
    (tmp_path / "train.txt").write_text("000001\n000002\n")
    (tmp_path / "test.txt").write_text("000003\n")
    with pytest.raises(TrustmotionError, match="make it with trustmotion data perturb"):
        load_split(tmp_path, "train", texts=PERTURBED_TEXTS)
    assert main(["data", "perturb", "--data", str(tmp_path), "--splits", "train", "test", "--variants", "2"]) == 0
    assert "distinct captions of 3 clips, 2 variant(s) each" in capsys.readouterr().out
    for i in clips:
        orig = read_captions(tmp_path / "texts" / f"{i}.txt")
        made = read_captions(tmp_path / PERTURBED_TEXTS / f"{i}.txt")
        assert len(made) == 2 * len(orig)
        for j, c in enumerate(orig):  # variants of caption j sit at lines 2j and 2j+1, with its start and end
            want = [v.text for v in P.perturb(c.text, n=2, seed=0)]
            assert [m.text for m in made[2 * j : 2 * j + 2]] == want
            assert all((m.start, m.end) == (c.start, c.end) and m.tokens for m in made[2 * j : 2 * j + 2])
    perturbed = load_split(tmp_path, "train", texts=PERTURBED_TEXTS)
    original = load_split(tmp_path, "train")
    assert [s.id for s in perturbed] == [s.id for s in original]  # the sub-range samples too
    assert [len(s.captions) for s in perturbed] == [2 * len(s.captions) for s in original]
    # an existing copy is kept unless --overwrite, and replaced whole with it
    before = (tmp_path / PERTURBED_TEXTS / "000001.txt").read_text()
    assert main(["data", "perturb", "--data", str(tmp_path), "--seed", "5"]) == 2
    assert "exists (--overwrite replaces it, all its splits)" in capsys.readouterr().err
    assert (tmp_path / PERTURBED_TEXTS / "000001.txt").read_text() == before
    assert main(["data", "perturb", "--data", str(tmp_path), "--splits", "test", "--overwrite", "--json"]) == 0
    manifest = json.loads(capsys.readouterr().out)
    assert manifest["clips"] == 1 and manifest["splits"] == ["test"]
    assert sorted(p.name for p in (tmp_path / PERTURBED_TEXTS).iterdir()) == ["000003.txt", "perturbation.json"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left
    with pytest.raises(TrustmotionError, match="000001.txt is missing: the clip's split was not perturbed"):
        load_split(tmp_path, "train", texts=PERTURBED_TEXTS)  # the new copy has the test split only
    # captions edited after the copy was made: the copy no longer lines up, and says so
    with open(tmp_path / "texts" / "000003.txt", "a") as f:
        f.write("A person bows.#x/X#0.0#0.0\n")
    with pytest.raises(TrustmotionError, match="does not match texts/000003.txt"):
        load_split(tmp_path, "test", texts=PERTURBED_TEXTS)


def test_perturbing_a_corpus_with_bad_parts(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    import numpy as np

    from trustmotion.data.humanml3d import read_captions
    from trustmotion.data.perturbed import PERTURBED_TEXTS

    (tmp_path / "texts").mkdir()
    (tmp_path / "new_joint_vecs").mkdir()
    np.save(tmp_path / "new_joint_vecs" / "000001.npy", np.zeros((60, 263), np.float32))
    long = "a person walks " * 80
    lines = ["", long, "A man walks forward."]
    (tmp_path / "texts" / "000001.txt").write_text("".join(f"{c}#x/X#0.0#0.0\n" for c in lines))
    (tmp_path / "train.txt").write_text("000001\n")
    assert main(["data", "perturb", "--data", str(tmp_path), "--splits", "train"]) == 0
    assert "2 copied unchanged (empty or too long)" in capsys.readouterr().out
    made = read_captions(tmp_path / PERTURBED_TEXTS / "000001.txt")
    assert [m.text for m in made[:2]] == ["", long.strip()] and made[2].text != "A man walks forward."
    # a caption file that is not UTF-8, or a copy that is a link: one line each, nothing lost
    (tmp_path / "texts" / "000001.txt").write_bytes(b"A man walks\xff forward.#x/X#0.0#0.0\n")
    assert main(["data", "perturb", "--data", str(tmp_path), "--splits", "train", "--overwrite"]) == 2
    assert "000001.txt: not UTF-8 text (invalid byte at offset 11)" in capsys.readouterr().err
    assert len(read_captions(tmp_path / PERTURBED_TEXTS / "000001.txt")) == 3
    (tmp_path / PERTURBED_TEXTS).rename(tmp_path / "elsewhere")
    (tmp_path / PERTURBED_TEXTS).symlink_to(tmp_path / "elsewhere")
    assert main(["data", "perturb", "--data", str(tmp_path), "--splits", "train", "--overwrite"]) == 2
    assert "is not a folder of its own (a link or a file)" in capsys.readouterr().err
    assert (tmp_path / "elsewhere" / "000001.txt").is_file()


def test_fixed_phrases_objects_and_forms_are_respected() -> None:
    def variants(caption: str) -> set[str]:
        return {v.text for v in P.perturb(caption, n=8, seed=0, strength=1.0, keep_safety=False)}

    for caption, kept in (("a stick figure waves goodbye", "stick figure"), ("a person walks in a figure-eight",
                                                                              "figure-eight"),
                          ("a person does jumping jacks", "jumping jacks"), ("he puts on a jacket", "puts on"),
                          ("a man punches the punching bag", "punching bag"), ("he shows off", "shows off"),
                          ("walks all the way back the other way", "all the way back the other way"),
                          ("an older man walks at a slower pace", "older"), ("he walks faster", "faster"),
                          ("he is gonna jump", "gonna"), ("a person strikes a pose", "strikes a pose")):
        assert all(kept in v for v in variants(caption)), (caption, variants(caption))
    # a synonym that takes no object replaces a verb only where it has none
    assert not any("pivot" in v for v in variants("a person turns the head to the left"))
    assert any("pivot" in v for v in variants("a person turns to the left"))
    assert not any(w in v for v in variants("a person moves both arms up") for w in ("travel", "proceed"))
    assert variants("A MAN WALKS FORWARD") <= {"A GUY WALKS FORWARD", "A GENTLEMAN WALKS FORWARD", "A MAN WALKS AHEAD",
                                               "A GUY WALKS AHEAD", "A GENTLEMAN WALKS AHEAD", "A MAN WALKS FORWARDS",
                                               "A GUY WALKS FORWARDS", "A GENTLEMAN WALKS FORWARDS"}
    assert P.indefinite_article("individual") == "an" and P.indefinite_article("one-legged hop") == "a"


def test_the_committed_statistics_are_the_store_s_report() -> None:
    import sys

    from trustmotion.paths import REPO_ROOT

    sys.path.insert(0, str(REPO_ROOT))
    from benchmarks.perturb import report

    store = json.loads((REPO_ROOT / "benchmarks" / "results" / "perturb.json").read_text())
    assert (REPO_ROOT / "benchmarks" / "perturb.md").read_text() == report(store) + "\n"
    at_25 = {name: next(r for r in rows if r["strength"] == 0.25) for name, rows in store["sets"].items()}
    assert all(r["same_level"] == 1.0 and 0.1 < r["words_replaced"] < 0.3 for r in at_25.values())
