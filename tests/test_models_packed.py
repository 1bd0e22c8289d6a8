"""Pre-packed bf16 linear weights (used by bf16 generation) and their optional fused post-ops.

Packing changes the weight layout, not the arithmetic (bit-identical on one thread); the fused post-ops
(``fuse=True``) apply GELU and the residual sum to the fp32 accumulator instead of a bf16-rounded output,
so they are checked against fp32 arithmetic on the same bf16 inputs instead."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from trustmotion.models import packed
from trustmotion.models.attention import FeedForward
from trustmotion.models.build import as_denoiser, bf16_inference_copy, build_model, load_config
from trustmotion.models.packed import PackedLinear, pack_linears, packing_supported

needs_packing = pytest.mark.skipif(not packing_supported(), reason="this CPU/torch has no oneDNN bf16 kernels")


@needs_packing
@pytest.mark.parametrize("shape", [(7, 48), (2, 60, 48), (1, 1, 48)])
def test_packed_linear_matches_bf16_linear(shape, one_thread):
    torch.manual_seed(0)
    lin = nn.Linear(48, 80)
    ref = lin.to(torch.bfloat16)
    p = PackedLinear(ref)
    x = torch.randn(*shape).bfloat16()
    assert torch.equal(p(x), F.linear(x, ref.weight, ref.bias))
    assert p(x).shape == (*shape[:-1], 80) and p.weight.dtype == torch.bfloat16
    with pytest.raises(TypeError, match="bf16 input"):
        p(x.float())


@needs_packing
def test_fused_gelu_and_residual_are_fp32_accurate(one_thread):
    torch.manual_seed(0)
    lin = nn.Linear(48, 80).to(torch.bfloat16)
    x, r = torch.randn(3, 60, 48).bfloat16(), torch.randn(3, 60, 80).bfloat16()
    r_before = r.clone()
    exact = F.linear(x.float(), lin.weight.float(), lin.bias.float())  # fp32 sums of the bf16 inputs
    bf16_ulp = 2.0**-8
    for act, want in (("gelu", F.gelu(exact)), ("none", exact + r.float())):
        p = PackedLinear(lin, act=act)
        got = (p(x) if act == "gelu" else p(x, r)).float()
        assert got.shape == want.shape
        # one bf16 rounding of the exact result (plus fp32 summation-order noise)
        assert torch.all((got - want).abs() <= bf16_ulp * want.abs() + 1e-3)
        # the unfused path (bf16 product, then the op in bf16) is worse or equal on average
        unfused = F.gelu(lin(x)) if act == "gelu" else lin(x) + r
        assert (got - want).abs().mean() <= (unfused.float() - want).abs().mean()
    assert torch.equal(r, r_before)  # the residual is an input, not an output buffer
    both = PackedLinear(lin, act="gelu")(x, r).float()
    assert torch.allclose(both, F.gelu(exact) + r.float(), atol=0.05, rtol=0.02)
    with pytest.raises(ValueError, match="act"):
        PackedLinear(lin, act="relu")


@needs_packing
def test_bf16_copy_packs_every_linear_and_leaves_the_original():
    torch.manual_seed(0)
    model = build_model(load_config("dip_default")).eval()
    n_linear = sum(isinstance(m, nn.Linear) for m in model.modules())
    fast = bf16_inference_copy(model)
    assert sum(isinstance(m, PackedLinear) for m in fast.modules()) == n_linear > 0
    assert not any(isinstance(m, nn.Linear) for m in fast.modules())
    ffs = [m for m in fast.modules() if isinstance(m, FeedForward)]
    assert ffs and all(f.fc1.act == "none" and isinstance(f.act, nn.GELU) for f in ffs)  # not fused by default
    assert not any(m.fuses_add for m in fast.modules() if isinstance(m, PackedLinear))
    fused = bf16_inference_copy(model, fuse=True)
    # with fuse=True every feed-forward's GELU moves into its first product
    ffs = [m for m in fused.modules() if isinstance(m, FeedForward)]
    assert ffs and all(f.fc1.act == "gelu" and isinstance(f.act, nn.Identity) for f in ffs)
    assert all(m.fuses_add for m in fused.modules() if isinstance(m, PackedLinear))
    assert next(model.parameters()).dtype == torch.float32  # the original is untouched


@needs_packing
@pytest.mark.parametrize("arch", ["dip_default", "mdm_default"])
def test_packed_denoiser_gives_the_unpacked_bf16_numbers_and_fused_is_as_close_to_fp32(arch, one_thread):
    torch.manual_seed(0)
    model = build_model(load_config(arch)).eval()
    b, n = 2, 60
    x, t = torch.randn(b, 40 if arch.startswith("dip") else n, 263), torch.tensor([500, 20])
    if arch.startswith("dip"):
        cond = {
            "prefix": torch.randn(b, 20, 263),
            "tokens": torch.randn(b, 9, 384),
            "token_mask": torch.tensor([[True] * 9, [True] * 5 + [False] * 4]),
        }
    else:
        cond = {"pooled": torch.randn(b, 384), "mask": torch.arange(n)[None] < torch.tensor([[n], [37]])}
    with torch.inference_mode():
        ref = as_denoiser(model, precision="bf16", pack_weights=False)(x, t, cond)
        fast = as_denoiser(model, precision="bf16")(x, t, cond)
        fused = as_denoiser(bf16_inference_copy(model, fuse=True), precision="bf16")(x, t, cond)
        fp32 = as_denoiser(model)(x, t, cond)
    assert torch.equal(ref, fast)  # packing changes the weight layout, not the arithmetic
    assert (fast - fp32).abs().max() < 0.1 * fp32.abs().max()
    err_fused, err_plain = (fused - fp32).abs().mean(), (ref - fp32).abs().mean()
    assert err_fused <= 1.1 * err_plain  # fewer bf16 roundings: no further from fp32 than plain bf16
    assert not torch.equal(ref, fused)  # the fused post-ops are in use


@pytest.fixture
def one_thread():
    """oneDNN may split a product's sum differently per thread count and layout; on one thread the packed
    and unpacked kernels add in the same order, so their outputs are bit-identical."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@needs_packing
def test_bundled_generator_bf16_packed_equals_unpacked(one_thread):
    from trustmotion.pipeline import bundled_path, load_generator

    a = load_generator("dip", precision="bf16")
    b = load_generator("dip", precision="bf16", pack_weights=False)
    assert a.packed_linears > 0 and b.packed_linears == 0 and a is not b
    assert bundled_path("dip") == a.path
    fa = a.generate(["a person waves with the right hand"], [50], seed=3).features[0]
    fb = b.generate(["a person waves with the right hand"], [50], seed=3).features[0]
    np.testing.assert_array_equal(fa, fb)


def test_pack_linears_is_a_no_op_without_support(monkeypatch):
    monkeypatch.setattr(packed, "packing_supported", lambda: False)
    model = nn.Sequential(nn.Linear(4, 4)).to(torch.bfloat16)
    assert pack_linears(model) == 0 and isinstance(model[0], nn.Linear)
