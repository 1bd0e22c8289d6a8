"""What the bundled generators (DiP and MDM) generate: text following and physical plausibility.

Each check averages 3 samples (seeds of one batch) of 6 s; the thresholds sit well inside what the
model does (measured values in the comments) and far from what an unconditioned model would do.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from trustmotion.generation.pipeline import load_generator

N = 3
FRAMES = 120


@pytest.fixture(scope="module", params=["dip", "mdm"])
def motions(request) -> dict[str, list[np.ndarray]]:
    torch.set_num_threads(2)
    gen = load_generator(request.param)
    prompts = ["a person walks forward", "a person runs forward", "a person waves the right hand",
               "a person waves the left hand", "a person raises both hands"]
    out = {}
    for p in prompts:
        out[p] = gen.generate([p] * N, [FRAMES] * N, seed=0).joints()
    return out


def _mean(values) -> float:
    return float(np.mean(list(values)))


@pytest.mark.parametrize("name", ["dip", "mdm"])
def test_bundled_model_loads_from_the_package(name):
    gen = load_generator(name)
    assert gen.arch == name and gen.step > 0 and gen.path.stat().st_size < 25 * 2**20
    assert gen.recipe.get("command") and gen.recipe.get("final_val_loss") is not None


def test_locomotion_prompts_move_forward_and_running_is_faster(motions):
    walk = _mean(j[-1, 0, 2] - j[0, 0, 2] for j in motions["a person walks forward"])
    run = _mean(np.linalg.norm(j[-1, 0, [0, 2]] - j[0, 0, [0, 2]]) for j in motions["a person runs forward"])
    assert walk > 1.5  # forward is +Z in the HumanML3D frame; measured DiP 5.7 m, MDM 5.5 m
    assert run > walk + 1.0  # DiP 12.6 m, MDM 17.7 m


def test_hand_prompts_raise_the_named_hand(motions):
    def right_minus_left(p: str) -> float:  # wrist heights after the first 2 s
        return _mean((j[40:, 21, 1] - j[40:, 20, 1]).mean() for j in motions[p])

    assert right_minus_left("a person waves the right hand") > 0.1  # DiP 0.27, MDM 0.14
    assert right_minus_left("a person waves the left hand") < -0.1  # DiP -0.59, MDM -0.39

    def wrists_above_head(p: str) -> float:
        return _mean((j[40:, [20, 21], 1].mean(1) - j[40:, 15, 1]).mean() for j in motions[p])

    # DiP +0.6, MDM +0.59 relative to walking
    assert wrists_above_head("a person raises both hands") > wrists_above_head("a person walks forward") + 0.3


def test_generated_bodies_stand_on_the_floor(motions):
    for p, joints in motions.items():
        for j in joints:
            assert np.isfinite(j).all()
            height = (j[:, 15, 1] - j[:, :, 1].min(axis=1)).mean()
            assert 1.2 < height < 1.9, (p, height)
            feet = j[:, [7, 8, 10, 11], 1].min(axis=1)
            assert abs(float(np.median(feet))) < 0.1, (p, float(np.median(feet)))


@pytest.mark.parametrize("name", ["dip", "mdm"])
def test_bf16_denoiser_is_accurate_to_bf16_rounding(name):
    """One denoiser call of the bf16 path (packed weights; fp32 products of bf16 values where the CPU has no bf16
    arithmetic) against an fp64 reference of the same network: within a few units of bf16's rounding (2^-8 =
    0.39% relative; measured 0.45-0.6% on an AVX2-only CPU, the same as torch's own bf16 autocast), while fp32 is
    exact to ~1e-6. This holds on every CPU kind; a wrong bf16 product would be far off."""
    import copy

    from trustmotion.models.build import as_denoiser

    gen = load_generator(name)
    torch.manual_seed(0)
    texts = ["a person walks forward", "a person bows", "a person waves the right hand", "a person runs forward"]
    b = len(texts)
    if gen.arch == "dip":
        enc = gen.encoder.encode(texts)
        x = torch.randn(b, gen.model.chunk_len, 263)
        cond = {"prefix": gen.rest_pose.expand(b, gen.model.prefix_len, 263).clone(), "tokens": enc.tokens.float(),
                "token_mask": enc.mask.bool()}
    else:
        x = torch.randn(b, FRAMES, 263)
        cond = {"pooled": gen.encoder.encode(texts).pooled.float(), "mask": torch.ones(b, FRAMES, dtype=torch.bool)}
    ref_model = copy.deepcopy(gen.model).double()
    for t in (900, 400, 20):
        steps = torch.full((b,), t)
        with torch.inference_mode():
            ref = ref_model(x.double(), steps, {k: v.double() if v.is_floating_point() else v for k, v in cond.items()})
            fp32 = as_denoiser(gen.model)(x, steps, cond)
            bf16 = as_denoiser(gen.model, precision="bf16")(x, steps, cond)
        err32, err16 = (float((y.double() - ref).norm() / ref.norm()) for y in (fp32, bf16))
        assert err32 < 1e-5, (t, err32)
        assert 1e-4 < err16 < 0.012, (t, err16)  # bf16 ran, and to bf16's accuracy


@pytest.mark.parametrize("name", ["dip", "mdm"])
def test_bf16_generation_stays_near_the_fp32_path(name):
    """Same seed, bf16 (packed weights) vs fp32 over whole 6-s rollouts, measured as the two things a motion is:
    the pose (joints relative to the root) and the root's path. Absolute joint positions mix the two, and the
    root's position is the running sum of 120 per-frame velocities, so a run's bf16 rounding adds up over its
    path (the per-call test above is where bf16's accuracy itself is checked). Nor the single worst joint: the
    bundled DiP's bow has a one-frame head snap in fp32 itself that bf16 rounding can move by a frame or two."""
    prompts = ["a person walks forward", "a person waves the right hand", "a person bows", "a person runs forward"]
    fp32 = load_generator(name).generate(prompts, [FRAMES] * len(prompts), seed=0).joints()
    bf16 = load_generator(name, precision="bf16").generate(prompts, [FRAMES] * len(prompts), seed=0).joints()
    for prompt, a, b in zip(prompts, fp32, bf16, strict=True):
        pose = np.linalg.norm((a - a[:, :1]) - (b - b[:, :1]), axis=-1)
        assert pose.mean() < 0.03, (prompt, pose.mean())
        assert np.percentile(pose, 95) < 0.08, (prompt, np.percentile(pose, 95))
        path = np.linalg.norm(np.diff(a[:, 0, [0, 2]], axis=0), axis=-1).sum()  # ground distance covered
        drift = np.linalg.norm(a[:, 0] - b[:, 0], axis=-1).max()
        assert drift < 0.10 + 0.02 * path, (prompt, drift, path)
    assert max(float(np.abs(a - b).max()) for a, b in zip(fp32, bf16, strict=True)) > 0  # bf16 did run
