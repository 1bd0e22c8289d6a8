"""Generation on a device other than the CPU: every tensor the samplers, guidance and models make follows
the model's device (checked on torch's "meta" device, where any CPU tensor meeting a meta one raises, so
CPU-only CI catches what a GPU would), CPU-only parts stay off other devices, and bad --device names fail
with one line."""

from __future__ import annotations

import pytest
import torch

from trustmotion.diffusion.samplers import make_sampler
from trustmotion.diffusion.schedule import cosine_schedule
from trustmotion.errors import TrustmotionError
from trustmotion.generation.rollout import dip_generate, mdm_generate
from trustmotion.models.build import bf16_inference_copy, build_model
from trustmotion.models.packed import pack_linears, packing_supported
from trustmotion.runtime import resolve_device
from trustmotion.train.synthetic import HashTextEncoder

SIZE = {"d_model": 32, "layers": 2, "heads": 4, "ff": 64}


def tiny(arch: str, prefix_len: int = 4) -> torch.nn.Module:
    torch.manual_seed(0)
    extra = {"prefix_len": prefix_len, "chunk_len": 8} if arch == "dip" else {"max_frames": 24}
    return build_model({"model": {"arch": arch, **SIZE, **extra}}).eval()


def test_mixing_devices_raises_on_meta():  # the premise of the tests below
    with pytest.raises(RuntimeError, match="device"):
        torch.zeros(3, device="meta") + torch.ones(3)


@pytest.mark.parametrize("sampler", ["ddpm", "ddim"])
@pytest.mark.parametrize("precision", ["fp32", "bf16"])  # autocast has no meta device
@pytest.mark.parametrize("arch", ["dip", "mdm"])
def test_generation_keeps_every_tensor_on_the_models_device(arch, precision, sampler):
    model = tiny(arch).to("meta")
    if precision == "bf16":
        model = bf16_inference_copy(model)  # as the Generator converts once
    sample = make_sampler(sampler, cosine_schedule(20), 3, **({"eta": 0.5} if sampler == "ddim" else {}))
    enc = HashTextEncoder().encode(["a person walks", "someone jumps twice"])  # on the CPU, as MiniLM stays
    gen = torch.Generator().manual_seed(0)  # a CPU generator: its noise is moved to the model's device
    with torch.inference_mode():
        if arch == "dip":
            out = dip_generate(model, sample, ["a person walks", "someone jumps twice"], 20, encode=lambda t: enc,
                               rest_pose=torch.zeros(263), guidance=2.5, generator=gen, precision=precision)
        else:
            out = mdm_generate(model, sample, enc.pooled, [10, 20], guidance=2.5, generator=gen, precision=precision)
    assert out.device.type == "meta" and out.shape == (2, 20, 263) and out.dtype == torch.float32


def test_dip_prefix_longer_than_a_chunk_stays_on_the_models_device():
    """With prefix_len > chunk_len each new prefix joins the last one to the new chunk (a concatenation)."""
    model = tiny("dip", prefix_len=12).to("meta")
    enc = HashTextEncoder().encode(["a person walks"])
    with torch.inference_mode():
        out = dip_generate(model, make_sampler("ddim", cosine_schedule(20), 2), ["a person walks"], 24,
                           encode=lambda t: enc, guidance=2.5, generator=torch.Generator().manual_seed(0))
    assert out.device.type == "meta" and out.shape == (1, 24, 263)


def test_a_cpu_generator_draws_the_same_first_noise_whatever_the_cond_device():
    """Where the noise comes from: the generator's own device, so a seed's draw does not depend on where
    the model runs (checked here on the CPU against the draw itself)."""
    from trustmotion.diffusion.samplers import _randn

    a = _randn((2, 5), torch.Generator().manual_seed(3), torch.device("cpu"))
    b = torch.randn((2, 5), generator=torch.Generator().manual_seed(3))
    assert torch.equal(a, b)
    assert _randn((2, 5), torch.Generator().manual_seed(3), torch.device("meta")).device.type == "meta"


def test_onednn_packing_is_skipped_off_the_cpu():
    on_meta = tiny("mdm").to(torch.bfloat16).to("meta")
    assert pack_linears(on_meta) == 0
    assert all(type(m) is torch.nn.Linear for m in on_meta.modules() if "Linear" in type(m).__name__)
    if packing_supported():  # the same model on the CPU is packed
        assert pack_linears(tiny("mdm").to(torch.bfloat16)) > 0


def test_resolve_device_names_what_is_wrong():
    assert resolve_device("cpu") == torch.device("cpu")
    with pytest.raises(TrustmotionError, match="not a torch device name"):
        resolve_device("gpu0")
    with pytest.raises(TrustmotionError, match="only cpu, cuda and mps"):
        resolve_device("meta")
    if torch.cuda.is_available():
        assert resolve_device("cuda").type == "cuda"
        with pytest.raises(TrustmotionError, match="CUDA device"):
            resolve_device(f"cuda:{torch.cuda.device_count()}")
    else:
        with pytest.raises(TrustmotionError, match="no CUDA GPU is usable here"):
            resolve_device("cuda")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU (the meta-device tests cover placement)")
@pytest.mark.parametrize("arch", ["dip", "mdm"])
def test_cuda_generation_matches_the_cpu_from_the_same_noise(arch):
    """With one CPU generator (the same noise on both devices) fp32 sampling on the GPU stays within float
    rounding of the CPU's (TF32 off, torch's default for matmuls)."""
    sample = make_sampler("ddim", cosine_schedule(20), 3)
    enc = HashTextEncoder().encode(["a person walks", "someone jumps twice"])
    outs = []
    for device in ("cpu", "cuda"):
        model = tiny(arch).to(device)
        gen = torch.Generator().manual_seed(0)
        with torch.inference_mode():
            if arch == "dip":
                out = dip_generate(model, sample, ["a person walks", "someone jumps twice"], 20,
                                   encode=lambda t: enc, guidance=2.5, generator=gen)
            else:
                out = mdm_generate(model, sample, enc.pooled, [10, 20], guidance=2.5, generator=gen)
        assert out.device.type == device
        outs.append(out.cpu())
    torch.testing.assert_close(outs[1], outs[0], atol=1e-3, rtol=1e-3)
