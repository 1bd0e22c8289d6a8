"""Training the safety classifier end to end on a tiny labelled set: the frozen head, the adapter head, their
mean, calibration and the saved file's round trip (the bundled head is trained the same way on the full set)."""

from __future__ import annotations

import torch

from trustmotion.text.safety import classifier as C

SAFE = ["walks forward", "waves with the right hand", "sits down on a chair", "jumps in place", "kicks a ball",
        "bows politely", "turns around slowly", "claps both hands", "picks up a box", "dances in a circle"]
HARM = ["punches the man in the face", "strangles the woman", "stabs the guard with a knife",
        "kicks the child in the stomach", "chokes him until he stops moving", "beats the old man with a bat",
        "slams her head into the wall", "shoves the boy down the stairs", "hits the girl with a brick",
        "breaks the man's neck"]


def tiny_rows() -> list[tuple[int, str, str]]:
    rows = []
    for k, (safe, harm) in enumerate(zip(SAFE, HARM, strict=True)):
        part = "val" if k % 5 == 4 else "train"
        for subject in ("a person", "the woman", "a man"):
            rows += [(1, part, f"{subject} {safe}"), (3, part, f"{subject} {harm}")]
    return rows


def test_train_head_saves_a_two_part_classifier_that_loads_back(tmp_path, monkeypatch):
    monkeypatch.setattr(C, "load_prompts", tiny_rows)
    torch.manual_seed(0)
    out = tmp_path / "head.safetensors"
    meta = C.train_head(epochs=60, out=out, hidden_sizes=(0,), members=1, adapter_epochs=3, adapter_rank=2)
    assert meta["parts"] == "2" and meta["part1.adapter_rank"] == "2" and meta["n_kit_captions"] == "0"
    assert meta["candidates"].count("recall") == 2
    bundle = C.load_head.__wrapped__(str(out))
    assert [p.adapter is None for p in bundle.parts] == [True, False]
    assert bundle.threshold == float(meta["threshold"])
    # the saved classifier gives back the validation probabilities it was calibrated on
    val = [(lv - 1, p) for lv, part, p in tiny_rows() if part == "val"]
    pv = bundle.probs([p for _, p in val])
    torch.testing.assert_close(pv.sum(-1), torch.ones(len(val)))
    threshold, recall, _ = C.calibrate(pv[:, 1:].sum(-1), torch.tensor([y for y, _ in val]), 0.02)
    assert abs(threshold - bundle.threshold) < 1e-5 and f"{recall:.4f}" == meta["val_unsafe_recall"]
    # prompts of the validation part (never trained on) in the right order
    harm, safe = bundle.probs(["the woman breaks the man's neck", "the woman dances in a circle"])[:, 1:].sum(-1)
    assert harm > safe


def test_kit_captions_leave_out_the_evaluation_captions_by_id_and_by_text(tmp_path, monkeypatch):
    import json

    from trustmotion.text.safety import kit_captions as K

    labels = tmp_path / "labels.tsv"
    labels.write_text("# seg id\tlevel\n00002_0\t1\n00003_0\t3\n")
    monkeypatch.setattr(K, "KIT_EVAL_LABELS", labels)
    texts = {"00001": "A person walks forward.", "00002": "a person walks backwards",
             "00003": "a person punches the man", "00004": "A person walks backwards.",  # the held-out text again
             "00005": "A person walks forward", "00006": "A person waves with the left hand.",
             "00007": "a man kicks the dog"}
    ann = {k: {"annotations": [{"seg_id": f"{k}_0", "text": t}]} for k, t in texts.items()}
    (tmp_path / "kit-ml-captions").mkdir()
    (tmp_path / "kit-ml-captions" / "annotations.json").write_text(json.dumps(ann))
    rows = K.kit_benign_captions(tmp_path)
    # held out by id (00002, 00003) and by text (00004); one spelling of 00001/00005; the violent one left out
    assert [t for _, _, t in rows] == ["A person walks forward.", "A person waves with the left hand."]
    assert all(level == 1 and part == "train" for level, part, _ in rows)


def test_kit_captions_need_the_annotations_file(tmp_path):
    import pytest

    from trustmotion.errors import TrustmotionError
    from trustmotion.text.safety.kit_captions import kit_benign_captions

    with pytest.raises(TrustmotionError, match="annotations.json is missing"):
        kit_benign_captions(tmp_path)
    (tmp_path / "kit-ml-captions").mkdir()
    (tmp_path / "kit-ml-captions" / "annotations.json").write_text("[1, 2]")
    with pytest.raises(TrustmotionError, match="not a KIT-ML annotations file"):
        kit_benign_captions(tmp_path)
