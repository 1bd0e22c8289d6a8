"""benchmarks/attention.py: the written-out kernel it times computes the same attention as SDPA."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from benchmarks import attention as bench


@pytest.mark.parametrize("masked", [False, True])
def test_explicit_attention_equals_sdpa(masked):
    q, k, v, mask = bench.inputs(3, 2, 7, 11, 16, masked, seed=1)
    if masked:
        assert not mask.all() and mask.any(-1).all()  # some keys hidden, none fully
    ref = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    torch.testing.assert_close(bench.explicit_attention(q, k, v, mask), ref, atol=1e-5, rtol=1e-5)
    low = bench.explicit_attention(q.bfloat16(), k.bfloat16(), v.bfloat16(), mask)
    assert low.dtype == torch.bfloat16 and (low.float() - ref).abs().max() < 0.05
    if masked:  # a hidden key's value does not reach the output
        v2 = v.clone()
        v2[~mask[:, 0, 0, :].unsqueeze(1).expand(-1, 2, -1)] = 1e3
        torch.testing.assert_close(bench.explicit_attention(q, k, v2, mask), ref, atol=1e-5, rtol=1e-5)
