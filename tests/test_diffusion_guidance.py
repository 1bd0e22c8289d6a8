"""The CFG wrapper's batching and caching, on a hand-made denoiser; condition dropout."""

import torch

from trustmotion.diffusion.guidance import cfg_denoiser, double_condition, drop_condition


def toy(x, t, cond):
    """Conditional output 2x + text, unconditional x: guided = x + s·(x + text)."""
    keep = (~cond["uncond"]).float()[:, None, None]
    return x + keep * (x + cond["text"][:, None, :])


def test_guided_output_and_single_batched_call():
    x, t = torch.randn(3, 4, 2), torch.tensor([5, 5, 5])
    cond = {"text": torch.randn(3, 2), "name": "kept as is"}
    calls = []

    def spy(xx, tt, cc):
        calls.append((xx.shape[0], cc["uncond"].tolist(), cc["name"]))
        return toy(xx, tt, cc)

    guided = cfg_denoiser(spy, 3.0)
    out = guided(x, t, cond)
    assert torch.allclose(out, x + 3.0 * (x + cond["text"][:, None, :]))
    assert calls == [(6, [False] * 3 + [True] * 3, "kept as is")]
    # the doubled condition is built once per cond object and reused
    guided(x, t, cond)
    assert guided._doubled is not None and guided._source is cond
    first = guided._doubled
    guided(x, t, cond)
    assert guided._doubled is first
    guided(x, t, {**cond})
    assert guided._doubled is not first


def test_double_condition_keeps_existing_dropout_in_the_conditional_half():
    d = double_condition({"text": torch.zeros(2, 1), "uncond": torch.tensor([True, False])})
    assert d["uncond"].tolist() == [True, False, True, True] and d["text"].shape == (4, 1)


def test_drop_condition_is_seeded():
    a = drop_condition(1000, 0.1, torch.Generator().manual_seed(4))
    b = drop_condition(1000, 0.1, torch.Generator().manual_seed(4))
    assert torch.equal(a, b) and 50 < int(a.sum()) < 150
    assert not drop_condition(100, 0.0).any() and drop_condition(100, 1.0).all()
