"""The bundled content judge: small, documented, and knows the corpus' contents, left and right apart."""

from __future__ import annotations

import json

import numpy as np

from trustmotion.eval import DEFAULT_CONTENT_JUDGE
from trustmotion.eval.content import load_content_judge


def test_bundled_content_judge_is_small_and_documented():
    assert DEFAULT_CONTENT_JUDGE.stat().st_size <= 5 * 2**20
    side = json.loads(DEFAULT_CONTENT_JUDGE.with_suffix(".json").read_text())
    assert side["command"].startswith("trustmotion evaluator train-content")
    assert side["result"]["best"]["val_top1"] > 0.9 and side["result"]["seconds"] > 0
    judge = load_content_judge(DEFAULT_CONTENT_JUDGE)
    for content in ("walk", "run", "bow", "wave-left-hand", "wave-right-hand", "raise-up-both-hands", "kick"):
        assert content in judge.labels
    assert np.all(judge.std.numpy() > 0)
    probs = judge.probabilities([np.zeros((120, 263), np.float32)])
    assert probs.shape == (1, len(judge.labels)) and abs(float(probs.sum()) - 1.0) < 1e-5
