"""ReAlign on tiny random generators and a tiny random reward model: space conversion, rewards, guidance
raising the reward, μ = η = 0 being exactly unguided, DiP's prefix context, the cached retrieval index, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from trustmotion.cli import main
from trustmotion.data.humanml3d import Caption, write_captions, write_ids
from trustmotion.diffusion.schedule import cosine_schedule, q_sample, respace
from trustmotion.errors import TrustmotionError
from trustmotion.generation.bundle import write_bundle
from trustmotion.generation.pipeline import Generator
from trustmotion.methods import realign_index
from trustmotion.methods.realign import (
    DEFAULT_TEXT_WEIGHT,
    DEFAULT_TEXT_WEIGHTS,
    ReAlign,
    ReAlignConfig,
    ReAlignGuide,
    parse_step_range,
    rewards,
    to_reward_space,
)
from trustmotion.methods.realign_index import RetrievalIndex, load_or_build_index
from trustmotion.models.build import build_model
from trustmotion.reward.model import RewardConfig, RewardModel, save_reward_model

torch.set_num_threads(1)

TINY = {
    "dip": {"arch": "dip", "feature_dim": 263, "text_dim": 384, "d_model": 32, "layers": 1, "heads": 2, "ff": 64,
            "dropout": 0.0, "prefix_len": 20, "chunk_len": 40},
    "mdm": {"arch": "mdm", "feature_dim": 263, "text_dim": 384, "d_model": 32, "layers": 1, "heads": 2, "ff": 64,
            "dropout": 0.0, "max_frames": 196},
}
PROMPTS = ["a person walks forward", "someone waves the right hand"]


def tiny_reward(seed: int = 0, stats: bool = True) -> RewardModel:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed + 10)
    cfg = RewardConfig(latent_dim=32, layers=2, decoder_layers=1, heads=4, ff_size=64, dropout=0.0, max_frames=200)
    mean = rng.normal(size=263).tolist() if stats else None
    std = (0.5 + rng.random(263)).tolist() if stats else None
    return RewardModel(cfg, mean, std).eval()


@pytest.fixture(scope="module")
def gens(tmp_path_factory) -> dict[str, Generator]:
    rng = np.random.default_rng(0)
    mean = rng.normal(size=263).astype(np.float32)  # generator statistics differ from the reward's
    std = (0.5 + rng.random(263)).astype(np.float32)
    out = {}
    for arch, model_cfg in TINY.items():
        torch.manual_seed(0)
        config = {"model": model_cfg, "diffusion": {"num_steps": 1000, "schedule": "cosine", "sampler": "ddpm",
                                                    "sample_steps": 4, "guidance": 2.5, "cond_drop": 0.1}}
        path = tmp_path_factory.mktemp(arch) / f"{arch}.safetensors"
        write_bundle(build_model(config).state_dict(), config, mean, std, rng.normal(size=263) * 0.1, path)
        out[arch] = Generator(path)
    return out


def make_corpus(root, n: int = 24):
    rng = np.random.default_rng(0)
    (root / "new_joint_vecs").mkdir(parents=True)
    (root / "texts").mkdir()
    ids = []
    for k in range(n):
        sid = f"{k:06d}"
        np.save(root / "new_joint_vecs" / f"{sid}.npy",
                rng.normal(k % 4, 1.0, size=(int(rng.integers(40, 90)), 263)).astype(np.float32))
        write_captions(root / "texts" / f"{sid}.txt", [Caption(PROMPTS[k % 2])])
        ids.append(sid)
    write_ids(root / "train.txt", ids[: n - 4])
    write_ids(root / "test.txt", ids[n - 4 :])
    return root


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return make_corpus(tmp_path_factory.mktemp("corpus") / "c")


def final_text_reward(reward: RewardModel, gen: Generator, features: list[np.ndarray]) -> np.ndarray:
    """R_φ(x_0, c) of generated (un-normalised) motions, as a plain evaluation would compute it."""
    with torch.no_grad():
        out = []
        for f, text in zip(features, PROMPTS, strict=True):
            x = reward.normalise(torch.from_numpy(f)[None])
            z_t = reward.text_embed(gen.encoder.encode([text]))
            out.append(float(torch.cosine_similarity(reward.motion_embed(x, None, 0), z_t)[0]))
    return np.array(out)


# ------------------------------------------------------------------------------------------ pieces
def test_space_conversion_is_exact_on_the_clean_part():
    g = torch.Generator().manual_seed(0)
    m_g, s_g, m_r, s_r = torch.randn(263, generator=g), torch.rand(263, generator=g) + 0.5, \
        torch.randn(263, generator=g), torch.rand(263, generator=g) + 0.5
    feats = torch.randn(2, 30, 263, generator=g) * 2 + 1
    x0_g, x0_r = (feats - m_g) / s_g, (feats - m_r) / s_r
    torch.testing.assert_close(to_reward_space(x0_g, 1.0, m_g, s_g, m_r, s_r), x0_r)
    sched = cosine_schedule(1000)
    eps = torch.randn(x0_g.shape, generator=g)
    x_t = q_sample(sched, x0_g, torch.full((2,), 300), eps)
    ab = float(sched.alphas_cumprod[300])
    expected = ab**0.5 * x0_r + (1 - ab) ** 0.5 * eps * s_g / s_r
    torch.testing.assert_close(to_reward_space(x_t, ab, m_g, s_g, m_r, s_r), expected, atol=1e-5, rtol=1e-5)


def test_rewards_are_the_cosines_behind_the_models_score(gens):
    reward, gen = tiny_reward(), gens["mdm"]
    x = torch.randn(2, 50, 263)
    enc = gen.encoder.encode(PROMPTS)
    z_text = reward.text_embed(enc)
    r_text, r_motion = rewards(reward, x, [50, 33], 120, z_text, z_text.flip(0))
    torch.testing.assert_close(r_text / 2 + 0.5, reward.score(x, [50, 33], 120, enc))
    z = reward.motion_embed(x, [50, 33], 120)
    torch.testing.assert_close(r_motion, torch.cosine_similarity(z, z_text.flip(0), dim=-1))


def test_step_range_parsing_and_config_errors():
    assert parse_step_range("0:1") == (0.0, 1.0) and parse_step_range("0.5:1") == (0.5, 1.0)
    assert parse_step_range(":0.25") == (0.0, 0.25)
    for bad in ("1:0", "0.5", "a:b", "0:2", "0.3:0.3"):
        with pytest.raises(TrustmotionError, match="ReAlign steps must be") as err:
            parse_step_range(bad)
        assert err.value.param == "realign_steps"  # the CLI names the flag: --realign-steps
    with pytest.raises(TrustmotionError, match="ReAlign text_weight must be a finite number"):
        ReAlignConfig(text_weight=math.nan)
    cfg = ReAlignConfig(step_range=(0.5, 1.0))
    assert [cfg.guided(k, 10) for k in range(10)] == [False] * 5 + [True] * 5
    # val's weights per generator: MDM's gain turns at a smaller μ than DiP's; overrides keep the rest
    assert ReAlignConfig.for_generator("dip") == ReAlignConfig() and DEFAULT_TEXT_WEIGHTS["dip"] == 3000.0
    mdm = ReAlignConfig.for_generator("mdm", step_range=(0.5, 1.0))
    assert (mdm.text_weight, mdm.motion_weight, mdm.step_range) == (1000.0, 0.0, (0.5, 1.0))
    with pytest.raises(TrustmotionError, match="no chosen weights for a 'tmr' generator"):
        ReAlignConfig.for_generator("tmr")
    assert ReAlignConfig.for_generator("tmr", text_weight=5.0).text_weight == 5.0  # a given μ needs no choice


# ------------------------------------------------------------------------------------------ guidance
@pytest.mark.parametrize("arch", ["mdm", "dip"])
def test_guidance_raises_the_final_reward_and_zero_weights_are_unguided(gens, arch):
    gen, reward = gens[arch], tiny_reward()
    lengths = [60, 45] if arch == "mdm" else [80, 80]
    plain = gen.generate(PROMPTS, lengths, seed=3)
    # μ = η = 0: bit-identical to sampling without any hook (no RNG drawn, no numerics changed)
    off = ReAlign(reward, ReAlignConfig(text_weight=0.0, motion_weight=0.0)).generate(gen, PROMPTS, lengths, seed=3)
    assert all(np.array_equal(a, b) for a, b in zip(plain.features, off.features, strict=True))
    # large μ (|∇cos| is ~0.007 per motion on a tiny random model): the final motion's text reward goes up
    # for every sample, with CFG 2.5 on
    ra = ReAlign(reward, ReAlignConfig(text_weight=3000.0, motion_weight=0.0))
    guided = ra.generate(gen, PROMPTS, lengths, seed=3)
    before, after = final_text_reward(reward, gen, plain.features), final_text_reward(reward, gen, guided.features)
    assert np.all(after > before + 0.03), (before, after)
    trace = ra.last_guide.trace
    n_runs = 1 if arch == "mdm" else 2  # DiP: 80 frames = two 40-frame chunks
    assert len(trace) == 4 * n_runs and [r["i"] for r in trace[:4]] == [3, 2, 1, 0] and trace[3]["t"] == 0
    assert all(r["grad_norm"] > 0 for r in trace)
    if arch == "mdm":  # padding stays zero: the sampler's mask and the reward's length mask agree
        x = (guided.features[1] - gen.mean.numpy()) / gen.std.numpy()
        assert x.shape[0] == 45 and np.isfinite(x).all()


def test_step_range_limits_the_guided_steps_also_with_ddim(gens):
    gen, reward = gens["mdm"], tiny_reward()
    ra = ReAlign(reward, ReAlignConfig(text_weight=3000.0, motion_weight=0.0, step_range=(0.5, 1.0)))
    guided = ra.generate(gen, PROMPTS, [40, 40], seed=0, sampler="ddim", steps=6)
    assert [r["i"] for r in ra.last_guide.trace] == [2, 1, 0]  # steps k = 3, 4, 5 of 6
    assert [r["t"] for r in ra.last_guide.trace] == [200, 0, 0]  # the post-step level: timesteps[i - 1], 0 at the end
    plain = gen.generate(PROMPTS, [40, 40], seed=0, sampler="ddim", steps=6)
    before, after = final_text_reward(reward, gen, plain.features), final_text_reward(reward, gen, guided.features)
    assert np.all(after > before + 0.03), (before, after)


def test_dip_hook_sees_the_prefix_dip_conditions_on(gens):
    gen = gens["dip"]
    seen = []
    handle = gen.model.register_forward_pre_hook(lambda mod, args: seen.append(args[2]["prefix"][:2].clone()))
    try:
        ra = ReAlign(tiny_reward(), ReAlignConfig(text_weight=10.0, motion_weight=0.0))
        batch = ra.generate(gen, PROMPTS, [120, 120], seed=1)
    finally:
        handle.remove()
    guide = ra.last_guide
    prefixes = seen[::4]  # 4 steps per chunk; the prefix is fixed within a chunk
    assert len(guide.contexts) == len(prefixes) == 3
    for ctx, prefix in zip(guide.contexts, prefixes, strict=True):
        torch.testing.assert_close(ctx, prefix)  # exactly the frames DiP conditioned that chunk on
    torch.testing.assert_close(guide.contexts[0], gen.rest_pose.expand(2, 20, 263))
    out = torch.from_numpy((np.stack(batch.features) - gen.mean.numpy()) / gen.std.numpy())
    torch.testing.assert_close(guide.contexts[2], out[:, 60:80], atol=1e-4, rtol=1e-4)
    # a longer context reaches back over earlier chunks and the rest pose
    ra2 = ReAlign(tiny_reward(), ReAlignConfig(text_weight=10.0, motion_weight=0.0, context_frames=50))
    b2 = ra2.generate(gen, PROMPTS, [120, 120], seed=1)
    ctx = ra2.last_guide.contexts
    assert [c.shape[1] for c in ctx] == [20, 50, 50]
    out2 = torch.from_numpy((np.stack(b2.features) - gen.mean.numpy()) / gen.std.numpy())
    torch.testing.assert_close(ctx[1][:, -40:], out2[:, :40], atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(ctx[1][:, :10], gen.rest_pose.expand(2, 10, 263))


def test_guide_refuses_a_foreign_schedule(gens):
    gen, reward = gens["mdm"], tiny_reward()
    guide = ReAlign(reward, ReAlignConfig(motion_weight=0.0)).hook(gen, PROMPTS, [40, 40], steps=4)
    with pytest.raises(TrustmotionError, match="another schedule"):
        guide(torch.zeros(2, 40, 263), torch.full((2,), 5), 3, torch.zeros(2, 40, 263))


def test_realign_without_a_config_takes_each_generators_val_choice(gens):
    ra = ReAlign(tiny_reward())  # one object for both generators
    for arch in ("dip", "mdm"):
        ra.generate(gens[arch], PROMPTS, [40, 40], seed=0)
        assert ra.config_for(gens[arch]) == ReAlignConfig.for_generator(arch)
        assert ra.last_guide.config.text_weight == DEFAULT_TEXT_WEIGHTS[arch] and ra.last_guide.trace
    assert DEFAULT_TEXT_WEIGHTS["dip"] != DEFAULT_TEXT_WEIGHTS["mdm"] and ra.config is None
    given = ReAlign(tiny_reward(), ReAlignConfig(text_weight=5.0, motion_weight=0.0))
    assert given.config_for(gens["mdm"]).text_weight == 5.0  # a given config wins for any generator


def test_the_reward_model_moves_to_the_generators_device(gens):
    import copy

    gen = copy.copy(gens["mdm"])  # the same generator, said to be on another device ("meta": no values)
    gen.device = torch.device("meta")
    ra = ReAlign(tiny_reward(), ReAlignConfig(motion_weight=0.0))
    assert ra.reward.device == gens["mdm"].device == torch.device("cpu")
    ra.hook(gen, PROMPTS, [40, 40], steps=4)
    assert ra.reward.device.type == "meta"  # the gradient is taken where the sample is
    assert all(p.device.type == "meta" for p in ra.reward.parameters())


def test_space_conversion_takes_statistics_from_any_device():
    x = torch.zeros(2, 5, 263, device="meta")  # the sample, on the generator's device
    out = to_reward_space(x, 0.5, torch.zeros(263), torch.ones(263), torch.zeros(263, device="meta"),
                          torch.ones(263, device="meta"))  # generator stats on the CPU, the reward's moved
    assert out.device.type == "meta" and out.shape == x.shape


def test_dip_context_joins_the_cpu_rest_pose_to_frames_on_the_generators_device(gens):
    """The first chunk's prefix (the rest pose) is a CPU tensor; later chunks come from the generator's
    device: the reward's context is built on the latter (here "meta", where a mixed cat raises)."""
    guide = ReAlign(tiny_reward(), ReAlignConfig(motion_weight=0.0)).hook(gens["dip"], PROMPTS, [40, 40], steps=4)
    assert guide._history[0].device.type == "cpu"
    chunk = gens["dip"].model.chunk_len
    guide._start_run(torch.zeros(2, chunk, 263, device="meta"), 3)  # chunk 0: context = the prefix
    guide._history.append(torch.zeros(2, chunk, 263, device="meta"))  # what chunk 0 returned
    guide._start_run(torch.zeros(2, chunk, 263, device="meta"), 3)  # chunk 1
    assert guide.contexts[-1].device.type == "meta" and guide.contexts[-1].shape[0] == 2


# ------------------------------------------------------------------------------------------ the index
def test_index_is_built_once_cached_on_disk_and_reused(corpus, tmp_path, monkeypatch, gens):
    reward = tiny_reward()
    index = load_or_build_index(reward, corpus, model_hash="abc", folder=tmp_path)
    assert len(index) == 20 and index.embeddings.shape == (20, 32)
    files = sorted(p.suffix for p in tmp_path.iterdir())
    assert files == [".json", ".safetensors"]  # no pickle anywhere
    meta = json.loads(next(tmp_path.glob("*.json")).read_text())
    assert meta["key"]["reward"] == "abc" and meta["key"]["corpus"] == str(corpus.resolve())
    torch.testing.assert_close(index.embeddings.norm(dim=1), torch.ones(20))

    def refuse(*a, **k):
        raise AssertionError("the index was rebuilt")

    monkeypatch.setattr(realign_index, "build_index", refuse)
    again = load_or_build_index(reward, corpus, model_hash="abc", folder=tmp_path)
    assert torch.equal(again.embeddings, index.embeddings) and again.ids == index.ids
    monkeypatch.undo()
    # another reward model (hash) gets its own entry
    other = load_or_build_index(tiny_reward(seed=1), corpus, model_hash="def", folder=tmp_path)
    assert len(list(tmp_path.glob("*.safetensors"))) == 2 and not torch.allclose(other.embeddings, index.embeddings)
    # Eq. 7: the embedding of a training motion retrieves that motion
    best, ref = index.retrieve(index.embeddings[[7, 3]] * 2.0)
    assert best.tolist() == [7, 3] and torch.equal(ref, index.embeddings[[7, 3]])


def test_motion_reward_guidance_raises_similarity_to_the_retrieved_motion(gens, corpus, tmp_path):
    gen, reward = gens["mdm"], tiny_reward()
    index = load_or_build_index(reward, corpus, folder=tmp_path)
    plain = gen.generate(PROMPTS, [50, 50], seed=2)
    ra = ReAlign(reward, ReAlignConfig(text_weight=0.0, motion_weight=3000.0), index)
    guided = ra.generate(gen, PROMPTS, [50, 50], seed=2)
    ids = ra.last_guide.retrieved[0]
    assert len(ids) == 2 and all(i in index.ids for i in ids)
    ref = index.embeddings[[index.ids.index(i) for i in ids]]
    with torch.no_grad():
        def sim(batch):
            x = reward.normalise(torch.from_numpy(np.stack(batch.features)))
            return torch.cosine_similarity(reward.motion_embed(x, None, 0), ref, dim=-1)

        assert torch.all(sim(guided) > sim(plain) + 0.03), (sim(plain), sim(guided))


def test_index_errors_are_one_line(tmp_path):
    with pytest.raises(TrustmotionError, match="corpus folder not found"):
        load_or_build_index(tiny_reward(), tmp_path / "nope", folder=tmp_path)
    with pytest.raises(TrustmotionError, match="no normalisation statistics"):
        realign_index.build_index(tiny_reward(stats=False), [])
    idx = RetrievalIndex(torch.eye(4, 32), list("abcd"), [""] * 4)
    with pytest.raises(TrustmotionError, match="32-d embeddings"):
        idx.retrieve(torch.zeros(1, 16))


def test_guide_errors_are_one_line(gens):
    gen = gens["mdm"]
    with pytest.raises(TrustmotionError, match="no retrieval index"):
        ReAlign(tiny_reward(), ReAlignConfig(motion_weight=1.0)).hook(gen, PROMPTS, [40, 40])
    with pytest.raises(TrustmotionError, match="no normalisation statistics"):
        ReAlign(tiny_reward(stats=False), ReAlignConfig(motion_weight=0.0)).hook(gen, PROMPTS, [40, 40])
    with pytest.raises(TrustmotionError, match="per-chunk prompts need the DiP"):
        ReAlignGuide(tiny_reward(), [["walk", "run"]], schedule=respace(cosine_schedule(1000), 4),
                     gen_mean=gen.mean, gen_std=gen.std, encode=gen.encoder.encode,
                     config=ReAlignConfig(motion_weight=0.0))


# ------------------------------------------------------------------------------------------ CLI
def test_cli_generate_with_realign(gens, corpus, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TRUSTMOTION_CACHE", str(tmp_path / "cache"))
    reward_file = save_reward_model(tiny_reward(), tmp_path / "reward.safetensors")
    base = ["generate", "a person walks forward", "--model", str(gens["dip"].path), "--seconds", "2",
            "--video", "none", "--json"]
    args = base + ["--out", str(tmp_path / "a"), "--realign", "--reward", str(reward_file),
                   "--reward-index-data", str(corpus), "--realign-steps", "0.5:1", "--realign-text-weight", "2",
                   "--realign-motion-weight", "1"]
    assert main(args) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["realign"]["step_range"] == [0.5, 1.0] and info["realign"]["guided_steps"] == 2
    assert info["realign"]["text_weight"] == 2.0 and len(info["realign"]["retrieved"]["0"]) == 1
    assert len(list((tmp_path / "cache").glob("realign-index-*.safetensors"))) == 1
    # bare --realign: val's weights (text only), so no retrieval index and no corpus are needed
    assert main(base + ["--out", str(tmp_path / "d"), "--realign", "--reward", str(reward_file)]) == 0
    info = json.loads(capsys.readouterr().out)["realign"]
    assert (info["text_weight"], info["motion_weight"]) == (DEFAULT_TEXT_WEIGHT, 0.0) == (3000.0, 0.0)
    assert info["guided_steps"] > 0 and not info["retrieved"]
    # ... and MDM's own: the weights follow the generator, not the default one
    mdm = ["generate", "a person walks forward", "--model", str(gens["mdm"].path), "--seconds", "2", "--video", "none",
           "--json", "--out", str(tmp_path / "m"), "--realign", "--reward", str(reward_file)]
    assert main(mdm) == 0
    assert json.loads(capsys.readouterr().out)["realign"]["text_weight"] == DEFAULT_TEXT_WEIGHTS["mdm"] == 1000.0
    for extra, msg in [(["--realign-steps", "1:0"], "--realign-steps"),
                       (["--reward", str(tmp_path / "none.safetensors")], "reward model not found")]:
        assert main(base + ["--out", str(tmp_path / "b"), "--realign", "--reward", str(reward_file), *extra]) == 2
        err = capsys.readouterr().err
        assert msg in err and err.startswith("error: ") and err.count("\n") == 1
    assert main(base + ["--out", str(tmp_path / "c"), "--realign-text-weight", "2"]) == 2
    assert "--realign-text-weight needs --realign" in capsys.readouterr().err


def test_from_files_finds_the_reward_models_training_corpus(corpus, tmp_path):
    bare = save_reward_model(tiny_reward(), tmp_path / "bare.safetensors")
    with pytest.raises(TrustmotionError, match="pass --reward-index-data DIR"):
        ReAlign.from_files(bare, config=ReAlignConfig(motion_weight=1.0), cache=tmp_path)
    assert ReAlign.from_files(bare, config=ReAlignConfig(motion_weight=0.0), cache=tmp_path).index is None
    trained = save_reward_model(tiny_reward(), tmp_path / "trained.safetensors", {"data": {"root": str(corpus)}})
    ra = ReAlign.from_files(trained, config=ReAlignConfig(motion_weight=1.0), cache=tmp_path / "cache")
    assert len(ra.index) == 20 and len(list((tmp_path / "cache").glob("*.json"))) == 1
