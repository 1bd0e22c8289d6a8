"""The evaluator trainer runs through the training engine: a run killed with SIGKILL mid-epoch resumes from its
last epoch's checkpoint to exactly the weights of an uninterrupted run (the running random generator's state
travels in the checkpoints); an early-stopped run started again trains no further; another run's folder is
refused."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from trustmotion.errors import TrustmotionError
from trustmotion.eval.synthetic import synthetic_samples
from trustmotion.eval.train_evaluator import TrainConfig, train_evaluator
from trustmotion.models.weights import latest_checkpoint

RUN = """
import sys, time, dataclasses, torch
sys.path.insert(0, sys.argv[2])
from tests.test_eval_evaluator import TINY
import trustmotion.eval.train_evaluator as te
from trustmotion.eval.synthetic import synthetic_samples
slow, engine_fit = float(sys.argv[3]), te.fit

def slow_fit(*args, **kwargs):  # a pause after every step, so a kill lands between two checkpoints
    def hook(done, terms):
        time.sleep(slow)
    return engine_fit(*args, on_step=hook, **kwargs)

te.fit = slow_fit
cfg = te.TrainConfig(epochs=6, lr=2e-3, batch_size=16, seed=1, threads=1, patience=0)
te.train_evaluator(synthetic_samples(4, 0), synthetic_samples(1, 1), sys.argv[1] + "/ev.safetensors",
                   dataclasses.replace(TINY, dropout=0.2), cfg, run_dir=sys.argv[1] + "/run", progress=False)
"""
PER_EPOCH = 128 // 16  # synthetic_samples(4): 128 samples


def _start(out: Path, slow: float) -> subprocess.Popen:
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-c", RUN, str(out), str(Path(__file__).resolve().parents[1]),
                             str(slow)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip


def _epochs(log: Path) -> list[int]:
    return [json.loads(ln)["epoch"] for ln in log.read_text().splitlines()] if log.is_file() else []


def test_sigkill_mid_epoch_resumes_to_the_uninterrupted_weights(tmp_path):
    whole = _start(tmp_path / "whole", 0.0)
    killed = _start(tmp_path / "killed", 0.1)
    log = tmp_path / "killed" / "run" / "log.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and 2 not in _epochs(log):
        time.sleep(0.02)
    time.sleep(0.35)  # a few steps into epoch 3
    killed.send_signal(signal.SIGKILL)
    killed.wait(30)
    assert killed.returncode == -signal.SIGKILL
    assert latest_checkpoint(tmp_path / "killed" / "run").name == f"step_{2 * PER_EPOCH:08d}"
    assert not (tmp_path / "killed" / "ev.safetensors").exists()
    assert whole.wait(180) == 0, whole.stderr.read().decode()[-2000:]
    resumed = _start(tmp_path / "killed", 0.0)
    assert resumed.wait(180) == 0, resumed.stderr.read().decode()[-2000:]
    a, b = load_file(tmp_path / "whole" / "ev.safetensors"), load_file(tmp_path / "killed" / "ev.safetensors")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert _epochs(log) == list(range(1, 7))  # epoch 3 re-run once, not logged twice
    rows = [[json.loads(ln) for ln in (tmp_path / r / "run" / "log.jsonl").read_text().splitlines()]
            for r in ("whole", "killed")]
    assert [r["epoch_loss"] for r in rows[0]] == [r["epoch_loss"] for r in rows[1]]


def test_an_early_stopped_run_started_again_trains_no_further(tmp_path):
    from tests.test_eval_evaluator import TINY

    train, val = synthetic_samples(4, 0), synthetic_samples(1, 1)
    cfg = TrainConfig(epochs=40, lr=3e-3, batch_size=16, seed=0, threads=1, patience=2)
    first = train_evaluator(train, val, tmp_path / "a.safetensors", TINY, cfg, run_dir=tmp_path / "run",
                            progress=False)  # fmt: skip
    assert first["stopped_early"] and first["epochs_run"] < 40
    assert first["epochs_run"] - first["best_epoch"] == 2  # the patience, counted in validations
    again = train_evaluator(train, val, tmp_path / "b.safetensors", TINY, cfg, run_dir=tmp_path / "run",
                            progress=False)  # fmt: skip
    assert again["epochs_run"] == first["epochs_run"] and again["best"] == first["best"]
    a, b = load_file(tmp_path / "a.safetensors"), load_file(tmp_path / "b.safetensors")
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(TrustmotionError, match="another evaluator run"):
        train_evaluator(train, val, tmp_path / "c.safetensors", TINY, TrainConfig(epochs=40, lr=1e-3, batch_size=16),
                        run_dir=tmp_path / "run", progress=False)  # fmt: skip
    assert not (tmp_path / "c.safetensors").exists()
