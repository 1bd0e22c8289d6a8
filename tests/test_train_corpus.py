"""The training entry point on a tiny HumanML3D-layout folder (the corpus loader's real format)."""

import json

import numpy as np
import torch

from trustmotion.cli.train import main
from trustmotion.train.loop import build_corpus_datasets
from trustmotion.train.synthetic import HashTextEncoder, synthetic_samples

torch.set_num_threads(1)


def write_corpus(root):
    (root / "new_joint_vecs").mkdir(parents=True)
    (root / "texts").mkdir()
    samples = synthetic_samples(6, length=70)
    for k, s in enumerate(samples):
        np.save(root / "new_joint_vecs" / f"{s.id}.npy", s.features)
        (root / "texts" / f"{s.id}.txt").write_text(f"a person does move {k}#a/DET person/NOUN#0.0#0.0\n")
    (root / "train.txt").write_text("".join(f"{s.id}\n" for s in samples[:4]))
    (root / "val.txt").write_text("".join(f"{s.id}\n" for s in samples[4:]))
    allf = np.concatenate([s.features for s in samples])
    np.save(root / "Mean.npy", allf.mean(0).astype(np.float32))
    np.save(root / "Std.npy", allf.std(0).astype(np.float32) + 1e-3)
    return samples


def test_corpus_datasets_follow_the_config(tmp_path):
    samples = write_corpus(tmp_path / "corpus")
    config = {"model": {"arch": "dip", "d_model": 16, "layers": 1, "heads": 2, "ff": 32}}
    train_set, val_set = build_corpus_datasets(config, tmp_path / "corpus", encode=HashTextEncoder())
    assert len(train_set) == 4 and len(val_set) == 2 and train_set.mode == "dip"
    mean = np.load(tmp_path / "corpus" / "Mean.npy")
    std = np.load(tmp_path / "corpus" / "Std.npy")
    assert np.allclose(train_set.items[0][1], (samples[0].features - mean) / std, atol=1e-5)
    assert train_set.items[0][2] == ["a person does move 0"]


def test_main_trains_and_resumes_from_a_yaml_config(tmp_path, monkeypatch, capsys):
    write_corpus(tmp_path / "corpus")
    cfg_path = tmp_path / "tiny.yaml"
    cfg_path.write_text(
        "model: {arch: mdm, d_model: 16, layers: 1, heads: 2, ff: 32, max_frames: 64, norm_first: true}\n"
        "diffusion: {num_steps: 50}\n"
        "train: {steps: 4, batch_size: 4, ckpt_every: 2, val_every: 2, val_batches: 1, log_every: 1,"
        " progress: false}\n"
    )
    import trustmotion.text.encoder as encoder_module

    monkeypatch.setattr(encoder_module, "load_text_encoder", lambda: HashTextEncoder(), raising=False)
    args = ["--config", str(cfg_path), "--data", str(tmp_path / "corpus"), "--out", str(tmp_path / "run")]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["step"] == 4 and summary["val_loss"] is not None
    assert main(args + ["--set", "steps=6"]) == 0
    log = [json.loads(x) for x in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [1, 2, 3, 4, 5, 6]
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["train"]["steps"] == 6 and saved["model"]["arch"] == "mdm"
