"""`trustmotion reward train/eval` end to end on a tiny HumanML3D-layout folder (real MiniLM captions)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from trustmotion.cli import main
from trustmotion.data.humanml3d import Caption, write_captions, write_ids

CAPTIONS = ["a person walks forward", "someone waves the right hand", "a person runs in a circle",
            "a person bows", "a man jumps up and down", "somebody kicks with the left leg"]


def make_corpus(root):
    rng = np.random.default_rng(0)
    (root / "new_joint_vecs").mkdir(parents=True)
    (root / "texts").mkdir()
    ids, labels = [], {}
    for k in range(40):
        sid = f"{k:06d}"
        c = k % len(CAPTIONS)
        np.save(root / "new_joint_vecs" / f"{sid}.npy", rng.normal(c, 1.0, size=(int(rng.integers(40, 90)), 263))
                .astype(np.float32))
        write_captions(root / "texts" / f"{sid}.txt", [Caption(CAPTIONS[c]), Caption(CAPTIONS[c] + " slowly")])
        labels[sid] = {"content": f"c{c}", "style": "normal"}
        ids.append(sid)
    write_ids(root / "train.txt", ids[:24])
    write_ids(root / "val.txt", ids[24:32])
    write_ids(root / "test.txt", ids[32:])
    np.save(root / "Mean.npy", np.full(263, 2.5, np.float32))
    np.save(root / "Std.npy", np.full(263, 2.0, np.float32))
    (root / "labels.json").write_text(json.dumps(labels))


def test_train_then_eval(tmp_path, capsys):
    data = tmp_path / "corpus"
    make_corpus(data)
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({
        "model": {"latent_dim": 32, "layers": 1, "decoder_layers": 1, "heads": 2, "ff_size": 64},
        "train": {"batch_size": 8, "ckpt_every": 2, "val_every": 3, "val_samples": 8, "val_noise_levels": [0, 100],
                  "progress": False},
    }))
    out = tmp_path / "run"
    args = ["reward", "train", "--data", str(data), "--out", str(out), "--config", str(cfg), "--threads", "1"]
    assert main(args + ["--steps", "3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["step"] == 3 and summary["bundle"].endswith("reward.safetensors")
    log = [json.loads(ln) for ln in (out / "log.jsonl").read_text().splitlines()]
    assert any("val_t100_t2m_R@1" in r for r in log)
    # resume to more steps: continues from step 3
    assert main(args + ["--steps", "4", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["step"] == 4
    config = json.loads((out / "config.json").read_text())
    assert config["data"]["label_groups"] is True and config["train"]["steps"] == 4

    assert main(["reward", "eval", "--ckpt", str(out), "--data", str(data), "--noise-levels", "0", "500",
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n"] == 8 and set(result["levels"]) == {"0", "500"}
    row = result["levels"]["0"]
    assert set(row) == {"whole", "whole_group"}  # 8 pairs: too few for batches of 32
    assert 0.0 <= row["whole"]["t2m_R@1"] <= row["whole"]["t2m_R@10"] == 1.0
    assert main(["reward", "eval", "--ckpt", str(out / "reward.safetensors"), "--data", str(data)]) == 0
    assert "T2M R@1" in capsys.readouterr().out


@pytest.mark.parametrize("extra", [["--noise-levels", "1000"], ["--split", "nope"]])
def test_eval_errors_are_one_line(tmp_path, capsys, extra):
    data = tmp_path / "corpus"
    make_corpus(data)
    from trustmotion.reward.model import RewardConfig, RewardModel, save_reward_model

    ckpt = save_reward_model(RewardModel(RewardConfig(latent_dim=32, layers=1, decoder_layers=1, heads=2, ff_size=64),
                                         np.zeros(263).tolist(), np.ones(263).tolist()), tmp_path / "r.safetensors")
    assert main(["reward", "eval", "--ckpt", str(ckpt), "--data", str(data), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
