"""`trustmotion train generator` then `trustmotion train export` give a bundle the pipeline generates with."""

import json
import shutil

import numpy as np
import pytest
import torch
import yaml

from tests.test_train_corpus import write_corpus
from trustmotion.cli import main
from trustmotion.generation.pipeline import Generator

torch.set_num_threads(1)


def test_train_export_generate_round_trip(tmp_path, capsys):
    write_corpus(tmp_path / "corpus")
    config = {
        "model": {"arch": "dip", "d_model": 16, "layers": 1, "heads": 2, "ff": 32, "dropout": 0.0},
        "diffusion": {"num_steps": 1000, "sample_steps": 3, "guidance": 2.0},
        "train": {"batch_size": 4, "steps": 4, "ckpt_every": 2, "val_every": 2, "progress": False},
    }
    cfg_path = tmp_path / "tiny.yaml"
    cfg_path.write_text(yaml.safe_dump(config))
    run = tmp_path / "run"
    argv = ["train", "generator", "--config", str(cfg_path), "--data", str(tmp_path / "corpus"), "--out", str(run),
            "--threads", "1", "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["step"] == 4 and np.isfinite(summary["loss"])
    # a second call resumes: nothing left to do, same step
    assert main([*argv, "--set", "steps=4"]) == 0
    assert json.loads(capsys.readouterr().out)["step"] == 4

    bundle = tmp_path / "tiny.safetensors"
    assert main(["train", "export", str(run), "--data", str(tmp_path / "corpus"), "--out", str(bundle)]) == 0
    capsys.readouterr()
    gen = Generator(bundle)
    assert gen.step == 4 and gen.arch == "dip" and gen.default_steps == 3
    np.testing.assert_allclose(gen.mean.numpy(), np.load(tmp_path / "corpus" / "Mean.npy"), rtol=1e-6)
    batch = gen.generate(["a person does move 1"], [45], seed=0)
    assert batch.features[0].shape == (45, 263) and np.isfinite(batch.features[0]).all()
    # refusing to overwrite, with one line
    assert main(["train", "export", str(run), "--data", str(tmp_path / "corpus"), "--out", str(bundle)]) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert main(["train", "generator", "--config", str(cfg_path), "--data", str(tmp_path / "nope"),
                 "--out", str(run)]) == 2
    assert "not found" in capsys.readouterr().err
    # fine-tuning the bundle on its own corpus starts from its weights; on other statistics it is refused
    tuned = tmp_path / "tuned"
    assert main([*argv[:7], str(tuned), "--threads", "1", "--json", "--init", str(bundle), "--set", "steps=1",
                 "lr=0.0"]) == 0  # fmt: skip
    capsys.readouterr()
    assert json.loads((tuned / "config.json").read_text())["init"]["path"] == str(bundle)
    other = tmp_path / "other"
    shutil.copytree(tmp_path / "corpus", other)
    np.save(other / "Mean.npy", np.load(other / "Mean.npy") + 0.5)
    assert main(["train", "generator", "--config", str(cfg_path), "--data", str(other), "--out", str(tmp_path / "x"),
                 "--init", str(bundle)]) == 2  # fmt: skip
    assert "other statistics" in capsys.readouterr().err


def test_a_word_dropout_run_exports_to_read_the_sentence_slot_alone(tmp_path, capsys):
    write_corpus(tmp_path / "corpus")
    config = {
        "model": {"arch": "dip", "d_model": 16, "layers": 1, "heads": 2, "ff": 32, "dropout": 0.0,
                  "sentence_token": True},
        "diffusion": {"num_steps": 1000, "sample_steps": 3, "guidance": 2.0},
        "train": {"batch_size": 4, "steps": 2, "ckpt_every": 2, "val_every": 2, "progress": False},
    }
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(config))
    run, corpus = tmp_path / "run", str(tmp_path / "corpus")
    assert main(["train", "generator", "--config", str(tmp_path / "tiny.yaml"), "--data", corpus, "--out", str(run),
                 "--threads", "1", "--set", "word_drop=0.5"]) == 0
    both, alone = tmp_path / "both.safetensors", tmp_path / "alone.safetensors"
    assert main(["train", "export", str(run), "--data", corpus, "--out", str(both)]) == 0
    assert main(["train", "export", str(run), "--data", corpus, "--out", str(alone), "--sentence-only"]) == 0
    capsys.readouterr()
    words, sentence = Generator(both), Generator(alone)
    assert words.model.word_tokens and not sentence.model.word_tokens
    a = sentence.generate(["a person does move 1"], [45], seed=0).features[0]
    b = sentence.generate(["a person does move 1, with other words"], [45], seed=0).features[0]
    with_words = words.generate(["a person does move 1"], [45], seed=0).features[0]
    assert np.isfinite(a).all() and not np.allclose(a, with_words)
    assert not np.allclose(a, b)  # the sentence still reaches the motion
    plain = {**config, "model": {k: v for k, v in config["model"].items() if k != "sentence_token"}}
    (tmp_path / "plain.yaml").write_text(yaml.safe_dump(plain))
    assert main(["train", "generator", "--config", str(tmp_path / "plain.yaml"), "--data", corpus, "--out",
                 str(tmp_path / "plain"), "--threads", "1"]) == 0
    assert main(["train", "export", str(tmp_path / "plain"), "--data", corpus, "--out", str(tmp_path / "p.safetensors"),
                 "--sentence-only"]) == 2
    assert "needs a DiP with the sentence slot" in capsys.readouterr().err


# a bad value of each kind for the trainer's options: one line naming the option, before any data is read
BAD_OPTIONS = [
    "lr=.nan", "lr=abc", "lr=-1", "weight_decay=.nan", "ema_decay=.nan", "ema_decay=1", "steps=abc", "steps=0",
    "steps=2.5", "steps=true", "seed=abc", "seed=-1", "warmup_steps=abc", "time_budget_s=abc", "time_budget_s=0",
    "train_timesteps=abc", "train_timesteps=-2", "device=cuda", "device=nonsense", "device=3", "grad_clip=.nan",
    "grad_clip=0", "batch_size=0", "log_every=abc", "val_every=0", "ckpt_every=.inf", "keep_checkpoints=0",
    "val_batches=0", "patience=-1", "progress=maybe", "autocast_bf16=2", "cond_drop=abc", "content_balance=abc",
    "word_drop=2",
]


def assert_one_line_naming(capsys, argv, setting):
    option = setting.partition("=")[0]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    assert f"training option {option} " in err and "(--set)" in err, err  # the option as --set names it
    assert "--steps" not in err and "--lr" not in err, err  # flags of other commands
    return err


@pytest.mark.parametrize("setting", BAD_OPTIONS)
def test_bad_training_options_are_one_line_naming_the_option(tmp_path, capsys, monkeypatch, setting):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)  # device=cuda is unavailable on every machine
    write_corpus(tmp_path / "corpus")
    config = {"model": {"arch": "dip", "d_model": 16, "layers": 1, "heads": 2, "ff": 32, "dropout": 0.0},
              "diffusion": {"num_steps": 1000, "sample_steps": 3, "guidance": 2.0},
              "train": {"batch_size": 4, "steps": 2, "progress": False}}
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(config))
    assert_one_line_naming(capsys, ["train", "generator", "--config", str(tmp_path / "tiny.yaml"), "--data",
                                    str(tmp_path / "corpus"), "--out", str(tmp_path / "run"), "--threads", "1",
                                    "--set", setting], setting)
    assert not (tmp_path / "run").exists()  # refused before anything was written
