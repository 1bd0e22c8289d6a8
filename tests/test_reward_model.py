"""Reward model: shapes, masking, score range and gradient, step awareness, bundle round trip."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from trustmotion.errors import TrustmotionError
from trustmotion.reward.model import (
    RewardConfig,
    RewardModel,
    as_mask,
    group_frames,
    load_reward_model,
    save_reward_model,
)
from trustmotion.text.encoder import TextEncoding

torch.set_num_threads(1)


def tiny(step_aware: bool = True, p: int = 2, **kw) -> RewardModel:
    torch.manual_seed(0)
    cfg = RewardConfig(latent_dim=32, layers=2, decoder_layers=1, heads=4, ff_size=64, max_frames=60,
                       frames_per_token=p, step_aware=step_aware, **kw)
    return RewardModel(cfg, mean=torch.zeros(263).tolist(), std=torch.ones(263).tolist()).eval()


def fake_text(b: int, n: int = 7, seed: int = 1) -> TextEncoding:
    g = torch.Generator().manual_seed(seed)
    tokens = torch.randn(b, n, 384, generator=g)
    mask = torch.arange(n)[None, :] < torch.tensor([n - k % 3 for k in range(b)])[:, None]
    tokens = tokens * mask.unsqueeze(-1)
    return TextEncoding(F.normalize(tokens.sum(1), dim=-1), tokens, mask)


def test_shapes_and_decoder_masking():
    m = tiny()
    x = torch.randn(3, 41, 263)
    mask = as_mask([41, 30, 17], 41, x.device)
    assert m.motion_embed(x, [41, 30, 17], t=0).shape == (3, 32)
    assert m.text_embed(fake_text(3)).shape == (3, 32)
    dist = m.encode_motion(x, mask, torch.tensor([0, 10, 999]))
    assert dist.mu.shape == dist.logvar.shape == (3, 32)
    rec = m.decode(dist.mu, mask)
    assert rec.shape == (3, 41, 263)
    assert torch.all(rec[1, 30:] == 0) and torch.all(rec[2, 17:] == 0) and rec[0].abs().sum() > 0


@pytest.mark.parametrize("p", [1, 2, 3])
def test_padding_content_is_ignored(p):
    m = tiny(p=p)
    x = torch.randn(2, 25, 263)
    y = x.clone()
    y[0, 19:] = torch.randn(6, 263) * 50  # garbage in padding (19 is not a multiple of 2 or 3)
    lengths = [19, 25]
    a, b = m.motion_embed(x, lengths, 100), m.motion_embed(y, lengths, 100)
    torch.testing.assert_close(a, b, rtol=0, atol=1e-5)
    # the same sample alone, unpadded, embeds the same as inside a padded batch
    alone = m.motion_embed(x[:1, :19], None, 100)
    torch.testing.assert_close(alone, a[:1], rtol=0, atol=1e-4)


def test_group_frames_concatenates_consecutive_frames():
    x = torch.arange(2 * 5 * 3, dtype=torch.float32).reshape(2, 5, 3)
    mask = as_mask([5, 3], 5, x.device)
    g, gm = group_frames(x, mask, 2)
    assert g.shape == (2, 3, 6)
    torch.testing.assert_close(g[0, 0], torch.cat([x[0, 0], x[0, 1]]))
    assert torch.all(g[0, 2, 3:] == 0)  # the padded half of the last token
    assert gm.tolist() == [[True, True, True], [True, True, False]]


def test_score_in_unit_interval_and_differentiable():
    m = tiny()
    x = (torch.randn(4, 30, 263) * 3).requires_grad_(True)
    text = fake_text(4)
    s = m.score(x, [30, 22, 30, 9], torch.tensor([0, 5, 500, 999]), text)
    assert s.shape == (4,) and torch.all((s >= 0) & (s <= 1))
    cos = F.cosine_similarity(m.motion_embed(x, [30, 22, 30, 9], torch.tensor([0, 5, 500, 999])),
                              m.text_embed(text), dim=-1)
    torch.testing.assert_close(s, cos / 2 + 0.5)
    s.sum().backward()
    g = x.grad
    assert torch.isfinite(g).all() and g[0].abs().sum() > 0
    assert torch.all(g[3, 9:] == 0)  # padded frames get no gradient
    # one-sample gradient only touches its own motion
    x2 = x.detach().clone().requires_grad_(True)
    m.score(x2, [30, 22, 30, 9], 0, text)[1].backward()
    assert x2.grad[0].abs().sum() == 0 and x2.grad[1].abs().sum() > 0


def test_timestep_token_only_in_step_aware_mode():
    x = torch.randn(2, 30, 263)
    sa, rm = tiny(step_aware=True), tiny(step_aware=False)
    e0, e5 = sa.motion_embed(x, None, 0), sa.motion_embed(x, None, 500)
    assert (e0 - e5).abs().max() > 1e-3
    torch.testing.assert_close(rm.motion_embed(x, None, 0), rm.motion_embed(x, None, 500), rtol=0, atol=0)
    assert sa.timestep is not None and rm.timestep is None
    assert not any("timestep" in k for k in rm.state_dict())
    # text embeddings do not depend on any timestep: the text branch has no timestep input at all
    assert "t" not in sa.encode_text.__code__.co_varnames[: sa.encode_text.__code__.co_argcount]


def test_errors_are_one_line_trustmotion_errors():
    m = tiny()
    with pytest.raises(TrustmotionError, match="max_frames"):
        m.motion_embed(torch.randn(1, 61, 263), None, 0)
    with pytest.raises(TrustmotionError, match="263"):
        m.motion_embed(torch.randn(1, 10, 200), None, 0)
    with pytest.raises(TrustmotionError, match="lengths"):
        m.motion_embed(torch.randn(2, 10, 263), [10, 11], 0)
    with pytest.raises(TrustmotionError, match="unknown"):
        RewardConfig.from_dict({"layerz": 3})


def test_bundle_round_trip(tmp_path):
    m = tiny(skip=True)
    x, text = torch.randn(2, 20, 263), fake_text(2)
    exact = save_reward_model(m, tmp_path / "r32.safetensors", {"train": {"steps": 1}}, dtype=torch.float32)
    loaded, config = load_reward_model(exact)
    assert config["train"] == {"steps": 1} and config["model"]["skip"] is True
    torch.testing.assert_close(loaded.score(x, None, 7, text), m.score(x, None, 7, text), rtol=0, atol=0)
    torch.testing.assert_close(loaded.mean, m.mean)
    half = save_reward_model(m, tmp_path / "r16.safetensors")
    loaded16, _ = load_reward_model(half)
    assert half.stat().st_size < exact.stat().st_size * 0.6
    torch.testing.assert_close(loaded16.score(x, None, 7, text), m.score(x, None, 7, text), rtol=0, atol=2e-3)
    with pytest.raises(TrustmotionError, match="not found"):
        load_reward_model(tmp_path / "missing.safetensors")
