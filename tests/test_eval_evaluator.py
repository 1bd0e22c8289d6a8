"""The evaluator network: shapes, padding invariance, statistics, checkpoints, and learning on separable data."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from trustmotion.errors import TrustmotionError
from trustmotion.eval.evaluator import (
    Evaluator,
    EvaluatorConfig,
    evaluator_statistics,
    load_evaluator,
    parameter_count,
    save_evaluator,
)
from trustmotion.eval.synthetic import synthetic_samples
from trustmotion.eval.train_evaluator import TrainConfig, infonce_loss, margin_loss, train_evaluator
from trustmotion.metrics import r_precision

TINY = EvaluatorConfig(text_hidden=32, motion_conv=32, motion_hidden=32, embed_dim=32, dropout=0.0)


@pytest.fixture(autouse=True)
def _threads():
    torch.set_num_threads(2)


def test_default_size_fits_the_bundle_limit():
    model = Evaluator()
    assert parameter_count(model) * 4 < 15e6  # float32 weights under 15 MB
    assert model.cfg.embed_dim == 512


def test_motion_encoder_reads_259_dims_and_ignores_padding():
    torch.manual_seed(0)
    model = Evaluator(TINY).eval()
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(60, 263)).astype(np.float32), rng.normal(size=(120, 263)).astype(np.float32)
    alone = model.embed_motions([a])
    together = model.embed_motions([a, b])
    np.testing.assert_allclose(alone[0], together[0], atol=1e-5)  # padding to 120 frames changes nothing
    c = a.copy()
    c[:, 259:] += 5.0  # foot contacts are not read
    np.testing.assert_allclose(model.embed_motions([c])[0], alone[0], atol=1e-6)
    assert model.crop_length(199) == 196 and model.crop_length(61) == 60
    norms = np.linalg.norm(together, axis=1)
    np.testing.assert_allclose(norms, TINY.embed_radius, rtol=1e-5)  # on the sphere


def test_text_encoder_ignores_padding():
    torch.manual_seed(0)
    model = Evaluator(TINY).eval()
    short, longer = ["a/DET", "man/NOUN", "run/VERB"], ["a/DET"] + ["walk/VERB"] * 8
    np.testing.assert_allclose(model.embed_texts([short])[0], model.embed_texts([short, longer])[0], atol=1e-5)


def test_evaluator_statistics_groups_and_feat_bias():
    rng = np.random.default_rng(1)
    clips = [rng.normal(size=(50, 263)) * rng.uniform(0.5, 2, 263) for _ in range(4)]
    mean, std = evaluator_statistics(clips, feat_bias=5.0)
    _, plain = evaluator_statistics(clips, feat_bias=1.0)
    for a, b in ((4, 67), (67, 193), (193, 259)):
        assert np.ptp(std[a:b]) == 0.0
    np.testing.assert_allclose(std[0:4], plain[0:4] / 5, rtol=1e-6)
    np.testing.assert_allclose(std[259:], plain[259:] / 5, rtol=1e-6)
    np.testing.assert_allclose(std[4:259], plain[4:259])
    np.testing.assert_allclose(mean, np.concatenate(clips).mean(0), rtol=1e-5, atol=1e-6)
    flat = np.zeros((10, 263))
    assert np.all(evaluator_statistics([flat], 1.0)[1] == 1.0)  # no spread: std 1, never a division by 0


def test_checkpoint_round_trip(tmp_path):
    torch.manual_seed(0)
    rng = np.random.default_rng(2)
    model = Evaluator(TINY, rng.normal(size=263).astype(np.float32), rng.uniform(1, 2, 263).astype(np.float32))
    path = save_evaluator(model, tmp_path / "ev.safetensors", recipe={"note": "test"})
    again = load_evaluator(path)
    assert again.cfg == model.cfg
    motion = [rng.normal(size=(80, 263)).astype(np.float32)]
    np.testing.assert_array_equal(again.embed_motions(motion), model.embed_motions(motion))
    np.testing.assert_array_equal(again.std.numpy(), model.std.numpy())
    side = json.loads((tmp_path / "ev.json").read_text())
    assert side["config"]["text_hidden"] == 32 and side["note"] == "test"
    raw = path.read_bytes()  # safetensors: 8-byte header length, JSON header with our metadata
    header = json.loads(raw[8 : 8 + int.from_bytes(raw[:8], "little")])
    assert header["__metadata__"]["format"] == "trustmotion-evaluator-1" and "mean" in header
    (tmp_path / "bad.safetensors").write_bytes(b"not a checkpoint")
    with pytest.raises(TrustmotionError):
        load_evaluator(tmp_path / "bad.safetensors")


def test_losses_prefer_matched_pairs():
    t = torch.eye(4) * 5
    mask = 1 - torch.eye(4)
    good = infonce_loss(t, t.clone(), mask, 0.1)
    bad = infonce_loss(t, t[[1, 0, 3, 2]], mask, 0.1)
    assert sum(good) < sum(bad)
    pos, neg = margin_loss(t, t.clone(), mask, margin=10.0)
    assert pos.item() == 0.0
    # off-diagonal distances are 5*sqrt(2) < 10: each negative costs (10 - 7.07)^2
    assert neg.item() == pytest.approx((10 - 5 * 2**0.5) ** 2, rel=1e-5)


def test_tiny_evaluator_learns_separable_data(tmp_path):
    train, val = synthetic_samples(4, seed=0), synthetic_samples(1, seed=1)
    summary = train_evaluator(train, val, tmp_path / "tiny.safetensors", TINY,
                              TrainConfig(epochs=30, lr=3e-3, batch_size=16, seed=0, threads=1),
                              run_dir=tmp_path / "run", progress=False)  # fmt: skip
    assert summary["best"]["val_top3"] >= 0.9 and summary["best"]["val_top1"] >= 0.4  # chance 3/32, 1/32
    rows = [json.loads(x) for x in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == list(range(1, 31)) and rows[-1]["epoch_loss"] < rows[0]["epoch_loss"]
    model = load_evaluator(tmp_path / "tiny.safetensors")
    t = model.embed_texts([s.tokens[0] for s in val])
    m = model.embed_motions([s.features for s in val])
    order = np.random.default_rng(0).permutation(len(val))
    assert r_precision(t[order], m[order])[2] >= 0.9
