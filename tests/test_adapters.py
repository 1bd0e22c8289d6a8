"""Weight deltas and LoRA: the algebra of task vectors, merging, and training through functional_call."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from trustmotion.adapters import LoRA, WeightDelta
from trustmotion.errors import TrustmotionError


def small_model(seed: int = 0) -> nn.Module:
    torch.manual_seed(seed)
    return nn.Sequential(nn.Linear(6, 5), nn.GELU(), nn.Linear(5, 3))


def random_delta(model: nn.Module, seed: int) -> WeightDelta:
    g = torch.Generator().manual_seed(seed)
    weights = [(n, p) for n, p in model.named_parameters() if n.endswith("weight")]
    return WeightDelta({n: torch.randn(p.shape, generator=g) for n, p in weights})


def test_delta_algebra_and_merge_round_trip():
    model = small_model()
    before = {n: p.detach().clone() for n, p in model.named_parameters()}
    d, e = random_delta(model, 1), random_delta(model, 2)
    for n in d.tensors:
        torch.testing.assert_close((d + d).tensors[n], (2 * d).tensors[n])
        torch.testing.assert_close((d - e).tensors[n], d.tensors[n] - e.tensors[n])
        assert torch.equal((-d).tensors[n], -d.tensors[n])
    merged = d.merged(model)  # a copy: the model itself is untouched
    for n, p in model.named_parameters():
        assert torch.equal(p, before[n])
    for n, p in merged.named_parameters():
        torch.testing.assert_close(p, before[n] + d.tensors.get(n, torch.zeros(())))
    (-d).merge_into(merged)  # negation undoes the merge (to rounding)
    for n, p in merged.named_parameters():
        torch.testing.assert_close(p, before[n], rtol=0, atol=1e-6)


def test_delta_params_match_the_merged_model():
    model, x = small_model(), torch.randn(4, 6)
    d = random_delta(model, 3) * 0.1
    out = torch.func.functional_call(model, d.params(model), (x,))
    torch.testing.assert_close(out, d.merged(model)(x))


def test_delta_names_and_shapes_are_checked():
    model = small_model()
    with pytest.raises(TrustmotionError, match="does not have"):
        WeightDelta({"9.weight": torch.zeros(3, 5)}).merge_into(model)
    with pytest.raises(TrustmotionError, match=r"shape \(5, 5\)"):
        WeightDelta({"2.weight": torch.zeros(5, 5)}).params(model)


def test_lora_starts_as_the_base_model_and_trains_only_its_factors():
    model, x = small_model(), torch.randn(4, 6)
    lora = LoRA(model, ["0.", "2."], rank=2, alpha=4.0)
    assert lora.names == ["0.weight", "2.weight"] and lora.scale == 2.0
    assert torch.equal(lora.call(model, x), model(x))  # B starts at zero
    for p in model.parameters():
        p.requires_grad_(False)
    target = torch.randn(4, 3)
    opt = torch.optim.Adam(lora.parameters(), lr=0.05)
    first = None
    for _ in range(50):
        loss = ((lora.call(model, x) - target) ** 2).mean()
        first = first if first is not None else float(loss.detach())
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.5 * first
    assert all(p.grad is None for p in model.parameters())
    delta = lora.delta()
    assert all(torch.linalg.matrix_rank(t) <= 2 for t in delta.tensors.values())
    torch.testing.assert_close(lora.call(model, x), delta.merged(model)(x))


def test_lora_factors_round_trip_through_flat_tensors():
    model = small_model()
    lora = LoRA(model, ["2."], rank=3, alpha=6.0, seed=4)
    with torch.no_grad():
        lora.B[0].normal_()
    flat = lora.tensors()
    assert set(flat) == {"lora.A.2.weight", "lora.B.2.weight"}
    back = LoRA.delta_from_tensors(flat, alpha=6.0)
    torch.testing.assert_close(back.tensors["2.weight"], lora.delta().tensors["2.weight"])
    with pytest.raises(TrustmotionError, match="do not fit"):
        LoRA.delta_from_tensors({"lora.A.2.weight": flat["lora.A.2.weight"]}, alpha=6.0)


def test_lora_needs_a_matching_weight_and_a_rank():
    with pytest.raises(TrustmotionError, match="no 2-D weight"):
        LoRA(small_model(), ["attention"])
    with pytest.raises(TrustmotionError, match="rank"):
        LoRA(small_model(), ["0."], rank=0)
