"""Pre-packed bf16 linear weights (used by bf16 generation) and their optional fused post-ops.

Packing changes the weight layout, not the arithmetic (bit-identical on one thread); the fused post-ops
(``fuse=True``) apply GELU and the residual sum to the fp32 accumulator instead of a bf16-rounded output,
so they are checked against fp32 arithmetic on the same bf16 inputs instead. ``products="fp32"`` (the
default where the CPU has no bf16 arithmetic) takes the same products as fp32 products of the bf16 values:
the same numbers up to the order of the fp32 sums."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch import nn

from trustmotion.models import packed
from trustmotion.models.attention import FeedForward
from trustmotion.models.build import as_denoiser, bf16_inference_copy, build_model, load_config
from trustmotion.models.packed import PackedLinear, default_products, pack_linears, packing_supported

needs_packing = pytest.mark.skipif(not packing_supported(), reason="this CPU/torch has no oneDNN bf16 kernels")
BOTH_PRODUCTS = [pytest.param("onednn", marks=needs_packing), "fp32"]


def bf16_step(y: torch.Tensor) -> torch.Tensor:
    """The spacing of bf16 numbers at each |y| (8 significant bits): one rounding moves a value by at most it."""
    return torch.exp2(torch.floor(torch.log2(y.float().abs().clamp_min(2.0**-100))) - 7)


@pytest.mark.parametrize("products", BOTH_PRODUCTS)
@pytest.mark.parametrize("shape", [(7, 48), (2, 60, 48), (1, 1, 48)])
def test_packed_linear_matches_bf16_linear(shape, products, one_thread):
    torch.manual_seed(0)
    lin = nn.Linear(48, 80)
    ref = lin.to(torch.bfloat16)
    p = PackedLinear(ref, products=products)
    x = torch.randn(*shape).bfloat16()
    want = F.linear(x, ref.weight, ref.bias)  # torch's own bf16 product
    if products == "onednn":
        assert torch.equal(p(x), want)
    else:  # the same bf16 number, or its neighbour where the two fp32 sums round to either side
        got = p(x)
        assert torch.all((got.float() - want.float()).abs() <= bf16_step(want))
        assert (got == want).float().mean() >= 0.99
    assert p(x).shape == (*shape[:-1], 80) and p.weight.dtype == torch.bfloat16
    with pytest.raises(TypeError, match="bf16 input"):
        p(x.float())


def test_fp32_products_give_the_bf16_products_at_the_generators_shapes():
    """Against the exact (float64) product of the same bf16 values: one bf16 rounding of it, give or take
    the fp32 sum's own error (which shows only where terms cancel), and mostly torch's bf16 number."""
    torch.manual_seed(0)
    for rows, d_in, d_out in ((2, 384, 256), (300, 256, 1024), (300, 1024, 256)):
        lin = nn.Linear(d_in, d_out).requires_grad_(False).to(torch.bfloat16)
        x = torch.randn(rows, d_in).bfloat16()
        w, b = lin.weight.double(), lin.bias.double()
        exact = F.linear(x.double(), w, b)
        sum_error = d_in * 2.0**-24 * (x.double().abs() @ w.abs().T + b.abs())  # fp32's bound for these sums
        got = PackedLinear(lin, products="fp32")(x).double()
        assert torch.all((got - exact).abs() <= bf16_step(exact) / 2 + sum_error)
        assert ((got - exact).abs() / bf16_step(exact)).mean() < 0.3  # round to nearest: a quarter of a step on average
        assert (got == F.linear(x, lin.weight, lin.bias)).float().mean() >= 0.999


def test_default_products_follow_the_cpus_bf16_arithmetic(monkeypatch):
    from trustmotion import runtime

    for native, want in ((True, "onednn"), (False, "fp32")):
        monkeypatch.setattr(runtime, "native_bf16", lambda device, native=native: native)
        assert default_products.__wrapped__() == want
    lin = nn.Linear(4, 4)
    assert PackedLinear(lin).products == default_products()
    assert "bf16 as fp32 products" in PackedLinear(lin, products="fp32").extra_repr()
    with pytest.raises(ValueError, match="products must be one of onednn, fp32"):
        PackedLinear(lin, products="amx")


@pytest.mark.parametrize("products", BOTH_PRODUCTS)
def test_fused_gelu_and_residual_are_fp32_accurate(products, one_thread):
    torch.manual_seed(0)
    lin = nn.Linear(48, 80).to(torch.bfloat16)
    x, r = torch.randn(3, 60, 48).bfloat16(), torch.randn(3, 60, 80).bfloat16()
    r_before = r.clone()
    exact = F.linear(x.float(), lin.weight.float(), lin.bias.float())  # fp32 sums of the bf16 inputs
    bf16_ulp = 2.0**-8
    for act, want in (("gelu", F.gelu(exact)), ("none", exact + r.float())):
        p = PackedLinear(lin, act=act, products=products)
        got = (p(x) if act == "gelu" else p(x, r)).float()
        assert got.shape == want.shape
        # one bf16 rounding of the exact result (plus fp32 summation-order noise)
        assert torch.all((got - want).abs() <= bf16_ulp * want.abs() + 1e-3)
        # the unfused path (bf16 product, then the op in bf16) is worse or equal on average
        unfused = F.gelu(lin(x)) if act == "gelu" else lin(x) + r
        assert (got - want).abs().mean() <= (unfused.float() - want).abs().mean()
    assert torch.equal(r, r_before)  # the residual is an input, not an output buffer
    both = PackedLinear(lin, act="gelu", products=products)(x, r).float()
    assert torch.allclose(both, F.gelu(exact) + r.float(), atol=0.05, rtol=0.02)
    with pytest.raises(ValueError, match="act"):
        PackedLinear(lin, act="relu", products=products)


def test_bf16_copy_packs_every_linear_and_leaves_the_original():
    if default_products() == "onednn" and not packing_supported():
        pytest.skip("this CPU has bf16 arithmetic but this torch has no oneDNN bf16 kernels")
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


def _denoiser_inputs(arch: str) -> tuple[torch.Tensor, torch.Tensor, dict]:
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
    return x, t, cond


@needs_packing
@pytest.mark.parametrize("arch", ["dip_default", "mdm_default"])
def test_packed_denoiser_gives_the_unpacked_bf16_numbers_and_fused_is_as_close_to_fp32(arch, one_thread):
    torch.manual_seed(0)
    model = build_model(load_config(arch)).eval()
    x, t, cond = _denoiser_inputs(arch)
    packed_copy = bf16_inference_copy(model, pack_weights=False)
    pack_linears(packed_copy, products="onednn")
    fused_copy = bf16_inference_copy(model, pack_weights=False)
    pack_linears(fused_copy, fuse=True, products="onednn")
    with torch.inference_mode():
        ref = as_denoiser(model, precision="bf16", pack_weights=False)(x, t, cond)
        fast = as_denoiser(packed_copy, precision="bf16")(x, t, cond)
        fused = as_denoiser(fused_copy, precision="bf16")(x, t, cond)
        fp32 = as_denoiser(model)(x, t, cond)
    assert torch.equal(ref, fast)  # packing changes the weight layout, not the arithmetic
    assert (fast - fp32).abs().max() < 0.1 * fp32.abs().max()
    err_fused, err_plain = (fused - fp32).abs().mean(), (ref - fp32).abs().mean()
    assert err_fused <= 1.1 * err_plain  # fewer bf16 roundings: no further from fp32 than plain bf16
    assert not torch.equal(ref, fused)  # the fused post-ops are in use


@pytest.mark.parametrize("arch", ["dip_default", "mdm_default"])
def test_fp32_products_are_bf16_arithmetic_as_far_from_fp32_as_torchs(arch, one_thread):
    """A whole denoiser call with fp32 products against torch's bf16 products. Each product is the same bf16
    number in at least 99.9% of its outputs and its neighbour elsewhere, but later layers carry those
    one-step differences on (as any change of summation order does in bf16), so the outputs are not
    bit-identical: they must differ from torch's bf16 outputs by less than bf16 differs from fp32, and be
    as far from fp32 as torch's bf16 outputs are (measured here: 0.0017 against 0.0035 and 0.0035 against
    0.0035 for DiP; 0.0013, 0.0025 and 0.0025 for MDM)."""
    torch.manual_seed(0)
    model = build_model(load_config(arch)).eval()
    x, t, cond = _denoiser_inputs(arch)
    copy32 = bf16_inference_copy(model, pack_weights=False)
    assert pack_linears(copy32, products="fp32") > 0
    with torch.inference_mode():
        torch_bf16 = as_denoiser(model, precision="bf16", pack_weights=False)(x, t, cond)
        fp32_products = as_denoiser(copy32, precision="bf16")(x, t, cond)
        fp32 = as_denoiser(model)(x, t, cond)
    gap = (torch_bf16 - fp32).abs().mean()
    assert (fp32_products - torch_bf16).abs().mean() < 0.75 * gap
    assert abs((fp32_products - fp32).abs().mean() - gap) < 0.1 * gap


@pytest.fixture
def one_thread():
    """oneDNN may split a product's sum differently per thread count and layout; on one thread the packed
    and unpacked kernels add in the same order, so their outputs are bit-identical."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@needs_packing
def test_bundled_generator_bf16_packed_equals_unpacked(one_thread, monkeypatch):
    from trustmotion.generation.bundle import bundled_path
    from trustmotion.generation.pipeline import Generator

    monkeypatch.setattr(packed, "default_products", lambda: "onednn")  # this CPU's default may be fp32
    a = Generator(bundled_path("dip"), precision="bf16")
    b = Generator(bundled_path("dip"), precision="bf16", pack_weights=False)
    assert a.packed_linears > 0 and b.packed_linears == 0
    assert (a.bf16_products, b.bf16_products) == ("onednn", "torch")
    fa = a.generate(["a person waves with the right hand"], [50], seed=3).features[0]
    fb = b.generate(["a person waves with the right hand"], [50], seed=3).features[0]
    np.testing.assert_array_equal(fa, fb)


def test_pack_linears_is_a_no_op_without_support(monkeypatch):
    monkeypatch.setattr(packed, "packing_supported", lambda: False)
    model = nn.Sequential(nn.Linear(4, 4)).to(torch.bfloat16)
    assert pack_linears(model, products="onednn") == 0 and isinstance(model[0], nn.Linear)
    assert pack_linears(model, products="fp32") == 1 and model[0].products == "fp32"  # needs no oneDNN kernel


def test_generator_records_how_it_takes_bf16_products():
    from trustmotion.generation.bundle import bundled_path
    from trustmotion.generation.pipeline import load_generator

    a = load_generator("dip", precision="bf16")
    b = load_generator("dip", precision="bf16", pack_weights=False)
    assert a is not b and bundled_path("dip") == a.path  # checked by the packed-vs-unpacked test before
    assert a.packed_linears > 0 and a.bf16_products == default_products() and b.bf16_products == "torch"
    assert load_generator("mdm").bf16_products is None
