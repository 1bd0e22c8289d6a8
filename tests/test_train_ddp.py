"""Two CPU processes under torchrun (DDP, gloo) follow the single-process loss curve.

Run as a script, this file is the torchrun worker: ``python -m torch.distributed.run --standalone
--nproc_per_node 2 tests/test_train_ddp.py RUN_DIR``.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import torch

from trustmotion.train.dataset import MotionWindows, TextBank
from trustmotion.train.loop import TrainConfig, train
from trustmotion.train.synthetic import HashTextEncoder, statistics, synthetic_samples

CONFIG = {"model": {"arch": "mdm", "d_model": 32, "layers": 2, "heads": 2, "ff": 64, "dropout": 0.0,
                    "max_frames": 40, "norm_first": True}, "diffusion": {"num_steps": 100}}
CFG = TrainConfig(steps=8, batch_size=8, lr=2e-3, warmup_steps=2, log_every=1, val_every=4, val_batches=1,
                  ckpt_every=4, progress=False)


def make_dataset():
    samples = synthetic_samples(5, length=40) + synthetic_samples(3, length=23, seed=1)
    for k, s in enumerate(samples):
        s.captions = [f"caption {k}", f"another caption {k}"]
    mean, std = statistics(samples)
    return MotionWindows(samples, mean, std, mode="mdm", text=TextBank(HashTextEncoder()), max_frames=40)


def read_log(run_dir):
    return [json.loads(line) for line in (Path(run_dir) / "log.jsonl").read_text().splitlines()]


def test_two_processes_match_one(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("WORLD_SIZE", None)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           __file__, str(tmp_path / "ddp")]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    torch.set_num_threads(1)
    ds = make_dataset()
    single = train(CONFIG, ds, tmp_path / "one", val_set=ds, cfg=CFG)
    one, two = read_log(tmp_path / "one"), read_log(tmp_path / "ddp")
    assert [r["step"] for r in one] == [r["step"] for r in two] == list(range(1, 9))
    for a, b in zip(one, two, strict=True):
        assert abs(a["loss"] - b["loss"]) <= 1e-4 * max(1.0, abs(a["loss"])), (a, b)
        if "val_loss" in a:
            assert abs(a["val_loss"] - b["val_loss"]) <= 1e-4 * max(1.0, abs(a["val_loss"]))
    assert one[0]["loss"] != one[-1]["loss"]  # it trained
    state = json.loads((tmp_path / "ddp" / "checkpoints" / "step_00000008" / "state.json").read_text())
    assert state["step"] == 8
    # final weights agree too (1e-4: the key biases get zero gradient in theory, so Adam scales their
    # rounding noise up to ~2e-5; every other weight agrees to ~1e-6)
    from trustmotion.models.weights import latest_checkpoint, load_checkpoint

    ddp_weights = load_checkpoint(latest_checkpoint(tmp_path / "ddp"))["model"]
    for k, v in single["model"].state_dict().items():
        assert torch.allclose(v, ddp_weights[k], atol=1e-4), k


if __name__ == "__main__":
    torch.set_num_threads(1)
    ds = make_dataset()
    out = train(CONFIG, ds, sys.argv[1], val_set=ds, cfg=CFG)
    assert out["world_size"] == int(os.environ["WORLD_SIZE"])
    torch.distributed.destroy_process_group()
