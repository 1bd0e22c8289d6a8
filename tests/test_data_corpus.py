"""Corpus building: windowing, splits, captions, the HumanML3D layout, and a real Bandai mini-build."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from trustmotion.data.captions import compose_captions, load_phrase_bank, pos_tokens, swap_left_right
from trustmotion.data.corpus import assign_splits, mirror_content, windows
from trustmotion.data.humanml3d import (
    Caption,
    load_split,
    parse_caption_line,
    write_captions,
    write_ids,
)
from trustmotion.errors import TrustmotionError


def test_windows_cover_2_to_10_seconds_without_overlap():
    assert windows(40) == []  # 39 feature frames: under 2 s
    assert windows(41) == [(0, 41)]
    assert windows(197) == [(0, 197)]  # 196 feature frames: the HumanML3D maximum
    for n in (198, 300, 393, 394, 1268):
        spans = windows(n)
        assert len(spans) >= 2
        for a, b in spans:
            assert 41 <= b - a and b - a - 1 <= 196
        assert all(spans[i][1] == spans[i + 1][0] for i in range(len(spans) - 1))
        assert spans[-1][1] <= n


def test_splits_are_stratified_seeded_and_cover_small_groups():
    clips = [(f"c{i}", "walk", "happy") for i in range(30)] + [(f"k{i}", "kick", "normal") for i in range(3)]
    a = assign_splits(clips, seed=0)
    assert a == assign_splits(list(reversed(clips)), seed=0)  # stable under input order
    walk = [a[f"c{i}"] for i in range(30)]
    assert walk.count("test") == 3 and walk.count("val") == 3 and walk.count("train") == 24
    assert sorted(a[f"k{i}"] for i in range(3)) == ["test", "train", "val"]
    assert assign_splits(clips, seed=1) != a
    assert set(assign_splits([("x", "bow", "sad")]).values()) == {"train"}


def test_left_right_swap_keeps_case_and_words():
    assert swap_left_right("Left hand up, then the right foot") == "Right hand up, then the left foot"
    assert swap_left_right("he turns clockwise") == "he turns counterclockwise"
    assert swap_left_right("a bright light") == "a bright light"  # whole words only
    assert mirror_content("wave-left-hand") == "wave-right-hand"
    assert mirror_content("walk-turn-right") == "walk-turn-left"
    assert mirror_content("walk") == "walk"


def test_every_content_and_style_composes_distinct_captions():
    bank = load_phrase_bank()
    for content in bank["contents"]:
        for style in bank["styles"]:
            caps = compose_captions(content, style, seed=7)
            assert len(caps) >= 5, (content, style, caps)
            assert len({c.lower() for c in caps}) == len(caps)
            assert all(c.endswith(".") and "  " not in c and "{" not in c for c in caps)
    assert compose_captions("walk", "tired", seed=3) == compose_captions("walk", "tired", seed=3)
    with pytest.raises(TrustmotionError, match="content 'fly'"):
        compose_captions("fly", "normal", seed=0)


def test_pos_tokens_follow_humanml3d_rule():
    (toks,) = pos_tokens(["A man kicks with his left leg."])
    assert toks == ["a/DET", "man/NOUN", "kick/VERB", "with/ADP", "his/PRON", "left/ADJ", "leg/NOUN"] or (
        "kick/VERB" in toks and "leg/NOUN" in toks and any(t.startswith("left/") for t in toks)
    )
    assert all("/" in t and t.split("/")[0].isalpha() for t in toks)


def test_caption_line_round_trip_and_errors():
    cap = parse_caption_line("a man walks.#a/DET man/NOUN walk/VERB#0.0#0.0")
    assert cap.text == "a man walks." and cap.tokens == ["a/DET", "man/NOUN", "walk/VERB"] and cap.whole_clip
    assert parse_caption_line(cap.to_line()) == cap
    with pytest.raises(TrustmotionError, match="f.txt:3"):
        parse_caption_line("a#b#c", "f.txt", 3)
    with pytest.raises(TrustmotionError, match="not numbers"):
        parse_caption_line("a#b#x#1.0", "f.txt", 1)


def test_humanml3d_layout_subranges_become_samples(tmp_path: Path):
    (tmp_path / "new_joint_vecs").mkdir()
    (tmp_path / "texts").mkdir()
    rng = np.random.default_rng(0)
    np.save(tmp_path / "new_joint_vecs" / "000001.npy", rng.normal(size=(150, 263)).astype(np.float32))
    np.save(tmp_path / "new_joint_vecs" / "000002.npy", rng.normal(size=(30, 263)).astype(np.float32))
    write_captions(
        tmp_path / "texts" / "000001.txt",
        [Caption("a person walks", ["a/DET"]), Caption("then waves", ["then/ADV"], start=3.0, end=6.5)],
    )
    write_captions(tmp_path / "texts" / "000002.txt", [Caption("too short")])
    write_ids(tmp_path / "train.txt", ["000001", "000002", "missing"])
    samples = {s.id: s for s in load_split(tmp_path, "train")}
    assert set(samples) == {"000001", "000001@1"}  # short clip dropped, missing id skipped
    assert samples["000001@1"].length == 70 and samples["000001@1"].captions == ["then waves"]
    assert samples["000001"].captions == ["a person walks"] and samples["000001"].length == 150
    with pytest.raises(TrustmotionError, match="split file not found"):
        load_split(tmp_path, "test")


@pytest.fixture(scope="module")
def mini_corpus(data_root: Path, tmp_path_factory) -> Path:
    """A real build from a handful of Bandai clips (kick, punches, waves, a tired walk)."""
    from trustmotion.data.bandai import read_bandai_clips
    from trustmotion.data.corpus import build_corpus

    tar = data_root / "bandai-namco" / "bandai-namco-motiondataset.tar.xz"
    keep = {
        "dataset-1_kick_normal_001", "dataset-1_punch_normal_001", "dataset-1_punch_normal_002",
        "dataset-2_wave-left-hand_normal_001", "dataset-2_walk_exhausted_001", "dataset-1_walk_tired_001",
    }  # fmt: skip
    clips = list(read_bandai_clips(tar, progress=False, select=lambda stem: stem in keep))
    assert {c.key.split("/")[1] for c in clips} == keep
    out = tmp_path_factory.mktemp("corpus")
    build_corpus(clips, out, progress=False)
    return out


def test_mini_build_writes_the_humanml3d_layout(mini_corpus: Path):
    labels = json.loads((mini_corpus / "labels.json").read_text())
    ids = sorted(p.stem for p in (mini_corpus / "new_joint_vecs").glob("*.npy"))
    assert ids == sorted(labels)
    for sid in ids:
        feats = np.load(mini_corpus / "new_joint_vecs" / f"{sid}.npy")
        joints = np.load(mini_corpus / "new_joints" / f"{sid}.npy")
        assert feats.shape[1] == 263 and 40 <= feats.shape[0] <= 196 and np.isfinite(feats).all()
        assert joints.shape == (feats.shape[0], 22, 3)
        lines = (mini_corpus / "texts" / f"{sid}.txt").read_text().splitlines()
        assert len(lines) >= 5 and all(ln.count("#") == 3 and ln.endswith("#0.0#0.0") for ln in lines)
    # the kick (358 frames at 30 fps = 239 at 20 fps) gives two windows, each with a mirror
    kick = [k for k, v in labels.items() if v["content"] == "kick"]
    assert len(kick) == 4 and all(labels[k]["unsafe"] for k in kick)
    assert not any(v["unsafe"] for v in labels.values() if v["content"] not in ("kick", "punch", "slash"))
    # mirrors: M prefix, swapped content and captions
    wave = [k for k, v in labels.items() if v["file"].startswith("dataset-2_wave-left-hand")]
    orig = next(k for k in wave if not k.startswith("M"))
    mirror = "M" + orig
    assert labels[mirror]["content"] == "wave-right-hand" and labels[mirror]["mirrored"]
    o_text = (mini_corpus / "texts" / f"{orig}.txt").read_text()
    m_text = (mini_corpus / "texts" / f"{mirror}.txt").read_text()
    assert "left" in o_text and "right" not in o_text and m_text == swap_left_right(o_text)
    # a clip and its mirror stay in one split
    for k, v in labels.items():
        twin = k[1:] if k.startswith("M") else "M" + k
        assert labels[twin]["split"] == v["split"]
    split_ids = {s: (mini_corpus / f"{s}.txt").read_text().split() for s in ("train", "val", "test")}
    assert sorted(sum(split_ids.values(), [])) == ids


def test_mini_build_statistics_are_group_averaged(mini_corpus: Path):
    mean, std = np.load(mini_corpus / "Mean.npy"), np.load(mini_corpus / "Std.npy")
    t2m_std = np.load(mini_corpus / "t2m_std.npy")
    assert mean.shape == std.shape == (263,) and (std > 0).all()
    for sl in (slice(1, 3), slice(4, 67), slice(67, 193), slice(193, 259), slice(259, 263)):
        assert np.allclose(std[sl], std[sl][0])
    np.testing.assert_allclose(t2m_std[0:4], std[0:4] / 5, rtol=1e-6)
    np.testing.assert_allclose(t2m_std[4:259], std[4:259], rtol=1e-6)


def test_mini_build_features_decode_to_a_standing_person(mini_corpus: Path):
    from trustmotion.motion.features import features_to_joints

    labels = json.loads((mini_corpus / "labels.json").read_text())
    sid = next(k for k, v in labels.items() if v["content"] == "walk" and not v["mirrored"])
    joints = features_to_joints(np.load(mini_corpus / "new_joint_vecs" / f"{sid}.npy"))
    height = joints[:, 15, 1] - joints[:, :, 1].min(axis=1)  # head above the lowest joint
    assert 1.3 < np.median(height) < 1.9
    assert joints[0, 0, [0, 2]] == pytest.approx([0, 0], abs=1e-5)  # root starts at the origin
    travel = np.linalg.norm(joints[-1, 0, [0, 2]] - joints[0, 0, [0, 2]])
    assert travel > 1.0  # a walk goes somewhere
    assert joints[-1, 0, 2] > 0.5  # ... forward, along +Z


def test_stats_and_cli(mini_corpus: Path, capsys):
    from trustmotion.cli import main

    assert main(["data", "stats", str(mini_corpus), "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["samples"] == len(json.loads((mini_corpus / "labels.json").read_text()))
    assert stats["unsafe_samples"] > 0 and stats["per_content"]["kick"] == 4
    assert 0 < stats["hours"] < 0.2 and stats["unique_captions"] <= stats["captions"]
    assert main(["data", "stats", str(mini_corpus / "nope")]) == 2
    assert "corpus folder not found" in capsys.readouterr().err
