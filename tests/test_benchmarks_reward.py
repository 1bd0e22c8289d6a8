"""benchmarks/reward.py on a tiny trained reward model: the table has every model, level and protocol."""

from __future__ import annotations

import json

import pytest
import yaml

from benchmarks import reward as bench
from tests.test_reward_cli import make_corpus
from trustmotion.cli import main
from trustmotion.errors import TrustmotionError


def test_report_lists_models_levels_and_protocols(tmp_path):
    data = tmp_path / "corpus"
    make_corpus(data)
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({
        "model": {"latent_dim": 32, "layers": 1, "decoder_layers": 1, "heads": 2, "ff_size": 64},
        "train": {"batch_size": 8, "ckpt_every": 2, "val_every": 100, "progress": False},
    }))  # fmt: skip
    runs = {}
    for name, extra in (("sa", []), ("rm", ["--no-step-aware"])):
        runs[name] = tmp_path / name
        assert main(["reward", "train", "--data", str(data), "--out", str(runs[name]), "--config", str(cfg),
                     "--threads", "1", "--steps", "2", "--no-val", "--json", *extra]) == 0  # fmt: skip
    out, js = tmp_path / "reward.md", tmp_path / "reward.json"
    assert bench.main(["--model", f"step-aware={runs['sa']}", "--model", f"RM={runs['rm']}", "--data", str(data),
                       "--levels", "0", "300", "--threads", "1", "--out", str(out), "--json", str(js)]) == 0
    text = out.read_text()
    assert "Reproduce: `python benchmarks/reward.py --model step-aware=" in text
    assert "| step-aware | `reward.safetensors` | 2 | yes |" in text
    assert "| RM | `reward.safetensors` | 2 | no |" in text
    rows = [ln for ln in text.splitlines() if ln.startswith("| step-aware | 0 |") or ln.startswith("| RM | 300 |")]
    assert len(rows) == 2 * 2  # whole set and whole set + labels (8 test pairs: no batches of 32)
    result = json.loads(js.read_text())["results"]["RM"]
    assert result["step_aware"] is False and set(result["levels"]) == {"0", "300"}
    for level in result["levels"].values():
        assert 0.0 <= level["whole"]["t2m_R@1"] <= level["whole"]["t2m_R@10"] <= 1.0


def test_model_argument_needs_a_name():
    with pytest.raises(TrustmotionError, match="NAME=PATH"):
        bench.parse_model("runs/reward_sa")
