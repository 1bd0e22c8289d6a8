"""benchmarks/realign_cost.py: the guide's time is measured apart from the rest, per configuration."""

from __future__ import annotations

import torch

from benchmarks import realign_cost as bench
from trustmotion.generation.pipeline import load_generator
from trustmotion.methods.realign import ReAlign, ReAlignConfig


def test_guide_time_is_split_from_the_rest_and_denormals_are_restored():
    gen = load_generator("mdm")
    realign = ReAlign.from_files(config=ReAlignConfig.for_generator("mdm", motion_weight=0.0))
    configs = [(1.0, False, False), (1.0, True, True)]
    times = bench.time_rows(gen, realign, configs, batch=2, frames=8, repeats=2)
    assert list(times) == configs and all(len(v) == 2 for v in times.values())
    assert all(guide == 0.0 for _, guide in times[configs[0]])  # no hook, no guide time
    assert all(0.0 < guide < wall for wall, guide in times[configs[1]])  # the hook runs inside the generation
    assert (torch.tensor([1e-39]) * 1.0).item() != 0.0  # denormals kept again after the flushed run
    table = bench.report(times)
    assert "| CFG 1 | no | 2 |" in table and "| CFG 1 + ReAlign | yes | 2 |" in table
