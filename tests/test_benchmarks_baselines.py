"""benchmarks/baselines.py: the baseline table and the issue's targets from evaluate JSON results."""

from __future__ import annotations

import json

from benchmarks import baselines


def _metric(m, c=0.01):
    return {"mean": m, "ci95": c}


def _result(r3, fid):
    keys = ("r_precision_top1", "r_precision_top2", "r_precision_top3", "fid", "mm_dist", "diversity")
    real = {k: _metric(v) for k, v in zip(keys, (0.8, 0.95, 1.0, 0.0, 2.0, 9.0), strict=True)}
    real["multimodality"] = {"mean": None, "ci95": None}
    gen = {k: _metric(v) for k, v in zip(keys, (0.5, 0.7, r3, fid, 5.0, 9.0), strict=True)}
    gen["multimodality"] = _metric(1.0)
    config = {"generator": "g.safetensors", "seconds_per_rep": 12.0, "split": "test", "data": "d", "n_samples": 50,
              "reps": 20, "evaluator": "e.safetensors", "mm_reps_used": 2, "mm_texts": 100, "mm_generations": 30,
              "deviations": ["a deviation"]}  # fmt: skip
    return {"rows": {"real": real, "generated": gen}, "fid_real_train_vs_test": 2.0, "config": config}


def test_targets_and_verdicts(tmp_path):
    text = baselines.report({"A": _result(0.9, 5.0), "B": _result(0.8, 7.0)}, "`cmd`")
    assert "R@3 ≥ 0.85 × real R@3 = 0.850; FID ≤ 3 × FID(real train, real test) = 6.00" in text
    assert "- A: R@3 0.900 vs target ≥ 0.850 (met); FID 5.00 vs target ≤ 6.00 (met)." in text
    assert "- B: R@3 0.800 vs target ≥ 0.850 (missed); FID 7.00 vs target ≤ 6.00 (missed by 1.2×)." in text
    assert "| A: g.safetensors | 0.500 ± 0.010 | 0.700 ± 0.010 | 0.900 ± 0.010 | 5.000 ± 0.010" in text
    assert "- a deviation" in text and "first 2 repetitions" in text


def test_main_writes_the_section(tmp_path):
    path = tmp_path / "a.json"
    path.write_text(json.dumps(_result(0.9, 5.0)))
    out = tmp_path / "RESULTS.md"
    out.write_text("# Benchmark results\n\n## Other\n\nkept\n")
    assert baselines.main(["--result", f"A={path}", "--results", str(out)]) == 0
    text = out.read_text()
    assert "## Other\n\nkept" in text and "## Generator baselines" in text


def test_overlap_says_which_metrics_moved(tmp_path):
    a, b = _result(0.90, 5.00), _result(0.915, 5.01)  # R@3 and FID within the intervals
    b["rows"]["generated"]["mm_dist"] = _metric(5.5)  # 0.5 apart with half-widths 0.01 + 0.01
    lines = baselines.overlap_lines({"fp32": a, "bf16": b})
    assert lines[0] == "Quality check (fp32 vs bf16): Outside each other's intervals: MM-Dist."
    assert "- R@3: fp32 0.900 ± 0.010, bf16 0.915 ± 0.010: |Δ| 0.015 ≤ 0.020 (sum of the half-widths): " \
           "intervals overlap." in lines
    pa, pb = tmp_path / "a.json", tmp_path / "b.json"
    pa.write_text(json.dumps(a))
    pb.write_text(json.dumps(_result(0.90, 5.0)))
    out = tmp_path / "RESULTS.md"
    assert baselines.main(["--result", f"fp32={pa}", "--result", f"bf16={pb}", "--overlap", "--section", "Q",
                           "--results", str(out)]) == 0
    text = out.read_text()
    assert "## Q" in text and "All metrics within each other's 95% intervals." in text
