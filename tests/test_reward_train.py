"""Reward training: a tiny model learns to retrieve synthetic classes; exact resume; bundle and eval table."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from trustmotion.reward.model import load_reward_model
from trustmotion.reward.retrieval import embed_pairs, eval_pairs, format_table, retrieval_table
from trustmotion.train.reward import train_reward
from trustmotion.train.synthetic import HashTextEncoder

torch.set_num_threads(1)
N_CLASSES = 8


@dataclass
class Item:
    id: str
    features: np.ndarray
    captions: list[str]


def class_data(per_class: int, seed: int) -> tuple[list[Item], list[int]]:
    """Each class: its own sinusoid pattern over the 263 dims; samples differ in length, phase and noise."""
    base = np.random.default_rng(1234)
    freqs = base.uniform(0.05, 0.4, size=(N_CLASSES, 263))
    phases = base.uniform(0, 2 * np.pi, size=(N_CLASSES, 263))
    rng = np.random.default_rng(seed)
    items, labels = [], []
    for c in range(N_CLASSES):
        for k in range(per_class):
            n = int(rng.integers(30, 61))
            t = np.arange(n)[:, None] + rng.uniform(0, 5)
            feats = np.sin(freqs[c] * t + phases[c]) + rng.normal(0, 0.3, size=(n, 263))
            captions = [f"motion of class {c}", f"class {c} move"]
            items.append(Item(f"s{seed}_{c}_{k}", feats.astype(np.float32), captions))
            labels.append(c)
    return items, labels


TINY = {"latent_dim": 32, "layers": 1, "decoder_layers": 1, "heads": 2, "ff_size": 64, "dropout": 0.0,
        "max_frames": 64, "frames_per_token": 2}


def config(steps: int, **train) -> dict:
    return {"model": dict(TINY), "train": {"steps": steps, "batch_size": 16, "lr": 3e-3, "warmup_steps": 10,
                                             "max_frames": 64, "log_every": 5, "ckpt_every": 1000,
                                             "val_every": 1000, "progress": False, **train}}


def test_tiny_model_learns_to_retrieve(tmp_path):
    train, train_labels = class_data(8, seed=0)
    test, test_labels = class_data(4, seed=1)
    enc = HashTextEncoder()
    summary = train_reward(config(80, ema_decay=0.9), train, tmp_path / "run", mean=np.zeros(263), std=np.ones(263),
                           encode=enc.encode, groups=train_labels)
    assert summary["bundle"] is not None
    model, cfg = load_reward_model(summary["bundle"])
    assert cfg["train"]["steps"] == 80 and cfg["model"]["step_aware"] is True
    pairs = eval_pairs(test, np.zeros(263), np.ones(263), groups=test_labels, max_frames=64)
    table = retrieval_table(model, pairs, [0, 300], encode=enc.encode)
    clean = table["levels"][0]["whole_group"]
    # chance for text->motion R@1 with 4 of 32 motions per class is 1/8
    assert clean["t2m_R@1"] >= 0.6, clean
    assert clean["m2t_R@1"] >= 0.6, clean
    assert table["levels"][300]["whole_group"]["t2m_R@1"] > 0.25
    assert "batch32" in table["levels"][0] and "T2M R@10" in format_table(table)
    log = (tmp_path / "run" / "log.jsonl").read_text().splitlines()
    assert len(log) == 16 and '"contrastive"' in log[-1]


def test_resume_is_exact_and_no_step_aware_sees_clean_motion(tmp_path):
    train, labels = class_data(2, seed=3)
    enc = HashTextEncoder()
    kw = {"mean": np.zeros(263), "std": np.ones(263), "encode": enc.encode, "groups": labels}
    full = train_reward(config(8, ckpt_every=3), train, tmp_path / "a", **kw)

    class Crash(Exception):
        pass

    def crash(step, _):
        if step == 5:
            raise Crash

    with pytest.raises(Crash):
        train_reward(config(8, ckpt_every=3), train, tmp_path / "b", on_step=crash, **kw)
    resumed = train_reward(config(8, ckpt_every=3), train, tmp_path / "b", **kw)
    for (k, a), (_, b) in zip(full["model"].state_dict().items(), resumed["model"].state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-6, msg=k)
    logs = [(tmp_path / d / "log.jsonl").read_text() for d in ("a", "b")]
    assert logs[0].count("\n") == logs[1].count("\n") == 2  # steps 5 and 8, no duplicate after resume

    cfg = config(3)
    cfg["model"]["step_aware"] = False
    rm = train_reward(cfg, train, tmp_path / "rm", **kw)
    model, saved = load_reward_model(tmp_path / "rm")
    assert saved["train"]["noise_prob"] == 0.0 and model.timestep is None
    assert '"noisy_frac": 0.0' in (tmp_path / "rm" / "log.jsonl").read_text()
    # a noised and a clean copy embed differently: the eval noise really reaches the motion branch
    pairs = eval_pairs(train, np.zeros(263), np.ones(263), max_frames=64)
    clean, noisy = embed_pairs(rm["ema"], pairs, 0, encode=enc.encode)[1], embed_pairs(rm["ema"], pairs, 900,
                                                                                       encode=enc.encode)[1]
    assert np.abs(clean - noisy).max() > 1e-3


def test_time_budget_stops_with_checkpoint_and_bundle(tmp_path):
    train, labels = class_data(1, seed=5)
    enc = HashTextEncoder()
    kw = {"mean": np.zeros(263), "std": np.ones(263), "encode": enc.encode}
    out = train_reward(config(50, time_budget_s=0.0), train, tmp_path / "r", val_samples=train, **kw)
    assert out["step"] == 1 and out["finished"] is False and out["bundle"] is not None
    assert "val_t0_t2m_R@1" in out["val"]  # validated before stopping
    again = train_reward(config(2), train, tmp_path / "r", **kw)  # resumes at step 1, finishes at 2
    assert again["step"] == 2 and again["finished"] is True


@pytest.mark.parametrize(("flags", "noted"), [(frozenset({"avx512f"}), True), (frozenset({"amx_bf16"}), False)])
def test_bf16_autocast_training_says_when_the_cpu_only_emulates_it(tmp_path, capsys, monkeypatch, flags, noted):
    from trustmotion import runtime

    monkeypatch.setattr(runtime, "cpu_flags", lambda: flags)
    train, _ = class_data(1, seed=5)
    kw = {"mean": np.zeros(263), "std": np.ones(263), "encode": HashTextEncoder().encode}
    train_reward(config(1, autocast_bf16=True), train, tmp_path / "bf16", **kw)
    err = capsys.readouterr().err
    assert ("autocast_bf16: true on this CPU is emulated" in err) == noted
    assert not noted or "autocast_bf16: false trains in fp32" in err
    train_reward(config(1), train, tmp_path / "fp32", **kw)  # fp32 training: nothing to say
    assert "emulated" not in capsys.readouterr().err
