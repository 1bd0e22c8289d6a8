"""The bundled step-aware reward model: small, documented, and it recognises what the bundled DiP generates,
clean and noised (what ReAlign's guidance relies on)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from trustmotion.diffusion.schedule import cosine_schedule, q_sample
from trustmotion.generation.pipeline import load_generator
from trustmotion.methods.realign import ReAlign, ReAlignConfig, default_reward_path
from trustmotion.reward.model import load_reward_model

PROMPTS = ["a person walks forward", "a person waves the right hand", "a person bows", "a person runs forward"]


def test_bundle_is_small_step_aware_and_has_its_recipe():
    path = default_reward_path()
    assert path.stat().st_size < 20 * 2**20
    model, config = load_reward_model(path)
    assert model.cfg.step_aware and model.mean is not None and model.mean.shape == (263,)
    assert config["train"]["noise_prob"] == 0.5 and config["losses"]["filter_threshold"] == 0.9
    assert (path.parent / "README.md").read_text().count("reward_default.safetensors") >= 1


@pytest.fixture(scope="module")
def generated():
    torch.set_num_threads(2)
    batch = load_generator("dip").generate(PROMPTS, [120] * len(PROMPTS), seed=0)
    return np.stack(batch.features)


@pytest.mark.parametrize("t", [0, 200, 500])
def test_each_generated_motion_scores_highest_with_its_own_prompt(generated, t):
    model, _ = load_reward_model(default_reward_path())
    x = (torch.from_numpy(generated) - model.mean) / model.std
    if t:
        noise = torch.randn(x.shape, generator=torch.Generator().manual_seed(0))
        x = q_sample(cosine_schedule(1000), x, torch.full((len(PROMPTS),), t), noise)
    with torch.no_grad():
        sim = F.normalize(model.text_embed(PROMPTS), dim=-1) @ F.normalize(model.motion_embed(x, None, t), dim=-1).T
    assert sim.argmax(dim=1).tolist() == list(range(len(PROMPTS)))
    scores = model.score(x, None, t, PROMPTS).detach()
    assert ((0 <= scores) & (scores <= 1)).all() and scores.min() > 0.8  # cos/2 + 0.5 of matched pairs


def test_realign_loads_the_bundled_reward_by_default():
    ra = ReAlign.from_files(None, None, ReAlignConfig(text_weight=1.0, motion_weight=0.0))
    assert ra.reward.cfg.step_aware and ra.index is None
