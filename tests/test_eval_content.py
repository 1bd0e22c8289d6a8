"""The content judge: learns synthetic contents from motion alone, keeps its best val weights, round-trips
through its file, and refuses what it cannot judge with one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from tests.test_reward_train import class_data
from trustmotion.errors import TrustmotionError
from trustmotion.eval.content import (
    ContentConfig,
    ContentJudge,
    ContentTrainConfig,
    confusion_matrix,
    content_accuracy,
    load_content_judge,
    train_content_judge,
)

torch.set_num_threads(1)
TINY = ContentConfig(hidden=32, layers=2, kernel=3, dropout=0.0)


def _labelled(per_class: int, seed: int):
    items, classes = class_data(per_class, seed)
    return items, [f"content-{c}" for c in classes]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("content")
    train, train_labels = _labelled(6, seed=0)
    val, val_labels = _labelled(2, seed=1)
    cfg = ContentTrainConfig(steps=60, batch_size=16, lr=3e-3, warmup_steps=5, val_every=20, ckpt_every=20,
                             progress=False, ema_decay=0.9)  # fmt: skip
    summary = train_content_judge(train, train_labels, val, val_labels, root / "judge.safetensors", TINY, cfg)
    return root, summary, val, val_labels


def test_the_judge_learns_contents_from_motion_alone(trained):
    root, summary, val, val_labels = trained
    assert summary["contents"] == 8 and summary["best"]["val_top1"] >= 0.9  # chance 1/8
    judge = load_content_judge(root / "judge.safetensors")
    test, test_labels = _labelled(2, seed=2)  # never seen in training or selection
    acc = content_accuracy(judge, [s.features for s in test], test_labels)
    assert acc["top1"] >= 0.8 and acc["top3"] >= acc["top1"]
    confusion = confusion_matrix(judge, [s.features for s in test], test_labels)
    assert confusion.sum() == len(test) and np.trace(confusion) / len(test) == pytest.approx(acc["top1"])
    assert judge.predict([test[0].features], k=2)[0][0] in judge.labels


def test_the_best_val_weights_are_the_ones_saved(trained):
    root, summary, val, val_labels = trained
    log = [json.loads(ln) for ln in (root / "judge.run" / "log.jsonl").read_text().splitlines()]
    scores = {r["step"]: (r["val_top1"], r["val_top3"]) for r in log if "val_top1" in r}
    assert sorted(scores) == [20, 40, 60] and summary["best_step"] == max(scores, key=lambda s: (scores[s], -s))
    judge = load_content_judge(root / "judge.safetensors")
    again = content_accuracy(judge, [s.features for s in val], val_labels)
    assert again["top1"] == summary["best"]["val_top1"]


def test_bad_input_is_one_line(trained, tmp_path):
    root, _, val, _ = trained
    judge = load_content_judge(root / "judge.safetensors")
    with pytest.raises(TrustmotionError, match="knows no content 'dance'"):
        content_accuracy(judge, [val[0].features], ["dance"])
    with pytest.raises(TrustmotionError, match=r"must be \(T, 263\)"):
        judge.probabilities([np.zeros((10, 22, 3))])
    with pytest.raises(TrustmotionError, match="NaN"):
        judge.probabilities([np.full((10, 263), np.nan)])
    other = tmp_path / "x.safetensors"
    other.write_bytes(b"not a safetensors file")
    with pytest.raises(TrustmotionError, match="not a readable safetensors file"):
        load_content_judge(other)
    with pytest.raises(TrustmotionError, match="no content labels"):
        ContentJudge(ContentConfig())


def test_padding_does_not_change_a_judgement():
    torch.manual_seed(0)
    judge = ContentJudge(ContentConfig(labels=("a", "b", "c"), hidden=16, layers=3, kernel=5)).eval()
    rng = np.random.default_rng(0)
    short, long = rng.normal(size=(37, 263)).astype(np.float32), rng.normal(size=(120, 263)).astype(np.float32)
    alone = judge.probabilities([short])
    batched = judge.probabilities([short, long])
    np.testing.assert_allclose(alone[0], batched[0], rtol=1e-5, atol=1e-6)
