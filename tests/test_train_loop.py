"""Training: windows and batch plans, overfitting a tiny set, checkpoints bit-exact, exact resume."""

import json

import numpy as np
import pytest
import torch

from trustmotion.diffusion.schedule import cosine_schedule
from trustmotion.errors import TrustmotionError
from trustmotion.models.build import build_model
from trustmotion.models.weights import export_model, latest_checkpoint, load_checkpoint, load_model
from trustmotion.train.checkpoint import restore, save_checkpoint
from trustmotion.train.dataset import TRAIN_STREAM, MotionWindows, TextBank, plan_batch
from trustmotion.train.ema import EMA
from trustmotion.train.loop import TrainConfig, diffusion_batch, pick_device, train, validate
from trustmotion.train.synthetic import HashTextEncoder, statistics, synthetic_samples

torch.set_num_threads(1)  # the CI machine is shared: 1 thread avoids OpenMP stalls

MDM_TINY = {"arch": "mdm", "d_model": 32, "layers": 2, "heads": 2, "ff": 64, "dropout": 0.0, "max_frames": 32,
            "norm_first": True}
DIP_TINY = {"arch": "dip", "d_model": 32, "layers": 2, "heads": 2, "ff": 64, "dropout": 0.1, "norm_first": True}


def dataset(mode, n=4, length=64, **kw):
    samples = synthetic_samples(n, length=length)
    mean, std = statistics(samples)
    return MotionWindows(samples, mean, std, mode=mode, text=TextBank(HashTextEncoder()), max_frames=32, **kw)


def test_windows_normalisation_and_text_cache():
    short = synthetic_samples(1, length=60, seed=9)[0]
    short.captions = ["a shorter one"]
    samples = synthetic_samples(3, length=70) + [short]
    mean, std = statistics(samples)
    bank = TextBank(HashTextEncoder())
    dip = MotionWindows(samples, mean, std, mode="dip", text=bank)
    assert len(dip) == 4 and dip.skipped == 0
    rng = np.random.default_rng(0)
    batch = dip.collate([dip.item(i, rng) for i in (0, 1, 3, 0)])
    assert batch["x0"].shape == (4, 40, 263) and batch["cond"]["prefix"].shape == (4, 20, 263)
    # the prefix and target are one contiguous normalised window of the sample
    it = dip.item(0, np.random.default_rng(5))
    start = next(s for s in range(11) if np.allclose(it["frames"][0], (samples[0].features[s] - mean) / std))
    assert np.allclose(it["frames"], (samples[0].features[start : start + 60] - mean) / std, atol=1e-5)
    assert MotionWindows(samples, mean, std, mode="dip", text=bank, chunk_len=40, prefix_len=20).skipped == 0
    # shorter than prefix + chunk but at least one chunk: a still prefix of the first frame is prepended
    padded = MotionWindows(samples, mean, std, mode="dip", text=bank, chunk_len=45)
    assert padded.skipped == 0
    win = padded.item(3, np.random.default_rng(0))["frames"]
    first = (short.features[0] - mean) / std
    assert win.shape == (65, 263) and np.allclose(win[:6], first, atol=1e-5)
    assert np.allclose(win[5:], (short.features - mean) / std, atol=1e-5)
    assert MotionWindows(samples, mean, std, mode="dip", text=bank, chunk_len=61).skipped == 1
    mdm62 = MotionWindows(samples, mean, std, mode="mdm", text=bank, max_frames=62)
    b = mdm62.collate([mdm62.item(i, rng) for i in (0, 3)])
    assert b["x0"].shape == (2, 62, 263) and b["mask"].sum(1).tolist() == [62, 60]
    assert torch.all(b["x0"][1, 60:] == 0)
    assert bank.encoded == 3 and sum(len(c) for c in bank.encode.calls) == 3  # each used caption once


def test_plan_shards_are_slices_of_the_global_batch():
    full = plan_batch(3, TRAIN_STREAM, 17, 100, 8)
    shards = plan_batch(3, TRAIN_STREAM, 17, 100, 8, 0, 2) + plan_batch(3, TRAIN_STREAM, 17, 100, 8, 1, 2)
    assert [i for i, _ in full] == [i for i, _ in shards]
    assert [r.random() for _, r in full] == [r.random() for _, r in shards]
    assert [i for i, _ in plan_batch(3, TRAIN_STREAM, 18, 100, 8)] != [i for i, _ in full]


def test_content_balance_weighs_items_by_their_contents_count():
    samples = synthetic_samples(8, length=64)
    mean, std = statistics(samples)
    contents = ["walk"] * 6 + ["kick"] * 2
    data = MotionWindows(samples, mean, std, mode="dip", text=TextBank(HashTextEncoder()), contents=contents)
    assert data.balanced_weights(0.0) is None  # uniform: the batches are the ones drawn before balancing existed
    w = data.balanced_weights(0.5)
    assert w.sum() == pytest.approx(1.0)
    assert w[6] / w[0] == pytest.approx(np.sqrt(3.0))  # per item: count ** -0.5
    full = data.balanced_weights(1.0)
    assert full[:6].sum() == pytest.approx(0.5) and full[6:].sum() == pytest.approx(0.5)  # every content alike
    # a plan drawn with the weights follows them, and is the same for the same step
    picks = np.array([i for s in range(200) for i, _ in plan_batch(0, TRAIN_STREAM, s, 8, 16, weights=full)])
    assert 0.45 < np.mean(picks >= 6) < 0.55
    assert [i for i, _ in plan_batch(0, TRAIN_STREAM, 3, 8, 16, weights=full)] == \
        [i for i, _ in plan_batch(0, TRAIN_STREAM, 3, 8, 16, weights=full)]
    with pytest.raises(TrustmotionError, match="content labels"):
        MotionWindows(samples, mean, std, mode="dip", text=TextBank(HashTextEncoder()), contents=contents[:3])
    unlabelled = MotionWindows(samples, mean, std, mode="dip", text=TextBank(HashTextEncoder()))
    with pytest.raises(TrustmotionError, match="content label"):
        unlabelled.balanced_weights(0.5)
    with pytest.raises(TrustmotionError, match=r"in \[0, 1\]"):
        data.balanced_weights(float("nan"))


@pytest.mark.parametrize("mode,model", [("mdm", MDM_TINY), ("dip", DIP_TINY),
                                        ("dip", {**DIP_TINY, "sentence_token": True})])
def test_tiny_model_overfits_a_tiny_dataset(tmp_path, mode, model):
    ds = dataset(mode)
    config = {"model": model, "diffusion": {"num_steps": 100}}
    cfg = TrainConfig(steps=150, batch_size=8, lr=3e-3, warmup_steps=10, ema_decay=0.9, val_every=150,
                      val_batches=2, ckpt_every=150, progress=False, cond_drop=0.0)
    torch.manual_seed(cfg.seed)
    before = validate(build_model(config), ds, cosine_schedule(100), cfg, 0, 1)
    out = train(config, ds, tmp_path / "run", val_set=ds, cfg=cfg)
    assert out["step"] == 150
    assert out["val_loss"] < 0.3 * before, (before, out["val_loss"])
    log = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert log[-1]["step"] == 150 and "val_loss" in log[-1] and len(log) == 15


def _tensors_equal(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_checkpoint_round_trip_is_bit_exact(tmp_path):
    ds = dataset("dip")
    config = {"model": DIP_TINY, "diffusion": {"num_steps": 100}}
    cfg = TrainConfig(steps=3, batch_size=4, progress=False, ckpt_every=3)
    train(config, ds, tmp_path / "run", cfg=cfg)
    path = latest_checkpoint(tmp_path / "run")
    assert path is not None and path.name == "step_00000003"
    ckpt = load_checkpoint(path)
    model = build_model(config)
    ema = EMA(model, 0.999)
    opt = torch.optim.AdamW(model.parameters())
    assert restore(ckpt, model, ema, opt) == 3
    save_checkpoint(tmp_path / "again", 3, model, ema, opt, ckpt["state"]["config"])
    again = load_checkpoint(latest_checkpoint(tmp_path / "again"))
    for key in ("model", "ema", "optimizer"):
        assert _tensors_equal(ckpt[key], again[key]), key
    assert _tensors_equal(model.state_dict(), ckpt["model"])
    assert ckpt["state"]["optimizer"] == again["state"]["optimizer"]
    # exported fp16 file rebuilds the model from its metadata alone
    exported = export_model(path, tmp_path / "model.safetensors")
    loaded, loaded_cfg = load_model(exported)
    assert loaded_cfg["model"] == ckpt["state"]["config"]["model"]
    for k, v in loaded.state_dict().items():
        assert torch.equal(v, ckpt["ema"][k].half().float()), k
    # leftovers of an interrupted write are ignored
    (tmp_path / "run" / "checkpoints" / ".step_00000004.abc.tmp").mkdir()
    (tmp_path / "run" / "checkpoints" / "step_00000009").mkdir()
    assert latest_checkpoint(tmp_path / "run") == path


class Crash(RuntimeError):
    pass


def test_resume_after_a_crash_continues_identically(tmp_path):
    ds = dataset("dip")  # DIP_TINY has dropout: the torch RNG must be resumed too
    config = {"model": DIP_TINY, "diffusion": {"num_steps": 100}}
    cfg = TrainConfig(steps=12, batch_size=4, lr=1e-3, warmup_steps=3, log_every=1, ckpt_every=4, progress=False)
    straight = train(config, ds, tmp_path / "a", cfg=cfg)

    def crash(step, loss):
        if step == 10:
            raise Crash

    with pytest.raises(Crash):
        train(config, ds, tmp_path / "b", cfg=cfg, on_step=crash)
    assert latest_checkpoint(tmp_path / "b").name == "step_00000008"  # the lost interval: steps 9-10
    resumed = train(config, ds, tmp_path / "b", cfg=cfg)
    assert resumed["step"] == 12
    assert _tensors_equal(straight["model"].state_dict(), resumed["model"].state_dict())
    assert _tensors_equal(straight["ema"].state_dict(), resumed["ema"].state_dict())
    log_a = (tmp_path / "a" / "log.jsonl").read_text().splitlines()
    log_b = (tmp_path / "b" / "log.jsonl").read_text().splitlines()
    strip = lambda lines: [{k: v for k, v in json.loads(x).items() if k != "elapsed_s"} for x in lines]  # noqa: E731
    assert strip(log_a) == strip(log_b) and len(log_b) == 12
    assert len(list((tmp_path / "b" / "checkpoints").glob("step_*"))) == 2  # keep_checkpoints
    with pytest.raises(TrustmotionError, match="content_balance=0; resume it with the same, not 0.5"):
        train(config, ds, tmp_path / "b", cfg=TrainConfig(**{**cfg.__dict__, "steps": 14, "content_balance": 0.5}))
    batch = diffusion_batch(ds, plan_batch(0, TRAIN_STREAM, 0, len(ds), 4), cosine_schedule(100), 0.5)
    assert batch["cond"]["uncond"].dtype == torch.bool and batch["t"].max() < 100


def test_word_drop_hides_words_at_its_rate_keeps_the_other_draws_and_is_kept_on_resume(tmp_path):
    ds = dataset("dip", n=8)
    plan = lambda: plan_batch(0, TRAIN_STREAM, 0, len(ds), 64)  # noqa: E731 - fresh generators each time
    plain = diffusion_batch(ds, plan(), cosine_schedule(100), 0.1)
    dropped = diffusion_batch(ds, plan(), cosine_schedule(100), 0.1, word_drop=0.5)
    assert "words_off" not in plain["cond"]  # no draw without it: the streams of runs before it are unchanged
    assert torch.equal(plain["t"], dropped["t"]) and torch.equal(plain["noise"], dropped["noise"])
    assert torch.equal(plain["cond"]["uncond"], dropped["cond"]["uncond"])
    off = dropped["cond"]["words_off"]
    assert off.dtype == torch.bool and 16 < int(off.sum()) < 48  # 64 draws at 0.5

    cfg = TrainConfig(steps=4, batch_size=4, lr=1e-3, log_every=1, ckpt_every=2, progress=False, word_drop=0.5)
    with pytest.raises(TrustmotionError, match="needs a DiP with the sentence slot"):
        train({"model": DIP_TINY, "diffusion": {"num_steps": 100}}, ds, tmp_path / "a", cfg=cfg)
    slotted = {"model": {**DIP_TINY, "sentence_token": True}, "diffusion": {"num_steps": 100}}
    with pytest.raises(TrustmotionError, match="word_drop must be in"):
        train(slotted, ds, tmp_path / "b", cfg=TrainConfig(**{**cfg.__dict__, "word_drop": float("nan")}))
    assert train(slotted, ds, tmp_path / "c", cfg=cfg)["step"] == 4
    with pytest.raises(TrustmotionError, match="word_drop=0.5; resume it with the same, not 0"):
        train(slotted, ds, tmp_path / "c", cfg=TrainConfig(**{**cfg.__dict__, "steps": 6, "word_drop": 0.0}))


def test_train_timesteps_trains_on_the_steps_a_sampler_of_as_many_visits(tmp_path, monkeypatch):
    from trustmotion.diffusion.schedule import spaced_timesteps
    from trustmotion.train import loop

    seen: list[int] = []
    real = loop.batch_loss

    def spy(model, schedule, batch, per_sample=False):
        seen.extend(schedule.timesteps[batch["t"]].tolist())  # what the network is told the step is
        return real(model, schedule, batch, per_sample)

    monkeypatch.setattr(loop, "batch_loss", spy)
    ds = dataset("dip")
    config = {"model": DIP_TINY, "diffusion": {"num_steps": 100}}
    cfg = TrainConfig(steps=8, batch_size=4, lr=1e-3, log_every=1, ckpt_every=4, val_every=4, progress=False,
                      train_timesteps=5)
    train(config, ds, tmp_path / "a", cfg=cfg)
    assert set(seen) <= set(spaced_timesteps(100, 5)) and len(set(seen)) >= 3
    with pytest.raises(TrustmotionError, match="train_timesteps=5; resume it with the same, not 0"):
        train(config, ds, tmp_path / "a", cfg=TrainConfig(**{**cfg.__dict__, "steps": 10, "train_timesteps": 0}))
    with pytest.raises(TrustmotionError, match=r"train_timesteps must be in \[1, 100\]"):
        train(config, ds, tmp_path / "b", cfg=TrainConfig(**{**cfg.__dict__, "train_timesteps": 101}))


def test_bf16_autocast_training_says_when_the_cpu_only_emulates_it(tmp_path, capsys, monkeypatch):
    from trustmotion import runtime

    monkeypatch.setattr(runtime, "cpu_flags", lambda: frozenset({"avx512f"}))  # no native bf16
    config = {"model": MDM_TINY, "diffusion": {"num_steps": 100}}
    for autocast in (True, False):
        cfg = TrainConfig(steps=1, batch_size=4, val_every=10, ckpt_every=10, progress=False, autocast_bf16=autocast)
        assert train(config, dataset("mdm"), tmp_path / f"run{autocast}", cfg=cfg)["step"] == 1
        err = capsys.readouterr().err
        assert ("--set autocast_bf16=false trains in fp32" in err) == autocast, err


def test_fine_tuning_starts_from_the_weights_of_another_run(tmp_path):
    ds = dataset("dip")
    config = {"model": DIP_TINY, "diffusion": {"num_steps": 100}}
    first = train(config, ds, tmp_path / "a", cfg=TrainConfig(steps=4, batch_size=4, lr=1e-3, progress=False))
    # lr 0: the fine-tuning run's step changes nothing, so its weights are exactly the ones it started from
    tuned = train(config, ds, tmp_path / "b", cfg=TrainConfig(steps=1, batch_size=4, lr=0.0, progress=False,
                                                                  seed=7), init=tmp_path / "a")  # fmt: skip
    assert _tensors_equal(tuned["model"].state_dict(), first["ema"].state_dict())
    scratch = train(config, ds, tmp_path / "c", cfg=TrainConfig(steps=1, batch_size=4, lr=0.0, progress=False,
                                                                    seed=7))  # fmt: skip
    assert not _tensors_equal(scratch["model"].state_dict(), first["ema"].state_dict())
    recorded = json.loads((tmp_path / "b" / "config.json").read_text())["init"]
    assert recorded == {"path": str(tmp_path / "a"), "step": 4, "weights": "ema"}
    # resumed without --init, the run keeps the start it recorded; a scratch run cannot be resumed "from" a model
    more = TrainConfig(steps=2, batch_size=4, lr=0.0, progress=False, seed=7)
    train(config, ds, tmp_path / "b", cfg=more)
    assert json.loads((tmp_path / "b" / "config.json").read_text())["init"] == recorded
    with pytest.raises(TrustmotionError, match="started from scratch"):
        train(config, ds, tmp_path / "c", cfg=more, init=tmp_path / "a")
    other = {"model": {**DIP_TINY, "d_model": 48}, "diffusion": {"num_steps": 100}}
    with pytest.raises(TrustmotionError, match="another config"):
        train(other, ds, tmp_path / "d", cfg=TrainConfig(steps=1, batch_size=4, progress=False), init=tmp_path / "a")
    # a fine-tuning run may add DiP's sentence slot: the old weights carried over, the new projection at zero
    slotted = {"model": {**DIP_TINY, "sentence_token": True}, "diffusion": {"num_steps": 100}}
    grown = train(slotted, ds, tmp_path / "e", cfg=TrainConfig(steps=1, batch_size=4, lr=0.0, progress=False,
                                                                 seed=7), init=tmp_path / "a")  # fmt: skip
    state, start = grown["model"].state_dict(), first["ema"].state_dict()
    assert _tensors_equal({k: state[k] for k in start}, start)
    assert all(torch.all(state[k] == 0) for k in state if k.startswith("sentence."))
    assert json.loads((tmp_path / "e" / "config.json").read_text())["init"]["added"] == \
        ["sentence.bias", "sentence.weight"]


def test_device_cuda_without_an_index_is_this_process_gpu(monkeypatch):
    assert pick_device("cuda") == torch.device("cuda", 0)  # torch.cuda.set_device refuses a device without one
    monkeypatch.setenv("LOCAL_RANK", "1")
    assert pick_device("cuda") == torch.device("cuda", 1) and pick_device("cuda:0") == torch.device("cuda", 0)
    assert pick_device("cpu") == torch.device("cpu")
