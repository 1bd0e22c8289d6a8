"""Configs rebuild the models; paper sizes are available; bundled defaults fit 25 MB in fp16."""

import pytest

from trustmotion.errors import TrustmotionError
from trustmotion.models.build import build_model, count_parameters, load_config
from trustmotion.models.dip import DiP
from trustmotion.models.mdm import MDM


@pytest.mark.parametrize("name", ["mdm_paper", "dip_paper"])
def test_paper_sizes(name):
    cfg = load_config(name)
    m = build_model(cfg)
    assert isinstance(m, MDM if name.startswith("mdm") else DiP)
    assert (m.d_model, m.layers, m.ff_dim) == (512, 8, 1024)
    assert m.blocks[0].r1.norm_first is False
    attn = m.blocks[0].attn if name.startswith("mdm") else m.blocks[0].self_attn
    assert attn.heads == 4 and attn.dropout == 0.1
    assert cfg["diffusion"]["sample_steps"] == (50 if name.startswith("mdm") else 10)


@pytest.mark.parametrize("name", ["mdm_default", "dip_default"])
def test_defaults_fit_the_size_budget(name):
    m = build_model(load_config(name))
    assert count_parameters(m) * 2 <= 25 * 1024**2  # fp16 bytes


def test_model_section_alone_rebuilds_and_errors_are_clear():
    cfg = load_config("dip_default")
    a, b = build_model(cfg), build_model(cfg["model"])
    assert [p.shape for p in a.parameters()] == [p.shape for p in b.parameters()]
    with pytest.raises(TrustmotionError, match="arch"):
        build_model({"model": {"arch": "gpt"}})
    with pytest.raises(TrustmotionError, match="mdm"):
        build_model({"model": {"arch": "mdm", "width": 3}})
    with pytest.raises(TrustmotionError, match="not found"):
        load_config("no_such_model")
