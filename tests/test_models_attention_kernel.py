"""The short-sequence attention kernel: the same attention as SDPA, chosen only where "auto" says."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from trustmotion.models import attention
from trustmotion.models.attention import batched_attention, set_attention_kernel
from trustmotion.models.build import bf16_inference_copy
from trustmotion.models.dip import DiP

torch.set_num_threads(1)


def qkv(b, h, lq, lk, d, masked, seed=0):
    g = torch.Generator().manual_seed(seed)
    q, k, v = (torch.randn(b, h, n, d, generator=g) for n in (lq, lk, lk))
    mask = None
    if masked:
        lengths = torch.randint(lk // 2, lk + 1, (b,), generator=g)
        mask = (torch.arange(lk)[None] < lengths[:, None])[:, None, None, :]
        assert not mask.all()
    return q, k, v, mask


@pytest.mark.parametrize("lk", [11, 24])  # the written-out softmax below VECTOR_KEYS keys, torch's above
@pytest.mark.parametrize("masked", [False, True])
def test_batched_attention_equals_sdpa(masked, lk):
    assert (lk < attention.VECTOR_KEYS) == (lk == 11)
    q, k, v, mask = qkv(3, 2, 7, lk, 16, masked)
    ref = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    torch.testing.assert_close(batched_attention(q, k, v, mask), ref, atol=1e-5, rtol=1e-5)
    low = batched_attention(q.bfloat16(), k.bfloat16(), v.bfloat16(), mask)
    assert low.dtype == torch.bfloat16 and (low.float() - ref).abs().max() < 0.05
    if masked:  # a hidden key's value does not reach the output
        v2 = v.clone()
        v2[~mask[:, 0, 0, :].unsqueeze(1).expand(-1, 2, -1)] = 1e3
        torch.testing.assert_close(batched_attention(q, k, v2, mask), ref, atol=1e-5, rtol=1e-5)


def test_auto_kernel_runs_only_on_short_bf16_batches_and_matches_sdpa(monkeypatch):
    torch.manual_seed(0)
    model = bf16_inference_copy(DiP(d_model=32, layers=1, heads=4, ff=64, dropout=0.0).eval())
    calls = []
    real = attention.batched_attention
    monkeypatch.setattr(attention, "batched_attention", lambda *a: calls.append(a[0].shape) or real(*a))

    def run(b):
        g = torch.Generator().manual_seed(1)
        cond = {"prefix": torch.randn(b, 20, 263, generator=g).bfloat16(),
                "tokens": torch.randn(b, 6, 384, generator=g).bfloat16(),
                "token_mask": torch.arange(6)[None] < torch.randint(2, 7, (b, 1), generator=g)}
        with torch.inference_mode():
            return model(torch.randn(b, 40, 263, generator=g).bfloat16(), torch.full((b,), 500), cond).float()

    ref = run(16)  # 16 × 4 heads = 64 rows: long enough for "auto"
    assert calls == []  # the default kernel is SDPA
    assert len(set_attention_kernel(model, "auto")) == 2  # self- and cross-attention of the one layer
    out = run(16)
    assert len(calls) == 2 and all(s[0] * s[1] >= attention.MANY_ROWS for s in calls)
    assert (out - ref).abs().max() < 0.05 * ref.abs().max()  # bf16 rounding, not another function
    calls.clear()
    run(2)  # 8 rows: SDPA is faster there, so "auto" keeps it
    assert calls == []
    with pytest.raises(ValueError, match="attention kernel"):
        set_attention_kernel(model, "flash")
