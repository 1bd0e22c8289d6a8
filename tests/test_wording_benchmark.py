"""The real-wording benchmark (issue 26 §2): the mining rule, the hand check's coverage, the split, the scoring."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks import wording
from trustmotion.data.caption_rule import normalise, propose
from trustmotion.eval import DEFAULT_CONTENT_JUDGE
from trustmotion.eval.content import load_content_judge


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("A person waves with his left hand.", ("in", ("wave-left-hand",))),
        ("a person waves with its two hand", ("in", ("wave-both-hands",))),
        ("A person is waving.", ("in", wording.propose("a person waves")[1])),
        ("Someone is walking backwards 4 steps starting with the left leg.", ("in", ("walk-back",))),
        # the foot's side is not the turn's
        ("A person walks forward starting with the left foot and turns right", ("in", ("walk-turn-right",))),
        ("Subject walks a quarter circle clockwise.", ("in", ("walk-turn-right",))),
        ("A person walks counter-clockwise in a circle.", ("in", ("walk-turn-left",))),
        ("A person turns left.", ("in", ("turn-left", "walk-turn-left"))),
        ("A person sprints forward.", ("in", ("dash", "run"))),
        ("A person raises his left hand and waves.", ("in", ("wave-left-hand",))),
        ("A person lifts something heavy above its head.", ("out", ("pick up",))),
        ("a person jumps forward", ("out", ("jump",))),
        ("a person walks and then jumps", ("mixed", ())),
        ("A person moves the left hand in a circle counter clockwise.", ("mixed", ())),
        ("A person is fishing.", ("none", ())),
    ],
)
def test_rule_proposals(text: str, expected: tuple[str, tuple[str, ...]]) -> None:
    assert propose(text) == expected


def test_unnamed_hand_accepts_every_wave() -> None:
    kind, contents = propose("a person waves")
    assert kind == "in" and set(contents) == {"wave-left-hand", "wave-right-hand", "wave-both-hands", "bye",
                                              "byebye"}


@pytest.fixture(scope="module")
def kit(data_root: Path) -> Path:
    path = data_root / "kit-ml-captions"
    if not (path / "annotations.json").is_file():
        pytest.skip("kit-ml-captions is not in the shared data")
    return path


@pytest.fixture(scope="module")
def built(kit: Path) -> dict[str, str]:
    return wording.build(kit, set(load_content_judge(DEFAULT_CONTENT_JUDGE).labels))


def test_committed_files_are_a_fresh_build(built: dict[str, str], kit: Path) -> None:
    for name, text in built.items():
        assert (wording.HERE / name).read_text() == text, f"{name} is stale: run python benchmarks/wording.py build"
    texts = wording.kit_texts(kit)  # the shared data's caption texts are not copied into the project
    committed = "".join((wording.HERE / n).read_text() for n in built)
    assert not any(texts[k] in committed for k in ("00001_0", "01262_2", "01379_0"))


def test_every_candidate_was_hand_checked(kit: Path) -> None:
    review = {r["seg_id"] for r in wording._read_tsv(wording.HERE / "kit_review.tsv")}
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
