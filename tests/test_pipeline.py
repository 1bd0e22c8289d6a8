"""The generation pipeline on tiny, randomly initialised bundles: shapes, seeding, files, errors, CLI.

(The bundled default models are tested for what they generate in tests/test_generate_bundled.py.)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from trustmotion.errors import TrustmotionError
from trustmotion.generation.bundle import write_bundle
from trustmotion.generation.pipeline import Generator, check_prompt
from trustmotion.models.build import build_model

TINY = {
    "dip": {"arch": "dip", "feature_dim": 263, "text_dim": 384, "d_model": 32, "layers": 1, "heads": 2, "ff": 64,
            "dropout": 0.0, "prefix_len": 20, "chunk_len": 40},
    "mdm": {"arch": "mdm", "feature_dim": 263, "text_dim": 384, "d_model": 32, "layers": 1, "heads": 2, "ff": 64,
            "dropout": 0.0, "max_frames": 196},
}


@pytest.fixture(scope="module")
def bundles(tmp_path_factory) -> dict[str, Path]:
    out = {}
    rng = np.random.default_rng(0)
    mean = rng.normal(size=263).astype(np.float32)
    std = (0.5 + rng.random(263)).astype(np.float32)
    for arch, model_cfg in TINY.items():
        torch.manual_seed(0)
        config = {"model": model_cfg, "diffusion": {"num_steps": 1000, "schedule": "cosine", "sampler": "ddpm",
                                                    "sample_steps": 4, "guidance": 2.5, "cond_drop": 0.1}}
        model = build_model(config)
        path = tmp_path_factory.mktemp(arch) / f"{arch}.safetensors"
        out[arch] = write_bundle(model.state_dict(), config, mean, std, np.zeros(263), path, step=7)
    return out


@pytest.fixture(scope="module")
def dip(bundles) -> Generator:
    return Generator(bundles["dip"])


@pytest.fixture(scope="module")
def mdm(bundles) -> Generator:
    return Generator(bundles["mdm"])


def test_bundle_round_trip_restores_weights_and_statistics(bundles, dip):
    assert dip.arch == "dip" and dip.step == 7 and dip.default_steps == 4
    assert dip.mean.shape == dip.std.shape == dip.rest_pose.shape == (263,)
    again = Generator(bundles["dip"])
    for (k, a), (_, b) in zip(dip.model.state_dict().items(), again.model.state_dict().items(), strict=True):
        assert torch.equal(a, b), k


@pytest.mark.parametrize("arch", ["dip", "mdm"])
def test_generate_shapes_seeding_and_denormalisation(arch, request):
    gen: Generator = request.getfixturevalue(arch)
    a = gen.generate(["a person walks forward", "someone waves"], [50, 90], seed=1)
    assert a.lengths == [50, 90] and all(f.shape[1] == 263 and np.isfinite(f).all() for f in a.features)
    b = gen.generate(["a person walks forward", "someone waves"], [50, 90], seed=1)
    c = gen.generate(["a person walks forward", "someone waves"], [50, 90], seed=2)
    assert all(np.array_equal(x, y) for x, y in zip(a.features, b.features, strict=True))
    assert not np.allclose(a.features[0], c.features[0])
    # features come back in corpus units: the normalised output times std plus mean
    x = (a.features[1] - gen.mean.numpy()) / gen.std.numpy()
    assert np.abs(x).max() < 50 and abs(float(np.mean(x))) < 5


@pytest.mark.parametrize("arch", ["dip", "mdm"])
def test_stacked_requests_get_the_motions_they_get_alone(arch, request):
    """A service batches independent requests; each keeps its own seed and length, so its motion is the one it
    gets generated alone (up to float rounding), whatever it was batched with."""
    gen: Generator = request.getfixturevalue(arch)
    prompts = ["a person walks forward", "a person walks forward", "someone waves", "a person bows"]
    lengths = [90, 90, 45, 130]  # DiP: 3, 3, 2 and 4 chunks
    steps: list[tuple[int, int]] = []
    batch = gen.generate(prompts, lengths, seed=[5, 9, 11], rows_per_seed=[2, 1, 1],
                         progress=lambda k, n: steps.append((k, n)))
    alone = [*gen.generate(prompts[:2], lengths[:2], seed=5).features,
             gen.generate(prompts[2:3], lengths[2:3], seed=9).features[0],
             gen.generate(prompts[3:], lengths[3:], seed=11).features[0]]
    assert batch.lengths == lengths
    for got, want in zip(batch.features, alone, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-4, rtol=0)
    assert not np.allclose(batch.features[0], batch.features[1])  # two motions of one request differ
    # progress counts denoising steps over every sampler call: DiP's 4 chunks x 4 steps, MDM's 4
    total = 16 if arch == "dip" else 4
    assert steps == [(k, total) for k in range(1, total + 1)]
    with pytest.raises(TrustmotionError, match="row count per seed"):
        gen.generate(prompts, lengths, seed=[1, 2], rows_per_seed=[2, 1])
    with pytest.raises(TrustmotionError, match="needs a list of seeds"):
        gen.generate(prompts, lengths, seed=1, rows_per_seed=[4])


def test_dip_per_chunk_prompts_and_long_rollout(dip):
    batch = dip.generate([["walk forward", "wave with the right hand", "bow"]], [130], seed=0)
    assert batch.lengths == [130] and batch.texts == ["walk forward / wave with the right hand / bow"]
    assert batch.prompts == [["walk forward", "wave with the right hand", "bow"]]


def test_bad_requests_get_one_line_errors(dip, mdm):
    with pytest.raises(TrustmotionError, match="prompt is empty"):
        dip.generate(["   "], [40])
    with pytest.raises(TrustmotionError, match="too long"):
        dip.generate([" ".join(["walk"] * 80)], [40])
    with pytest.raises(TrustmotionError, match="must be positive"):
        dip.generate(["walk"], [0])
    with pytest.raises(TrustmotionError, match="exceeds this model's limit of 196"):
        mdm.generate(["walk"], [197])
    with pytest.raises(TrustmotionError, match="per-chunk prompts need the DiP"):
        mdm.generate([["walk", "run"]], [80])
    with pytest.raises(TrustmotionError, match="one length per prompt"):
        dip.generate(["walk", "run"], [40])
    assert check_prompt("  a  person\twalks ") == "a person walks"


def test_foreign_and_broken_files_are_refused(tmp_path):
    from safetensors.torch import save_file

    foreign = tmp_path / "foreign.safetensors"
    save_file({"w": torch.zeros(2)}, str(foreign))
    with pytest.raises(TrustmotionError, match="not a trustmotion generator bundle"):
        Generator(foreign)
    broken = tmp_path / "broken.safetensors"
    broken.write_bytes(b"\x00\x01 not a safetensors file")
    with pytest.raises(TrustmotionError, match="not a readable safetensors file"):
        Generator(broken)


def test_save_writes_mdm_results_bvh_and_video_and_never_overwrites(dip, tmp_path):
    from trustmotion.motion.bvh import read_bvh
    from trustmotion.motion.results import load_results

    batch = dip.generate(["a person walks forward", "someone waves"], [40, 60], seed=0)
    paths = batch.save(tmp_path / "out", video="gif")
    res = load_results(paths["results"])
    assert res["motion"].shape == (2, 22, 3, 60) and list(res["lengths"]) == [40, 60]
    assert res["text"] == ["a person walks forward", "someone waves"]
    joints = np.load(paths["joints"])
    assert joints.shape == (2, 60, 22, 3)
    np.testing.assert_allclose(joints[0, :40], batch.joints()[0], atol=1e-6)
    motion = read_bvh(paths["bvh"][1])
    assert motion.positions.shape[0] == 60 and len(motion.joint_names) >= 22
    assert all(Path(p).stat().st_size > 0 for p in paths["video"])
    before = Path(paths["results"]).read_bytes()
    with pytest.raises(TrustmotionError, match="results.npy exists; not replaced$"):  # no CLI flag named
        batch.save(tmp_path / "out", video="gif")
    assert Path(paths["results"]).read_bytes() == before


def test_cli_generate_json_and_errors(bundles, tmp_path, capsys):
    from trustmotion.cli import main

    out = tmp_path / "gen"
    code = main(["generate", "a person waves", "--model", str(bundles["dip"]), "--seconds", "2.5", "--out", str(out),
                 "--video", "none", "--json"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["frames"] == 50 and Path(report["paths"]["results"]).is_file() and report["device"] == "cpu"
    assert set(report["timings"]) == {"load_s", "gate_s", "generate_s", "save_s"}
    cases = [
        (["generate", "", "--model", str(bundles["dip"])], "prompt is empty"),
        (["generate", "walk", "--model", str(bundles["dip"]), "--seconds", "-1"], "seconds must be a positive"),
        (["generate", "walk", "--model", str(tmp_path / "nope.safetensors")], "model not found"),
        (["generate", "walk", "--model", str(bundles["mdm"]), "--seconds", "12"], "exceeds this model's limit"),
        (["generate", "--model", str(bundles["dip"])], "no prompt given"),
        (["generate", "walk", "--model", str(bundles["dip"]), "--device", "gpu0"], "not a torch device name"),
    ]
    if not torch.cuda.is_available():
        cases.append((["generate", "walk", "--model", str(bundles["dip"]), "--device", "cuda"], "no CUDA GPU"))
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_bf16_generator_converts_once_and_stays_close_to_fp32(bundles):
    from trustmotion.models.build import as_denoiser

    fp32 = Generator(bundles["dip"])
    bf16 = Generator(bundles["dip"], precision="bf16")
    assert next(bf16.model.parameters()).dtype == torch.bfloat16
    assert as_denoiser(bf16.model, precision="bf16").model is bf16.model  # no per-call copy
    a = fp32.generate(["a person walks forward"], [60], seed=3).features[0]
    b = bf16.generate(["a person walks forward"], [60], seed=3).features[0]
    za, zb = ((x - fp32.mean.numpy()) / fp32.std.numpy() for x in (a, b))
    assert np.corrcoef(za.ravel(), zb.ravel())[0, 1] > 0.99
    with pytest.raises(TrustmotionError, match="precision must be one of"):
        Generator(bundles["dip"], precision="fp8")


def test_auto_attention_kernel_generates_what_sdpa_does(bundles, capsys):
    from trustmotion.cli import main
    from trustmotion.models.attention import MultiHeadAttention

    sdpa = Generator(bundles["dip"], precision="bf16", attention="sdpa")
    auto = Generator(bundles["dip"], precision="bf16")  # the default
    kernels = {m.kernel for m in auto.model.modules() if isinstance(m, MultiHeadAttention)}
    assert kernels == {"auto"} and auto.attention == "auto" and sdpa.attention == "sdpa"
    prompts = ["a person walks forward"] * 20  # with guidance 40 × 2 heads = 80 rows: "auto" takes the products
    a = np.stack(sdpa.generate(prompts, [60] * 20, seed=3).features)
    b = np.stack(auto.generate(prompts, [60] * 20, seed=3).features)
    za, zb = ((x - sdpa.mean.numpy()) / sdpa.std.numpy() for x in (a, b))
    assert not np.array_equal(za, zb) and np.corrcoef(za.ravel(), zb.ravel())[0, 1] > 0.99
    with pytest.raises(TrustmotionError, match="attention kernel must be one of"):
        Generator(bundles["dip"], attention="flash")
    with pytest.raises(SystemExit):  # argparse refuses an unknown choice (usage + one line)
        main(["generate", "walk", "--model", str(bundles["dip"]), "--attention", "flash"])
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.parametrize(("flags", "chosen"), [(frozenset({"avx512f", "avx512_bf16"}), "bf16"),
                                               (frozenset({"amx_bf16"}), "bf16"),
                                               (frozenset({"avx512f", "avx512bw"}), "fp32"), (frozenset(), "fp32")])
def test_auto_precision_takes_bf16_only_where_the_cpu_has_it(bundles, monkeypatch, flags, chosen):
    from trustmotion import runtime

    monkeypatch.setattr(runtime, "cpu_flags", lambda: flags)
    gen = Generator(bundles["dip"], precision="auto")
    assert gen.precision == chosen and gen.requested_precision == "auto"
    assert next(gen.model.parameters()).dtype == (torch.bfloat16 if chosen == "bf16" else torch.float32)
    # an explicit choice is kept either way; the note is for bf16 on a CPU that only emulates it
    assert Generator(bundles["dip"], precision="bf16").precision == "bf16"
    cpu = torch.device("cpu")
    note = runtime.emulated_bf16_note("bf16", cpu)
    assert (note is None) == (chosen == "bf16")
    assert runtime.emulated_bf16_note("fp32", cpu) is None


def test_cli_reports_the_precision_and_notes_emulated_bf16(bundles, tmp_path, capsys, monkeypatch):
    from trustmotion import runtime
    from trustmotion.cli import main

    monkeypatch.setattr(runtime, "cpu_flags", lambda: frozenset({"avx512f"}))  # an Ice Lake-like CPU
    argv = ["generate", "a person waves", "--model", str(bundles["dip"]), "--seconds", "1", "--video", "none",
            "--json"]
    assert main([*argv, "--out", str(tmp_path / "a"), "--precision", "auto"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["precision"] == "fp32" and "emulated" not in out.err
    assert main([*argv, "--out", str(tmp_path / "b"), "--precision", "bf16"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["precision"] == "bf16"
    assert out.err.count("\n") == 1 and "bf16 on this CPU is emulated" in out.err


@pytest.mark.skipif(not Path("/proc/cpuinfo").is_file(), reason="reads /proc/cpuinfo (Linux)")
def test_cpu_flags_are_this_machines():
    from trustmotion import runtime

    text = Path("/proc/cpuinfo").read_text()
    flags = runtime.cpu_flags()
    assert flags and all(f" {f}" in text for f in list(flags)[:20])
    assert runtime.native_bf16(torch.device("cpu")) == bool({"avx512_bf16", "amx_bf16", "bf16"} & flags)
