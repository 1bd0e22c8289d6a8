"""MDM: shapes, padding masking, null condition, attention weights, CFG wrapper, analytic FLOPs."""

import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from benchmarks.flops import attention_flops, forward_flops
from trustmotion.diffusion.guidance import cfg_denoiser, drop_condition
from trustmotion.diffusion.samplers import make_sampler
from trustmotion.diffusion.schedule import cosine_schedule
from trustmotion.errors import TrustmotionError
from trustmotion.generation.rollout import mdm_generate
from trustmotion.models.attention import set_record_attention
from trustmotion.models.build import as_denoiser
from trustmotion.models.mdm import MDM

torch.set_num_threads(1)  # the CI machine is shared: 1 thread avoids OpenMP stalls


def tiny(norm_first=False, **kw):
    torch.manual_seed(0)
    return MDM(d_model=32, layers=2, heads=4, ff=64, max_frames=24, norm_first=norm_first, **kw).eval()


def inputs(b=3, n=20, seed=0):
    g = torch.Generator().manual_seed(seed)
    mask = torch.arange(n)[None] < torch.tensor([n, 11, 5][:b])[:, None]
    return (torch.randn(b, n, 263, generator=g), torch.tensor([0, 500, 999][:b]),
            {"pooled": torch.randn(b, 384, generator=g), "mask": mask})


@pytest.mark.parametrize("norm_first", [False, True])
def test_padding_does_not_change_valid_outputs(norm_first):
    m = tiny(norm_first)
    x, t, cond = inputs()
    y = m(x, t, cond)
    assert y.shape == x.shape
    x2 = x.clone()
    x2[~cond["mask"]] = torch.randn(int((~cond["mask"]).sum()), 263) * 100
    y2 = m(x2, t, cond)
    assert torch.allclose(y[cond["mask"]], y2[cond["mask"]], atol=1e-5)
    assert torch.all(y[~cond["mask"]] == 0)
    # without the mask padded frames leak into attention
    y3 = m(x2, t, {"pooled": cond["pooled"]})
    assert not torch.allclose(y[1, :11], y3[1, :11], atol=1e-3)


def test_null_condition_ignores_the_text_and_text_matters_otherwise():
    m = tiny()
    x, t, cond = inputs()
    other = {**cond, "pooled": torch.randn(3, 384)}
    assert not torch.allclose(m(x, t, cond), m(x, t, other), atol=1e-4)
    unc = torch.tensor([True, False, True])
    a, b = m(x, t, {**cond, "uncond": unc}), m(x, t, {**other, "uncond": unc})
    assert torch.allclose(a[unc], b[unc], atol=1e-6) and not torch.allclose(a[1], b[1], atol=1e-4)
    zero = m(x, t, {**cond, "pooled": torch.zeros(3, 384)})
    assert torch.allclose(a[unc], zero[unc], atol=1e-6)  # null condition = zeroed text embedding


def test_recorded_attention_equals_sdpa_and_masks_padding():
    m = tiny()
    x, t, cond = inputs()
    y = m(x, t, cond)
    layers = set_record_attention(m, True)
    y_rec = m(x, t, cond)
    assert torch.allclose(y, y_rec, atol=1e-5)
    w = layers[-1].weights
    assert w.shape == (3, 4, 21, 21)
    assert torch.allclose(w.sum(-1), torch.ones(3, 4, 21), atol=1e-5)
    assert torch.all(w[1, :, :, 12:] == 0)  # keys past the 11 valid frames (+ cond token)


def test_cfg_wrapper_equals_two_separate_forwards_in_one_batched_call():
    m = tiny()
    x, t, cond = inputs()
    calls = []

    def denoise(xx, tt, cc):
        calls.append(xx.shape[0])
        return m(xx, tt, cc)

    s = 2.5
    guided = cfg_denoiser(denoise, s)(x, t, cond)
    c = m(x, t, cond)
    u = m(x, t, {**cond, "uncond": torch.ones(3, dtype=torch.bool)})
    assert calls == [6]
    assert torch.allclose(guided, u + s * (c - u), atol=1e-5)
    assert torch.allclose(cfg_denoiser(m, 1.0)(x, t, cond), c)


def test_condition_dropout_rate():
    drops = drop_condition(20000, 0.1, torch.Generator().manual_seed(0))
    assert drops.dtype == torch.bool and abs(float(drops.float().mean()) - 0.1) < 0.01


def test_length_limit_and_generate():
    m = tiny()
    with pytest.raises(TrustmotionError):
        m(torch.zeros(1, 25, 263), torch.zeros(1, dtype=torch.long), {"pooled": torch.zeros(1, 384)})
    sampler = make_sampler("ddpm", cosine_schedule(1000), steps=4)
    out = mdm_generate(m, sampler, torch.randn(2, 384), [24, 9], guidance=2.5,
                       generator=torch.Generator().manual_seed(0))
    assert out.shape == (2, 24, 263) and torch.all(out[1, 9:] == 0) and torch.isfinite(out).all()
    with pytest.raises(TrustmotionError):
        mdm_generate(m, sampler, torch.randn(1, 384), [30])


@torch.no_grad()
@pytest.mark.parametrize("precision", ["bf16-autocast", "bf16"])
def test_bf16_denoisers_are_close(precision):
    m = tiny()
    x, t, cond = inputs()
    ref = m(x, t, cond)
    got = as_denoiser(m, precision=precision)(x, t, cond)
    assert got.dtype == torch.float32
    assert float((got - ref).abs().max()) < 0.1 * float(ref.abs().max())
    assert next(m.parameters()).dtype == torch.float32  # the bf16 variant works on a copy
    with pytest.raises(TrustmotionError):
        as_denoiser(m, precision="fp8")


def test_analytic_flops_match_torch_counter():
    m = MDM(d_model=64, layers=2, heads=4, ff=128, max_frames=60).eval()
    set_record_attention(m, True)  # explicit QKᵀ and AV matmuls: the counter misses CPU SDPA kernels
    x, t, cond = inputs(b=1, n=60)
    counter = FlopCounterMode(display=False)
    with counter, torch.no_grad():
        m(x, t, {"pooled": cond["pooled"]})
    counted = counter.get_total_flops()
    assert abs(forward_flops(m, 60) - counted) / counted < 0.01, (forward_flops(m, 60), counted)
    by_op = counter.get_flop_counts()["Global"]  # the attention products are the batched matmuls here
    assert attention_flops(m, 60) == sum(v for op, v in by_op.items() if "bmm" in str(op)) > 0


@torch.no_grad()
def test_denoiser_runs_in_eval_mode_and_restores_the_mode():
    m = tiny(dropout=0.5)
    x, t, cond = inputs()
    ref = m(x, t, cond)
    m.train()
    got = as_denoiser(m)(x, t, cond)
    assert m.training and torch.allclose(got, ref)
    # each module gets its own mode back: one left in eval stays in eval, the rest train again
    frozen = next(c for c in m.modules() if c is not m and list(c.children()))
    frozen.eval()
    modes = {id(c): c.training for c in m.modules()}
    denoise = as_denoiser(m)
    assert torch.allclose(denoise(x, t, cond), ref) and torch.allclose(denoise(x, t, cond), ref)
    assert {id(c): c.training for c in m.modules()} == modes and not frozen.training
