"""The training engine: a run killed with SIGKILL between two checkpoints resumes from the last complete one and
ends exactly where an uninterrupted run ends (the lost steps re-run, their log lines not doubled); a frozen copy
never trains. Both the generator's and the reward model's trainers are killed and resumed (the evaluator's:
tests/test_train_evaluator_resume.py)."""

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

from trustmotion.models.weights import latest_checkpoint
from trustmotion.train.engine import FitConfig, frozen_copy, lr_at

RUNS = {
    "generator": """
import sys, time, torch
sys.path.insert(0, sys.argv[2])
from tests.test_train_loop import DIP_TINY, dataset
from trustmotion.train.loop import TrainConfig, train
torch.set_num_threads(1)
cfg = TrainConfig(steps=30, batch_size=4, lr=1e-3, warmup_steps=3, log_every=1, val_every=1000, ckpt_every=4,
                  progress=False, ema_decay=0.9)
slow = float(sys.argv[3])
s = train({"model": dict(DIP_TINY), "diffusion": {"num_steps": 100}, "train": {}}, dataset("dip"), sys.argv[1],
          cfg=cfg, on_step=lambda step, loss: time.sleep(slow))
from safetensors.torch import save_file
save_file({k: v.contiguous() for k, v in s["ema"].state_dict().items()}, sys.argv[1] + "/final_ema.safetensors")
""",
    "reward": """
import sys, time, numpy as np, torch
sys.path.insert(0, sys.argv[2])
from tests.test_reward_train import class_data, config
from trustmotion.train.reward import train_reward
from trustmotion.train.synthetic import HashTextEncoder
torch.set_num_threads(1)
items, labels = class_data(2, seed=3)
slow = float(sys.argv[3])
s = train_reward(config(30, log_every=1, ckpt_every=4, ema_decay=0.9), items, sys.argv[1], mean=np.zeros(263),
                 std=np.ones(263), encode=HashTextEncoder().encode, groups=labels,
                 on_step=lambda step, terms: time.sleep(slow))
from safetensors.torch import save_file
save_file({k: v.contiguous() for k, v in s["ema"].state_dict().items()}, sys.argv[1] + "/final_ema.safetensors")
""",
}


def _start(trainer: str, run: Path, slow: float) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-c", RUNS[trainer], str(run), str(Path(__file__).resolve().parents[1]),
                             str(slow)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip


@pytest.mark.parametrize("trainer", sorted(RUNS))
def test_sigkill_mid_run_resumes_to_the_uninterrupted_result(tmp_path, trainer):
    whole = _start(trainer, tmp_path / "whole", 0.0)
    killed = _start(trainer, tmp_path / "killed", 0.15)
    log = tmp_path / "killed" / "log.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline:  # kill without warning two steps past the checkpoint of step 8
        steps = [json.loads(ln)["step"] for ln in log.read_text().splitlines()] if log.is_file() else []
        if steps and steps[-1] >= 10:
            break
        time.sleep(0.02)
    killed.send_signal(signal.SIGKILL)
    killed.wait(30)
    assert killed.returncode == -signal.SIGKILL
    logged = [json.loads(ln)["step"] for ln in log.read_text().splitlines()]
    stopped_at = int(latest_checkpoint(tmp_path / "killed").name.split("_")[-1])
    assert stopped_at == 8 and logged[-1] > stopped_at  # steps past the checkpoint were done, then lost
    assert whole.wait(180) == 0, whole.stderr.read().decode()[-2000:]
    resumed = _start(trainer, tmp_path / "killed", 0.0)
    assert resumed.wait(180) == 0, resumed.stderr.read().decode()[-2000:]
    a = load_file(tmp_path / "whole" / "final_ema.safetensors")
    b = load_file(tmp_path / "killed" / "final_ema.safetensors")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    logs = [[json.loads(ln) for ln in (tmp_path / r / "log.jsonl").read_text().splitlines()]
            for r in ("whole", "killed")]
    assert [r["step"] for r in logs[1]] == list(range(1, 31))  # the steps after the checkpoint were re-run once
    assert [r["loss"] for r in logs[0]] == [r["loss"] for r in logs[1]]


def test_warm_up_and_a_frozen_copy():
    cfg = FitConfig(lr=1.0, warmup_steps=4)
    assert [lr_at(cfg, s) for s in range(5)] == [0.25, 0.5, 0.75, 1.0, 1.0]
    net = torch.nn.Linear(3, 2)
    ref = frozen_copy(net)
    assert not ref.training and not any(p.requires_grad for p in ref.parameters())
    with torch.no_grad():
        net.weight.add_(1.0)
    assert not torch.equal(net.weight, ref.weight)  # a copy, not a view


def test_a_refused_resume_leaves_the_run_as_it_was(tmp_path):
    """Resuming a reward run with another model config is refused before anything in the run folder changes."""
    import numpy as np

    from tests.test_reward_train import class_data, config
    from trustmotion.errors import TrustmotionError
    from trustmotion.train.reward import train_reward
    from trustmotion.train.synthetic import HashTextEncoder

    train, _ = class_data(2, seed=0)
    kw = {"mean": np.zeros(263), "std": np.ones(263), "encode": HashTextEncoder().encode}
    train_reward(config(2), train, tmp_path / "run", **kw)
    before = {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir() if p.is_file()}
    other = config(2)
    other["model"]["latent_dim"] = 48
    with pytest.raises(TrustmotionError, match="another model config"):
        train_reward(other, train, tmp_path / "run", **kw)
    after = {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir() if p.is_file()}
    assert after == before


def test_best_selection_counts_only_scheduled_validations_across_sittings(tmp_path):
    """A run in one-step sittings (each ends with an extra validation) selects and stops as one sitting does."""
    from trustmotion.train.engine import FitConfig, fit

    def run(folder: Path, budget: float | None):
        def once():
            torch.manual_seed(0)
            model = torch.nn.Linear(2, 1)
            x = torch.arange(8.0).reshape(4, 2)
            seen = {"step": 0}

            def loss_fn(net, step):
                seen["step"] = step + 1
                return {"loss": (net(x) - step % 3).pow(2).mean()}

            cfg = FitConfig(steps=40, lr=1e-2, val_every=4, ckpt_every=4, log_every=1, progress=False, patience=2,
                            time_budget_s=budget)  # fmt: skip
            return fit(model, loss_fn, folder, cfg, config={"toy": 1}, select=lambda v: v["score"],
                       validate=lambda m: {"score": -abs(seen["step"] - 4)})  # fmt: skip

        result = once()
        for _ in range(60):  # sittings until the run is done
            if result.stopped_early or result.step >= 40:
                break
            result = once()
        return result

    whole, sittings = run(tmp_path / "whole", None), run(tmp_path / "sittings", 0.0)
    assert whole.best["step"] == 4 and whole.stopped_early and whole.step == 12
    assert (sittings.best["step"], sittings.step, sittings.stopped_early) == (4, 12, True)
    assert all(torch.equal(whole.best_state[k], sittings.best_state[k]) for k in whole.best_state)
    assert [p.name for p in (tmp_path / "sittings").glob("best_step_*")] == ["best_step_00000004.safetensors"]


def test_patience_without_a_selection_is_refused(tmp_path):
    from trustmotion.errors import TrustmotionError
    from trustmotion.train.engine import FitConfig, fit

    with pytest.raises(TrustmotionError, match="patience needs a best-checkpoint selection"):
        fit(torch.nn.Linear(2, 1), lambda net, step: {"loss": net.weight.sum()}, tmp_path, FitConfig(patience=2),
            config={})  # fmt: skip
