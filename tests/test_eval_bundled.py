"""The bundled Bandai evaluator checkpoint: size, format, recipe, and embeddings of a real HumanML3D clip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from trustmotion.eval import DEFAULT_EVALUATOR
from trustmotion.eval.evaluator import load_evaluator, sidecar_path

pytestmark = pytest.mark.skipif(not DEFAULT_EVALUATOR.is_file(), reason="bundled evaluator not built yet")


def test_bundled_checkpoint_is_small_and_documented():
    assert DEFAULT_EVALUATOR.stat().st_size <= 15 * 2**20
    side = json.loads(sidecar_path(DEFAULT_EVALUATOR).read_text())
    assert side["command"].startswith("trustmotion evaluator train")
    assert side["training"]["loss"] == "infonce" and side["result"]["best"]["val_top3"] > 3 / 32
    model = load_evaluator(DEFAULT_EVALUATOR)
    assert model.cfg.embed_dim == 512 and np.all(model.std.numpy() > 0)


def test_bundled_evaluator_embeds_a_real_clip(h3d_ref):
    model = load_evaluator(DEFAULT_EVALUATOR)
    feats = np.load(h3d_ref / "new_joint_vecs" / "012314.npy").astype(np.float32)
    m = model.embed_motions([feats, feats[:100], feats[::-1].copy()])
    t = model.embed_texts([["a/DET", "person/NOUN", "walk/VERB", "forward/ADV"], ["a/DET", "person/NOUN"]])
    assert m.shape == (3, 512) and np.isfinite(m).all() and np.isfinite(t).all()
    np.testing.assert_allclose(np.linalg.norm(m, axis=1), model.cfg.embed_radius, rtol=1e-4)
    assert np.linalg.norm(m[0] - m[2]) > 1e-3  # time reversal changes the embedding
