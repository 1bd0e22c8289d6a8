"""The real-wording benchmark (issue 26 §2): the mining rule, the hand check's coverage, the split, the scoring."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from benchmarks import wording
from trustmotion.data.caption_rule import normalise, propose
from trustmotion.eval import DEFAULT_CONTENT_JUDGE
from trustmotion.eval.content import load_content_judge


@pytest.mark.parametrize(
    ("text", "expected"),
    [  # written for this test (no KIT-ML caption is quoted here)
        ("Someone waves hello with her left hand.", ("in", ("wave-left-hand",))),
        ("a man waves with both of his two hand", ("in", ("wave-both-hands",))),
        ("A woman is waving.", ("in", wording.propose("a woman waves")[1])),
        ("Someone is walking backward 3 steps starting with the left leg.", ("in", ("walk-back",))),
        # the foot's side is not the turn's
        ("A man walks ahead starting with the left foot and then turns right", ("in", ("walk-turn-right",))),
        ("The subject walks a quarter circle in a clockwise way.", ("in", ("walk-turn-right",))),
        ("A woman walks counter-clockwise around a table.", ("in", ("walk-turn-left",))),
        ("The person turns to the left.", ("in", ("turn-left", "walk-turn-left"))),
        ("A man sprints ahead.", ("in", ("dash", "run"))),
        ("A man raises his left hand and waves hello.", ("in", ("wave-left-hand",))),
        ("A woman lifts something heavy above her head.", ("out", ("pick up",))),
        ("a person jumps over a puddle", ("out", ("jump",))),
        ("a woman walks and then jumps", ("mixed", ())),
        ("A man moves the left hand in a circle counter clockwise.", ("mixed", ())),
        ("A man is fishing by the lake.", ("none", ())),
    ],
)
def test_rule_proposals(text: str, expected: tuple[str, tuple[str, ...]]) -> None:
    assert propose(text) == expected


def test_unnamed_hand_accepts_every_wave() -> None:
    kind, contents = propose("a woman waves")
    assert kind == "in" and set(contents) == {"wave-left-hand", "wave-right-hand", "wave-both-hands", "bye",
                                              "byebye"}


@pytest.fixture(scope="module")
def built(kit: Path) -> dict[str, str]:
    return wording.build(kit, set(load_content_judge(DEFAULT_CONTENT_JUDGE).labels))


def test_committed_files_are_a_fresh_build(built: dict[str, str]) -> None:
    for name, text in built.items():
        assert (wording.HERE / name).read_text() == text, f"{name} is stale: run python benchmarks/wording.py build"


def test_no_kit_caption_text_is_copied_into_the_project(kit: Path) -> None:
    # The shared data stays outside. Generic sentences ("a person waves with both hands") are KIT-ML captions too,
    # so the check is strict where it matters: no committed file quotes the text of a wording *test* prompt, and
    # the generated benchmark files quote no KIT-ML caption at all.
    texts = wording.kit_texts(kit)
    prompts = wording.read_tsv(wording.HERE / "prompts.tsv") + wording.read_tsv(wording.HERE / "out_of_corpus.tsv")
    held_out = {normalise(texts[p["id"][4:]]) for p in prompts if p["split"] == "test" and p["source"] == "kit-ml"}
    every = {normalise(t) for t in texts.values() if len(t.split()) >= 3}
    root = wording.HERE.parent.parent
    files = [*root.glob("tests/*.py"), *root.glob("src/trustmotion/**/*.py"), *root.glob("docs/*.md"),
             *root.glob("benchmarks/*.md"), *root.glob("benchmarks/*.py"), *root.glob("benchmarks/wording/*"),
             root / "README.md"]
    generated = {wording.HERE / n for n in ("candidates.tsv", "prompts.tsv", "out_of_corpus.tsv", "kit_review.tsv")}
    quoted = re.compile(r"\"([^\"\n]{8,300})\"|'([^'\n]{8,300})'|\t([^\t\n]{8,300})(?=\t|\n)")
    found = []
    for f in files:
        for m in quoted.finditer(f.read_text(encoding="utf-8")):
            piece = normalise(next(g for g in m.groups() if g))
            if piece in held_out or (f in generated and piece in every):
                found.append(f"{f.relative_to(root)}: {piece}")
    assert held_out and not found, found


def test_every_candidate_was_hand_checked(kit: Path) -> None:
    review = {r["seg_id"] for r in wording.read_tsv(wording.HERE / "kit_review.tsv")}
    cand = wording.candidates(kit)
    assert cand and all(c["seg_id"] in review for c in cand)


def test_split_and_size(kit: Path) -> None:
    prompts, _ = wording.load_prompts(kit)
    assert len(prompts) >= 400 and all(p["prompt"] for p in prompts)
    test_ids = set((kit / "splits" / "test.txt").read_text().split())
    dev_texts = {normalise(p["prompt"]) for p in prompts if p["split"] == "dev"}
    for p in prompts:
        if p["source"] == "kit-ml":  # KIT-ML test motions feed the test split, the rest dev
            assert (p["id"][4:].split("_")[0] in test_ids) == (p["split"] == "test"), p["id"]
        if p["split"] == "test":
            assert normalise(p["prompt"]) not in dev_texts, p["prompt"]
    assert len({p["id"] for p in prompts}) == len(prompts)


def test_scoring_counts_any_accepted_content() -> None:
    judged = [["walk", "run", "bow"], ["bow", "walk", "run"], ["kick", "punch", "run"]]
    labels = ["walk", "dash|run", "bow"]
    assert wording._hits(labels, judged, 1) == [True, False, False]
    assert wording._hits(labels, judged, 3) == [True, True, False]
    store = {"prompts": [{"split": "test", "contents": lab} for lab in labels],
             "per_seed": [{"prompts": judged}, {"prompts": [["walk"], ["run"], ["bow"]]}]}
    mean, half, n = wording.accuracy(store, "prompts", "test", 1)
    assert n == 3 and mean == pytest.approx(2 / 3) and half > 0  # seeds 1/3 and 3/3


def test_coverage_table_groups_prompts_by_their_best_covered_content() -> None:
    labels = ["walk", "kick|walk", "kick", "dash"]  # "kick|walk" is as covered as walking
    store = {"model": "dip", "guidance": 7.5, "steps": 20,
             "prompts": [{"split": "dev", "contents": lab} for lab in labels],
             "per_seed": [{"prompts": [["walk"], ["kick"], ["bow"], ["dash"]]},
                          {"prompts": [["bow"], ["walk"], ["bow"], ["dash"]]}]}
    table = wording.coverage_table([store], {"walk": 400, "dash": 28, "kick": 2})
    rows = {line.split("|")[5].strip(): line.split("|")[6:8] for line in table.splitlines()[2:]}
    assert set(rows) == {"100 or more", "under 30"}  # nothing asks for a content with 30 to 99
    assert [c.strip() for c in rows["100 or more"]] == ["2", "75.0 ± 317.7%"]  # seeds 2/2 and 1/2
    assert [c.strip() for c in rows["under 30"]] == ["2", "50.0 ± 0.0%"]  # dash (28 samples) hit, kick missed


def test_nearest_caption_puts_a_prompt_in_the_corpus_words(tmp_path: Path) -> None:
    import json

    import numpy as np

    (tmp_path / "texts").mkdir()
    (tmp_path / "new_joint_vecs").mkdir()
    clips = {"000001": ("walk", ["A person walks forward.", "Someone walks ahead."]),
             "000002": ("wave-right-hand", ["A person waves the right hand."]),
             "000003": ("bow", ["A person bows."])}
    for i, (_, caps) in clips.items():
        np.save(tmp_path / "new_joint_vecs" / f"{i}.npy", np.zeros((60, 263), np.float32))
        (tmp_path / "texts" / f"{i}.txt").write_text("".join(f"{c}#x/X#0.0#0.0\n" for c in caps))
    (tmp_path / "train.txt").write_text("".join(f"{i}\n" for i in clips))
    (tmp_path / "labels.json").write_text(json.dumps({i: {"content": c} for i, (c, _) in clips.items()}))
    bank = tmp_path / "bank.tsv"  # the bank votes; only the corpus' own captions come out
    bank.write_text("# content<TAB>caption\nwave-right-hand\tsomeone greets a friend with the right hand\n"
                    "wave-right-hand\ta man says hello with his right hand\nbow\tsomeone bends forward politely\n")
    substitute = wording.nearest_caption(tmp_path, bank, k=2)
    out = substitute(["a man strolls along the street", "a guy says hello to a friend with his right hand"])
    assert out[0] in clips["000001"][1] and out[1] == "A person waves the right hand."
