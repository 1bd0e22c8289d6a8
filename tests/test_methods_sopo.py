"""SoPo on tiny random generators and a tiny random reward model: the loss against hand-computed values, the
reweighting, the pair choice of each ablation, the online and offline unpreferred motions, real optimisation
steps of MDM and DiP through the engine with an exact resume, the trainer's wiring against values recomputed
from what the reward model saw, and the command line's one-line errors."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
import torch

from tests.test_train_cli import BAD_OPTIONS, assert_one_line_naming
from tests.test_train_corpus import write_corpus
from trustmotion.cli import main
from trustmotion.diffusion.samplers import make_sampler
from trustmotion.diffusion.schedule import cosine_schedule, respace
from trustmotion.errors import TrustmotionError
from trustmotion.generation.bundle import write_bundle
from trustmotion.generation.pipeline import Generator
from trustmotion.methods.sopo import (
    SoPoConfig,
    choose_pairs,
    load_sopo_config,
    offline_negatives,
    online_samples,
    online_seed,
    pair_batch,
    preference_weights,
    sopo_loss,
    train_sopo,
)
from trustmotion.models.build import build_model
from trustmotion.reward.model import RewardConfig, RewardModel, load_reward_model, save_reward_model
from trustmotion.train.dataset import TRAIN_STREAM, MotionWindows, TextBank, plan_batch
from trustmotion.train.loop import batch_loss, diffusion_batch
from trustmotion.train.synthetic import HashTextEncoder, statistics, synthetic_samples

torch.set_num_threads(1)

TINY = {
    "mdm": {"arch": "mdm", "d_model": 16, "layers": 1, "heads": 2, "ff": 32, "dropout": 0.1, "max_frames": 40,
            "norm_first": True},
    "dip": {"arch": "dip", "d_model": 16, "layers": 1, "heads": 2, "ff": 32, "dropout": 0.1, "prefix_len": 8,
            "chunk_len": 12, "norm_first": True},
}
DIFFUSION = {"num_steps": 1000, "sample_steps": 3, "guidance": 2.5}
LOG2 = math.log(2.0)


# ------------------------------------------------------------------------------------------ the loss
def _loss(policy_w, policy_l, ref_w, ref_l, used, beta_w=1.5, beta=1.0, scale=10.0):
    t = lambda v: torch.tensor([float(v)], dtype=torch.float64, requires_grad=True)  # noqa: E731
    args = [t(policy_w), t(policy_l), t(ref_w), t(ref_l)]
    loss = sopo_loss(*args, beta_w=torch.tensor([beta_w], dtype=torch.float64), beta=beta,
                     used=torch.tensor([used]), scale=scale)
    loss.sum().backward()
    return float(loss.detach()), float(args[0].grad), float(args[1].grad)


def test_the_loss_is_log_2_when_the_policy_is_the_reference_in_both_branches():
    for used in (True, False):
        assert _loss(0.7, 0.4, 0.7, 0.4, used)[0] == pytest.approx(LOG2, abs=1e-7)
    # the batch of B items: the same, per item
    e = torch.tensor([0.3, 1.2, 0.05])
    out = sopo_loss(e, e.flip(0), e, e.flip(0), beta_w=torch.tensor([1.0, 2.0, 3.0]), beta=1.0,
                    used=torch.tensor([True, False, True]), scale=1000.0)
    torch.testing.assert_close(out, torch.full((3,), LOG2))


def test_the_loss_against_hand_computed_values():
    # dw = 0.2 - 0.3 = -0.1, dl = 0.5 - 0.4 = 0.1; used: a = 10 (1.5 (-0.1) - 1 (0.1)) = -2.5, loss = log(1 + e^-2.5)
    loss, grad_w, grad_l = _loss(0.2, 0.5, 0.3, 0.4, True)
    assert loss == pytest.approx(0.0788897343, abs=1e-8)
    assert grad_w == pytest.approx(1.1378727003, abs=1e-7)  # T β_w σ(a) = 15 σ(-2.5)
    assert grad_l == pytest.approx(-0.7585818002, abs=1e-7)  # -T β σ(a)
    # otherwise (x^l scored at or above τ): a = 10 · 1.5 · (-0.1) = -1.5, and x^l gets no gradient
    loss, grad_w, grad_l = _loss(0.2, 0.5, 0.3, 0.4, False)
    assert loss == pytest.approx(0.2014132780, abs=1e-8)
    assert grad_w == pytest.approx(2.7363828571, abs=1e-7) and grad_l == 0.0


def test_a_lower_error_on_the_preferred_lowers_the_loss_and_on_the_unpreferred_raises_it():
    base = _loss(0.5, 0.5, 0.5, 0.5, True)[0]
    assert _loss(0.4, 0.5, 0.5, 0.5, True)[0] < base < _loss(0.6, 0.5, 0.5, 0.5, True)[0]
    assert _loss(0.5, 0.4, 0.5, 0.5, True)[0] > base > _loss(0.5, 0.6, 0.5, 0.5, True)[0]
    assert _loss(0.5, 0.4, 0.5, 0.5, False)[0] == pytest.approx(base)  # unused: x^l does not count
    assert _loss(0.4, 0.5, 0.5, 0.5, False)[0] < base


def test_beta_w_is_beta_times_c_minus_the_least_cosine_to_the_online_samples():
    z_w = torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    z_online = torch.tensor([
        [[2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [-1.0, 1.0, 0.0]],  # cosines 1, 0, -0.7071: S = -1/√2
        [[0.6, 0.8, 0.0], [0.0, 1.0, 1.0], [1.0, 1.0, 0.0]],  # cosines 0.8, 0.7071, 0.7071: S = 1/√2
    ])
    torch.testing.assert_close(preference_weights(z_w, z_online, 1.0, 2.0), torch.tensor([2.7071068, 1.2928932]))
    torch.testing.assert_close(preference_weights(z_w, z_online, 0.5, 1.0), torch.tensor([0.8535534, 0.1464466]))


# ------------------------------------------------------------------------------------------ pairs
def test_pairs_of_each_mode():
    scores = torch.tensor([[0.6, 0.3, 0.5, 0.9], [0.7, 0.8, 0.46, 0.5], [0.2, 0.1, 0.15, 0.9]])
    sopo = choose_pairs(scores, "sopo", 0.45, 3)
    assert sopo.preferred is None and sopo.unpreferred.tolist() == [1, 2, 1]  # the lowest-scoring of K
    assert sopo.used.tolist() == [True, False, True]  # 0.3 < τ, 0.46 is not, 0.1 < τ
    assert choose_pairs(scores, "sopo", 0.0, 3).used.tolist() == [False] * 3
    online = choose_pairs(scores, "online", 0.45, 3)
    assert online.preferred.tolist() == [3, 1, 3] and online.unpreferred.tolist() == [1, 2, 1]
    assert online.used.tolist() == [True] * 3  # always used
    offline = choose_pairs(None, "offline", 0.45, 3)
    assert offline.preferred is None and offline.unpreferred is None and offline.used.tolist() == [True] * 3


def windows(arch: str, n: int = 6, captions: list[str] | None = None) -> MotionWindows:
    samples = synthetic_samples(n, length=48)
    for k, s in enumerate(samples):
        s.captions = [captions[k]] if captions else [f"a person does move {k}"]
    mean, std = statistics(samples)
    kw = {"max_frames": TINY["mdm"]["max_frames"]} if arch == "mdm" else \
        {"prefix_len": TINY["dip"]["prefix_len"], "chunk_len": TINY["dip"]["chunk_len"]}  # fmt: skip
    return MotionWindows(samples, mean, std, mode=arch, text=TextBank(HashTextEncoder()), **kw)


def step_batch(data: MotionWindows, step: int = 0, batch: int = 4) -> dict:
    return diffusion_batch(data, plan_batch(0, TRAIN_STREAM, step, len(data), batch), cosine_schedule(1000), 0.0)


@pytest.mark.parametrize("arch", ["mdm", "dip"])
def test_offline_unpreferred_is_another_captions_dataset_motion(arch):
    data = windows(arch)
    batch = step_batch(data)
    x_l, mask_l = offline_negatives(data, batch, 0, 0)
    assert x_l.shape == batch["x0"].shape
    again, _ = offline_negatives(data, batch, 0, 0)
    assert torch.equal(x_l, again)  # a function of the step
    for j, caption in enumerate(batch["captions"]):
        # the motion is a window of some other sample's frames (DiP: its chunk)
        owners = [i for i, (_, feats, _) in enumerate(data.items)
                  if any(np.allclose(feats[s : s + 4], x_l[j, :4].numpy(), atol=1e-6) for s in range(len(feats) - 3))]
        assert owners and all(caption not in data.items[i][2] for i in owners)
        if arch == "mdm":
            assert int(mask_l[j].sum()) == int(batch["mask"][j].sum())  # cut to x^w's length (clips are longer)
    if arch == "dip":
        assert mask_l is None
    same = windows(arch, captions=["one caption for all"] * 6)
    with pytest.raises(TrustmotionError, match="every training sample has the caption"):
        offline_negatives(same, step_batch(same), 0, 0)


@pytest.mark.parametrize("arch", ["mdm", "dip"])
def test_online_samples_are_k_draws_per_item_fixed_by_the_step(arch):
    torch.manual_seed(0)
    model = build_model({"model": TINY[arch]}).eval()
    data = windows(arch)
    batch = step_batch(data, batch=3)
    sampler = make_sampler("ddpm", respace(cosine_schedule(1000), 2))

    def draw(b, step):
        gen = torch.Generator().manual_seed(online_seed(0, step))
        return online_samples(model, b, k=2, sampler=sampler, guidance=2.5, generator=gen)

    x = draw(batch, 5)
    frames = batch["x0"].shape[1] if arch == "mdm" else TINY["dip"]["chunk_len"]
    assert x.shape == (3, 2, frames, 263) and not x.is_inference()
    assert torch.equal(x, draw(batch, 5)) and not torch.allclose(x, draw(batch, 6))
    assert not torch.allclose(x[:, 0], x[:, 1])  # K different samples of one caption
    if arch == "mdm":  # the items' lengths: zero past them
        lengths = batch["mask"].sum(1)
        for j, n in enumerate(lengths.tolist()):
            assert torch.all(x[j, :, n:] == 0) and torch.all(x[j, :, :n].abs().sum(-1) > 0)
    else:  # DiP continues the item's dataset prefix: another prefix, other samples from the same noise
        moved = {**batch, "cond": {**batch["cond"], "prefix": batch["cond"]["prefix"] + 1.0}}
        assert not torch.allclose(x, draw(moved, 5))


def test_a_pair_shares_t_noise_and_caption_and_its_errors_are_per_row():
    data = windows("mdm")
    batch = step_batch(data)
    x_l, mask_l = offline_negatives(data, batch, 0, 0)
    pair = pair_batch(batch, batch["x0"], x_l, mask_l)
    assert torch.equal(pair["t"][:4], pair["t"][4:]) and torch.equal(pair["noise"][:4], pair["noise"][4:])
    assert torch.equal(pair["cond"]["pooled"][:4], pair["cond"]["pooled"][4:])
    assert torch.equal(pair["cond"]["mask"], pair["mask"]) and torch.equal(pair["mask"][4:], mask_l)
    torch.manual_seed(0)
    model = build_model({"model": TINY["mdm"]}).eval()
    schedule = cosine_schedule(1000)
    errors = batch_loss(model, schedule, pair, per_sample=True)
    torch.testing.assert_close(errors[:4], batch_loss(model, schedule, batch, per_sample=True))


# ------------------------------------------------------------------------------------------ training
@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Tiny generator bundles (random weights, the synthetic windows' statistics) and a tiny reward model."""
    root = tmp_path_factory.mktemp("sopo")
    samples = synthetic_samples(6, length=48)
    mean, std = statistics(samples)
    out = {"mean": mean, "std": std}
    for arch in ("mdm", "dip"):
        torch.manual_seed(1)
        config = {"model": TINY[arch], "diffusion": DIFFUSION}
        out[arch] = write_bundle(build_model(config).state_dict(), config, mean, std, np.zeros(263, np.float32),
                                 root / f"{arch}.safetensors", dtype=torch.float32)
    torch.manual_seed(2)
    rng = np.random.default_rng(3)
    reward = RewardModel(RewardConfig(latent_dim=16, layers=1, decoder_layers=1, heads=2, ff_size=32, dropout=0.0,
                                      max_frames=64), rng.normal(size=263).tolist(), (0.5 + rng.random(263)).tolist())
    out["reward"] = save_reward_model(reward, root / "reward.safetensors", dtype=torch.float32)
    return out


def options(files, **kw) -> SoPoConfig:
    base = {"steps": 4, "batch_size": 3, "k": 2, "online_steps": 2, "lr": 1e-3, "log_every": 1, "ckpt_every": 2,
            "progress": False, "reward": str(files["reward"]), "ema_decay": 0.9}
    return SoPoConfig(**{**base, **kw})


def log_of(run) -> list[dict]:
    return [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]


class Crash(RuntimeError):
    pass


@pytest.mark.parametrize("arch", ["mdm", "dip"])
def test_sopo_steps_train_from_log_2_and_resume_exactly(tmp_path, files, arch):
    data = windows(arch)
    cfg = options(files, tau=1.0)  # every unpreferred is used
    kw = {"mean": files["mean"], "std": files["std"], "cfg": cfg}
    straight = train_sopo(files[arch], data, tmp_path / "a", **kw)
    log = log_of(tmp_path / "a")
    assert log[0]["loss"] == pytest.approx(LOG2, abs=1e-6)  # the first step's policy is the reference
    assert log[0]["delta_w"] == 0.0 and log[0]["delta_l"] == 0.0
    assert all(r["l_used"] == 1.0 and 0 <= r["score_l"] <= 1 and 0 <= r["score_w"] <= 1 for r in log)
    assert all(r["online_s"] > 0 and r["beta_w"] > 0 for r in log)
    assert log[-1]["loss"] < LOG2  # the steps move the policy towards x^w and away from x^l
    before = build_model({"model": TINY[arch]})
    before.load_state_dict({k: v for k, v in Generator(files[arch]).model.state_dict().items()})
    assert any(not torch.equal(a, b) for a, b in zip(before.state_dict().values(),
                                                      straight["model"].state_dict().values(), strict=True))

    def crash(step, terms):
        if step == 3:
            raise Crash

    with pytest.raises(Crash):
        train_sopo(files[arch], data, tmp_path / "b", **kw, on_step=crash)
    resumed = train_sopo(files[arch], data, tmp_path / "b", **kw)
    assert resumed["step"] == 4
    for a, b in ((straight["model"], resumed["model"]), (straight["ema"], resumed["ema"])):
        assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True))
    timings = ("elapsed_s", "online_s", "reward_s")
    strip = lambda rows: [{k: v for k, v in r.items() if k not in timings} for r in rows]  # noqa: E731
    assert strip(log_of(tmp_path / "b")) == strip(log)
    with pytest.raises(TrustmotionError, match="was trained with k=2; resume it with the same, not 3"):
        train_sopo(files[arch], data, tmp_path / "b", **{**kw, "cfg": options(files, tau=1.0, k=3, steps=6)})
    other = "dip" if arch == "mdm" else "mdm"
    with pytest.raises(TrustmotionError, match=f"holds a {other} generator but the training windows are {arch}"):
        train_sopo(files[other], data, tmp_path / "c", **kw)


# captions of 1 to 14 words: a caption's reward embedding must not depend on the others it was first seen with
UNEVEN = ["walk", "a person waves", "someone jumps up high twice", "a man runs forward then stops and turns around",
          "the figure crouches low, crawls under something, stands up again and walks on to the left side",
          "kick"]


@pytest.mark.parametrize("arch", ["mdm", "dip"])
def test_resume_is_exact_with_captions_of_different_lengths(tmp_path, files, arch):
    data = windows(arch, captions=UNEVEN)
    kw = {"mean": files["mean"], "std": files["std"], "cfg": options(files, steps=6, ckpt_every=3)}
    straight = train_sopo(files[arch], data, tmp_path / "a", **kw)

    def crash(step, terms):
        if step == 4:
            raise Crash

    with pytest.raises(Crash):
        train_sopo(files[arch], windows(arch, captions=UNEVEN), tmp_path / "b", **kw, on_step=crash)
    resumed = train_sopo(files[arch], windows(arch, captions=UNEVEN), tmp_path / "b", **kw)
    for a, b in ((straight["model"], resumed["model"]), (straight["ema"], resumed["ema"])):
        assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True))
    terms = ("loss", "delta_w", "delta_l", "l_used", "score_w", "score_l", "beta_w", "grad_norm")
    rows = lambda run: [[r[k] for k in terms] for r in log_of(run)]  # noqa: E731
    assert rows(tmp_path / "b") == rows(tmp_path / "a")


@pytest.mark.parametrize("arch", ["mdm", "dip"])
def test_the_policy_samples_and_the_logged_terms_are_the_rewards_own(tmp_path, files, arch, monkeypatch):
    """What the wiring must do, each checked against values recomputed here: the online samples come from the
    module being trained, the reward sees DiP's prefix with the chunk, β_w measures x^w against the online
    samples, x^l is the lowest-scoring of them, and δ_l is the mean over the items whose x^l term is used."""
    import trustmotion.methods.sopo as sopo
    from trustmotion.train import loop

    data, cfg = windows(arch, captions=UNEVEN), options(files, k=3, tau=0.85)  # τ amid the tiny reward's scores
    now = [0]  # the step being computed
    drawn, embedded, errors = [], [], []
    sample, embed, loss = sopo.online_samples, RewardModel.motion_embed, loop.batch_loss

    def spy_sample(model, batch, **kw):
        drawn.append((now[0], model, {k: v.clone() for k, v in model.state_dict().items()}))
        return sample(model, batch, **kw)

    def spy_embed(self, x, mask=None, t=None):
        z = embed(self, x, mask, t)
        embedded.append((now[0], x.shape[1], z))
        return z

    def spy_loss(model, schedule, batch, per_sample=False):
        out = loss(model, schedule, batch, per_sample)
        errors.append((now[0], out.detach()))
        return out

    monkeypatch.setattr(sopo, "online_samples", spy_sample)
    monkeypatch.setattr(loop, "batch_loss", spy_loss)
    monkeypatch.setattr(RewardModel, "motion_embed", spy_embed)
    result = train_sopo(files[arch], data, tmp_path / "run", mean=files["mean"], std=files["std"], cfg=cfg,
                        on_step=lambda done, terms: now.__setitem__(0, done))
    log = log_of(tmp_path / "run")
    # (a) the policy being trained draws them: the start at step 0, weights moved from it afterwards
    start = Generator(files[arch]).model.state_dict()
    assert [s for s, _, _ in drawn] == [0, 1, 2, 3] and all(m is result["model"] for _, m, _ in drawn)
    assert all(torch.equal(drawn[0][2][k], start[k]) for k in drawn[0][2])
    assert all(any(not torch.equal(w[k], start[k]) for k in w) for _, _, w in drawn[1:])
    # (b) every motion the reward embeds is a whole window: DiP's prefix and chunk, MDM's clip
    window = TINY["dip"]["prefix_len"] + TINY["dip"]["chunk_len"] if arch == "dip" else TINY["mdm"]["max_frames"]
    assert {frames for _, frames, _ in embedded} == {window}
    reward, _ = load_reward_model(files["reward"])
    argmin_moved = some_used = False
    for step, row in enumerate(log):
        z_w, z_online = [z for s, _, z in embedded if s == step]  # x^w's (B rows), then the K samples' (B K)
        n = z_w.shape[0]
        z_online = z_online.reshape(n, cfg.k, -1)
        # (c) β_w = β (C - least cosine of x^w's embedding to its K samples')
        least = torch.stack([torch.stack([torch.dot(z_w[j], z_online[j, i]) / (z_w[j].norm() * z_online[j, i].norm())
                                          for i in range(cfg.k)]).min() for j in range(n)])
        assert row["beta_w"] == pytest.approx(float((cfg.beta * (cfg.reweight_c - least)).mean()), abs=1e-6)
        # (d) x^l is the lowest-scoring of the K samples under the item's caption
        captions = [data.items[i][2][0] for i, _ in plan_batch(cfg.seed, TRAIN_STREAM, step, len(data), n)]
        with torch.no_grad():
            z_text = torch.cat([reward.text_embed(data.text.encode([c])) for c in captions])
        score = lambda z, zt=z_text: torch.nn.functional.cosine_similarity(z, zt, dim=-1) / 2 + 0.5  # noqa: E731
        scores = torch.stack([score(z_online[:, i]) for i in range(cfg.k)], dim=1)
        assert row["score_l"] == pytest.approx(float(scores.min(1).values.mean()), abs=1e-6)
        assert row["score_w"] == pytest.approx(float(score(z_w).mean()), abs=1e-6)
        used = scores.min(1).values < cfg.tau
        assert row["l_used"] == pytest.approx(float(used.float().mean()))
        argmin_moved |= bool((scores.argmin(1) != 0).any())
        some_used |= 0 < int(used.sum()) < n
        # δ_w over every item, δ_l over those whose x^l term is used (the policy's errors, then the reference's)
        policy, ref = [e for s, e in errors if s == step]
        delta = policy - ref
        assert row["delta_w"] == pytest.approx(float(delta[:n].mean()), abs=1e-7)
        assert row["delta_l"] == pytest.approx(float(delta[n:][used].mean()) if used.any() else 0.0, abs=1e-7)
    assert argmin_moved and some_used  # else taking the first sample, or δ_l over all items, would pass too


def test_the_statistics_given_must_be_the_bundles(tmp_path, files):
    """The windows are normalised with the statistics given; a bundle trained on others would read them on another
    scale, and the reward's features (denormalised with them) would be wrong too."""
    for mean, std in ((files["mean"] + 0.5, files["std"]), (files["mean"], files["std"] * 2),
                      (files["mean"][:100], files["std"][:100])):
        with pytest.raises(TrustmotionError, match="was trained on features normalised with other statistics"):
            train_sopo(files["mdm"], windows("mdm"), tmp_path / "x", mean=mean, std=std, cfg=options(files))
    assert not (tmp_path / "x").exists()


def test_tau_picks_the_branch_and_the_ablations_train(tmp_path, files):
    data = windows("dip")
    kw = {"mean": files["mean"], "std": files["std"]}
    train_sopo(files["dip"], data, tmp_path / "never", cfg=options(files, steps=2, tau=0.0), **kw)
    never = log_of(tmp_path / "never")
    assert [r["l_used"] for r in never] == [0.0, 0.0]  # no score is below 0
    assert [r["delta_l"] for r in never] == [0.0, 0.0]  # no unpreferred term: none to average
    train_sopo(files["dip"], data, tmp_path / "off", cfg=options(files, steps=2, pairs="offline", reweight=False), **kw)
    off = log_of(tmp_path / "off")
    assert all(r["l_used"] == 1.0 and r["online_s"] < 0.01 and r["beta_w"] == 1.0 for r in off)  # no sampling
    assert off[0]["loss"] == pytest.approx(LOG2, abs=1e-6)
    train_sopo(files["mdm"], windows("mdm"), tmp_path / "on", cfg=options(files, steps=2, pairs="online"), **kw)
    on = log_of(tmp_path / "on")
    assert all(r["l_used"] == 1.0 and r["score_w"] >= r["score_l"] for r in on)  # best over worst of K
    with pytest.raises(TrustmotionError, match="set reweight=false"):
        options(files, pairs="offline").check()
    with pytest.raises(TrustmotionError, match="k must be an integer of at least 2"):
        options(files, pairs="online", k=1).check()
    with pytest.raises(TrustmotionError, match="pairs must be one of sopo, offline, online"):
        options(files, pairs="both").check()
    with pytest.raises(TrustmotionError, match="online_precision must be one of fp32, bf16-autocast, bf16"):
        options(files, online_precision="fp16").check()
    with pytest.raises(TrustmotionError, match="online_steps must be a positive integer"):
        options(files, online_steps=True).check()  # YAML's true is no step count


def test_the_packaged_configs_are_sopo_options():
    for name in ("mdm", "dip"):
        cfg = SoPoConfig.from_dict(load_sopo_config(name))
        cfg.check()
        assert (cfg.pairs, cfg.k, cfg.tau, cfg.beta, cfg.reweight_c, cfg.reweight) == ("sopo", 4, 0.45, 1.0, 2.0, True)
    with pytest.raises(TrustmotionError, match="SoPo config 'nope' not found"):
        load_sopo_config("nope")


# ------------------------------------------------------------------------------------------ CLI
@pytest.fixture()
def corpus_files(tmp_path, monkeypatch, files):
    """A tiny corpus, a tiny MDM bundle normalised by its statistics, the hash text encoder in place of MiniLM."""
    import trustmotion.text.encoder as encoder_module

    monkeypatch.setattr(encoder_module, "load_text_encoder", lambda: HashTextEncoder(), raising=False)
    corpus = tmp_path / "corpus"
    write_corpus(corpus)
    config = {"model": {**TINY["mdm"], "max_frames": 64}, "diffusion": DIFFUSION}
    torch.manual_seed(0)
    bundle = write_bundle(build_model(config).state_dict(), config, np.load(corpus / "Mean.npy"),
                          np.load(corpus / "Std.npy"), np.zeros(263, np.float32), tmp_path / "mdm.safetensors")
    return corpus, bundle


def _sopo(corpus, out, init, *more):
    return ["sopo", "train", "--model", "mdm", "--data", str(corpus), "--out", str(out), "--init", str(init),
            "--threads", "1", *more]


def test_cli_trains_resumes_and_the_run_exports_as_a_bundle(tmp_path, capsys, corpus_files, files):
    corpus, bundle = corpus_files
    settings = ["--set", "steps=2", "k=2", "online_steps=2", "batch_size=2", "progress=false", "ckpt_every=1",
                "log_every=1", f"reward={files['reward']}"]
    assert main(_sopo(corpus, tmp_path / "run", bundle, "--json", *settings)) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["step"] == 2 and summary["loss"] == pytest.approx(summary["terms"]["loss"])
    assert summary["val_loss"] is not None  # the corpus' val split
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["train"]["pairs"] == "sopo" and saved["train"]["k"] == 2 and saved["init"]["path"] == str(bundle)
    # the same command with more steps resumes
    assert main(_sopo(corpus, tmp_path / "run", bundle, *settings, "steps=3")) == 0
    assert "to step 3" in capsys.readouterr().out
    assert [r["step"] for r in log_of(tmp_path / "run")] == [1, 2, 3]
    # trustmotion train export makes a SoPo run a generator bundle
    out = tmp_path / "sopo.safetensors"
    assert main(["train", "export", str(tmp_path / "run"), "--data", str(corpus), "--out", str(out)]) == 0
    capsys.readouterr()
    gen = Generator(out)
    assert gen.step == 3 and gen.arch == "mdm" and gen.default_steps == DIFFUSION["sample_steps"]
    assert np.isfinite(gen.generate(["a person does move 1"], [30], seed=0).features[0]).all()


def test_cli_errors_are_one_line(tmp_path, capsys, corpus_files, files):
    corpus, bundle = corpus_files
    reward = f"reward={files['reward']}"

    def error(argv) -> str:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
        return err

    assert "unknown SoPo option(s): bogus (--set)" in error(_sopo(corpus, tmp_path / "r", bundle, "--set", "bogus=1"))
    assert "SoPo option tau must be a number in [0, 1]" in error(_sopo(corpus, tmp_path / "r", bundle, "--set",
                                                                       "tau=2"))
    assert "corpus folder not found" in error(_sopo(tmp_path / "nope", tmp_path / "r", bundle))
    no_captions = tmp_path / "no_captions"
    shutil.copytree(corpus, no_captions)
    for path in (no_captions / "texts").glob("*.txt"):
        path.write_text("")
    assert "none of the 4 clips of train.txt has motion features, a caption" in \
        error(_sopo(no_captions, tmp_path / "r", bundle, "--set", reward))  # fmt: skip
    empty = tmp_path / "empty"
    shutil.copytree(corpus, empty)
    (empty / "train.txt").write_text("")
    assert "the train split is empty" in error(_sopo(empty, tmp_path / "r", bundle, "--set", reward))
    dip = ["sopo", "train", "--model", "dip", "--data", str(corpus), "--out", str(tmp_path / "r"), "--init",
           str(bundle)]
    assert "holds a mdm generator, not dip (--init)" in error(dip)
    assert "set reweight=false" in error(_sopo(corpus, tmp_path / "r", bundle, "--set", "pairs=offline"))
    # C < 1 would give a negative β_w (S ≤ 1), turning the preferred term into an unpreferred one
    assert "SoPo option reweight_c must be at least 1 (C - S >= 0), got 0.5 (--set)" in \
        error(_sopo(corpus, tmp_path / "r", bundle, "--set", "reweight_c=0.5"))  # fmt: skip
    assert "reward model not found" in error(_sopo(corpus, tmp_path / "r", bundle, "--set",
                                                   f"reward={tmp_path / 'none.safetensors'}"))


@pytest.mark.parametrize("setting", BAD_OPTIONS)
def test_cli_bad_training_options_are_one_line_naming_the_option(tmp_path, capsys, monkeypatch, corpus_files, files,
                                                                 setting):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)  # device=cuda is unavailable on every machine
    corpus, bundle = corpus_files
    assert_one_line_naming(capsys, _sopo(corpus, tmp_path / "r", bundle, "--set", f"reward={files['reward']}",
                                         "steps=1", "k=2", "online_steps=1", "progress=false", setting), setting)
    assert not (tmp_path / "r").exists()  # refused before anything was written
