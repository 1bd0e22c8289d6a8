"""`trustmotion evaluator train` and `trustmotion evaluate` on a synthetic HumanML3D-layout folder."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

from trustmotion.cli import main
from trustmotion.eval.synthetic import write_synthetic_corpus

TINY_YAML = """
model: {text_hidden: 32, motion_conv: 32, motion_hidden: 32, embed_dim: 32, dropout: 0.0}
train: {epochs: 2, batch_size: 16, lr: 0.003, threads: 1}
group_by: [content, style]
"""


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus")
    return write_synthetic_corpus(root, {"train": 2, "val": 1, "test": 2})


@pytest.fixture(scope="module")
def checkpoint(corpus, tmp_path_factory):
    cfg = tmp_path_factory.mktemp("cfg") / "tiny.yaml"
    cfg.write_text(TINY_YAML)
    out = corpus.parent / "ev.safetensors"
    assert main(["evaluator", "train", "--data", str(corpus), "--out", str(out), "--config", str(cfg),
                 "--json"]) == 0  # fmt: skip
    return out


def test_train_evaluator_writes_checkpoint_recipe_and_log(checkpoint, capsys):
    side = json.loads(checkpoint.with_suffix(".json").read_text())
    assert side["config"]["text_hidden"] == 32 and side["group_by"] == ["content", "style"]
    assert side["training"]["epochs"] == 2 and side["command"].startswith("trustmotion")
    log = (checkpoint.with_suffix(".run") / "log.jsonl").read_text().splitlines()  # the engine's run folder
    assert len(log) == 2 and "val_top3" in json.loads(log[0]) and "val_group_top1" in json.loads(log[0])
    assert (checkpoint.with_suffix(".run") / "best.json").is_file()


def test_train_evaluator_refuses_to_overwrite_and_bad_config(checkpoint, corpus, tmp_path, capsys):
    assert main(["evaluator", "train", "--data", str(corpus), "--out", str(checkpoint)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    # --overwrite trains again (other settings are fine: the old run folder is started over), into a copy here
    copy = tmp_path / "again.safetensors"
    shutil.copy(checkpoint, copy)
    shutil.copytree(checkpoint.with_suffix(".run"), copy.with_suffix(".run"))
    tiny = tmp_path / "tiny.yaml"
    tiny.write_text(TINY_YAML)
    assert main(["evaluator", "train", "--data", str(corpus), "--out", str(copy), "--config", str(tiny),
                 "--epochs", "1", "--overwrite"]) == 0  # fmt: skip
    log = (copy.with_suffix(".run") / "log.jsonl").read_text().splitlines()
    assert len(log) == 1 and json.loads(copy.with_suffix(".json").read_text())["training"]["epochs"] == 1
    assert main(["evaluator", "train", "--data", str(corpus), "--out", str(tmp_path / "z.safetensors"),
                 "--epochs", "0"]) == 2
    assert "epochs must be at least 1" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("model: {no_such_key: 1}\n")
    rc = main(["evaluator", "train", "--data", str(corpus), "--out", str(tmp_path / "x.safetensors"),
               "--config", str(bad)])  # fmt: skip
    assert rc == 2 and "no_such_key" in capsys.readouterr().err


def test_bare_eval_group_prints_help(capsys):
    assert main(["evaluator"]) == 2
    out = capsys.readouterr().out
    assert re.search(r"train\s+train the T2M-style evaluator", out) and "train-content" in out


def test_evaluate_with_a_missing_generator_says_so(checkpoint, corpus, tmp_path, capsys):
    rc = main(["evaluate", "--data", str(corpus), "--evaluator", str(checkpoint), "--reps", "1",
               "--model", str(tmp_path / "nope.safetensors")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "model not found" in err and err.count("\n") == 1


def test_evaluate_with_a_plugged_generator(checkpoint, corpus, monkeypatch, tmp_path, capsys):
    import trustmotion.cli.generator_options as options

    calls = {}

    def evaluation_generator(args):
        calls["guidance"] = args.guidance
        calls["model"] = args.model

        def generate(texts, lengths, seed):
            rng = np.random.default_rng(seed)
            return [rng.normal(size=(n, 263)).astype(np.float32) for n in lengths]

        generate.description = "noise"
        return generate

    monkeypatch.setattr(options, "evaluation_generator", evaluation_generator)
    out = tmp_path / "res.json"
    rc = main(["evaluate", "--data", str(corpus), "--evaluator", str(checkpoint), "--reps", "2",
               "--where", "unsafe=true", "--mm-texts", "3", "--mm-generations", "10", "--guidance", "4",
               "--json", str(out)])  # fmt: skip
    assert rc == 0 and calls == {"guidance": 4.0, "model": "dip"}
    printed = capsys.readouterr().out
    assert "Generated" in printed and "Real" in printed
    res = json.loads(out.read_text())
    assert res["config"]["n_samples"] == 16 and res["config"]["where"] == "unsafe=true"  # kick: 8 captions × 2
    assert res["config"]["generator"] == "noise" and res["fid_real_train_vs_test"] is not None
    assert res["rows"]["generated"]["multimodality"]["mean"] > 0


def test_evaluate_sort_lengths_batches_prompts_by_length(checkpoint, corpus, monkeypatch, tmp_path, capsys):
    import trustmotion.cli.generator_options as options

    seen: list[list[int]] = []

    def evaluation_generator(args):
        def generate(texts, lengths, seed):
            seen.append(list(lengths))
            return [np.zeros((n, 263), np.float32) + len(t) for t, n in zip(texts, lengths, strict=True)]

        return generate

    monkeypatch.setattr(options, "evaluation_generator", evaluation_generator)
    out = tmp_path / "sorted.json"
    rc = main(["evaluate", "--data", str(corpus), "--evaluator", str(checkpoint), "--reps", "1", "--batch", "8",
               "--no-multimodality", "--no-train-fid", "--sort-lengths", "--json", str(out)])  # fmt: skip
    assert rc == 0 and json.loads(out.read_text())["config"]["length_sorted"] is True
    flat = [n for call in seen for n in call]
    assert len(seen) > 1 and all(len(c) <= 8 for c in seen) and flat == sorted(flat) and len(set(flat)) > 1


def _noise_generator(calls: list | None = None):
    def evaluation_generator(args):
        def generate(texts, lengths, seed):
            if calls is not None:
                calls.append(len(texts))
            rng = np.random.default_rng(seed)
            return [rng.normal(size=(n, 263)).astype(np.float32) for n in lengths]

        generate.description = "noise"
        return generate

    return evaluation_generator


def test_evaluate_default_is_a_quick_protocol_and_says_so(checkpoint, corpus, monkeypatch, tmp_path, capsys):
    """The default finishes in minutes (one repetition, MultiModality over fewer texts, length-sorted batches),
    stated in the output; --paper is the full protocol (20 repetitions, MultiModality over 100 texts in each)."""
    import trustmotion.cli.generator_options as options
    from trustmotion.cli.evaluate import PAPER, QUICK

    monkeypatch.setattr(options, "evaluation_generator", _noise_generator())
    out = tmp_path / "quick.json"
    assert main(["evaluate", "--data", str(corpus), "--evaluator", str(checkpoint), "--mm-generations", "10",
                 "--json", str(out)]) == 0  # fmt: skip
    cap = capsys.readouterr()
    cfg = json.loads(out.read_text())["config"]
    assert (cfg["reps"], cfg["mm_reps_used"], cfg["mm_texts"], cfg["length_sorted"], cfg["protocol"]) == (
        QUICK["reps"], QUICK["mm_reps"], QUICK["mm_texts"], True, "quick")
    assert "quick protocol (1 repetition, MultiModality (10 texts x 10 generations) in every repetition, " \
           "length-sorted batches); --paper runs" in cap.out
    out2 = tmp_path / "paper.json"
    assert main(["evaluate", "--data", str(corpus), "--evaluator", str(checkpoint), "--paper", "--mm-texts", "2",
                 "--mm-generations", "10", "--no-train-fid", "--json", str(out2)]) == 0  # fmt: skip
    cfg = json.loads(out2.read_text())["config"]
    assert (cfg["reps"], cfg["mm_reps_used"], cfg["length_sorted"], cfg["protocol"]) == (
        PAPER["reps"], PAPER["reps"], False, "paper")
    assert "quick protocol" not in capsys.readouterr().out


def test_evaluate_progress_counts_motions_and_one_repetition_has_no_interval(checkpoint, corpus, monkeypatch,
                                                                             tmp_path, capsys):  # fmt: skip
    import trustmotion.cli.generator_options as options

    calls: list[int] = []
    monkeypatch.setattr(options, "evaluation_generator", _noise_generator(calls))
    out = tmp_path / "one.json"
    assert main(["evaluate", "--data", str(corpus), "--evaluator", str(checkpoint), "--reps", "1", "--mm-texts", "3",
                 "--mm-generations", "10", "--no-train-fid", "--json", str(out)]) == 0  # fmt: skip
    cap = capsys.readouterr()
    res = json.loads(out.read_text())
    total = sum(calls)  # every motion generated, the protocol's and MultiModality's
    assert total == res["config"]["n_samples"] + 3 * 10
    assert f"{total}/{total}" in cap.err and "motion" in cap.err  # the bar counts motions, not repetitions
    assert "±" not in cap.out and "one repetition: no intervals" in cap.out
    rows = res["rows"]
    assert rows["generated"]["fid"]["mean"] > 0 and rows["generated"]["fid"]["ci95"] is None


def test_evaluate_refuses_an_existing_json_before_generating(checkpoint, corpus, monkeypatch, tmp_path, capsys):
    import trustmotion.cli.generator_options as options

    calls: list[int] = []
    monkeypatch.setattr(options, "evaluation_generator", _noise_generator(calls))
    out = tmp_path / "kept.json"
    out.write_text("earlier result")
    rc = main(["evaluate", "--data", str(corpus), "--evaluator", str(checkpoint), "--reps", "1", "--json", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "(pass --overwrite to replace it, or another --json path)" in err
    assert calls == [] and out.read_text() == "earlier result"
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    rc = main(["evaluate", "--data", str(corpus), "--evaluator", str(checkpoint), "--reps", "1", "--json",
               str(blocker / "r.json")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "afile is a file, not a folder" in err and "--overwrite" not in err and calls == []


def test_train_content_judge_from_the_corpus_labels(corpus, tmp_path, capsys):
    from trustmotion.eval.content import load_content_judge

    out = tmp_path / "content.safetensors"
    argv = ["evaluator", "train-content", "--data", str(corpus), "--out", str(out), "--threads", "1", "--json",
            "--set", "steps=12", "val_every=6", "ckpt_every=6", "hidden=16", "layers=2", "progress=false"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    judge = load_content_judge(out)
    assert summary["contents"] == len(judge.labels) > 1 and summary["best_step"] in (6, 12)
    assert json.loads(out.with_suffix(".json").read_text())["command"].startswith("trustmotion evaluator")
    assert main(argv) == 2 and "--overwrite" in capsys.readouterr().err
    assert main([*argv[:5], str(tmp_path / "y.safetensors"), "--set", "no_such=1"]) == 2
    assert "unknown option 'no_such'" in capsys.readouterr().err
