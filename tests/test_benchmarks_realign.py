"""benchmarks/realign.py: the rows of each table and the val selection rule."""

from __future__ import annotations

from benchmarks import realign as bench


def test_table5_has_the_paper_ablation_rows():
    rows = bench.table5_rows(30.0, 20.0, "sa.safetensors", "rm.safetensors")
    assert [r.name for r in rows] == ["baseline (no ReAlign)", "T2M, step-aware", "M2M, step-aware",
                                      "T2M + M2M, step-aware", "T2M, RM (no step awareness)",
                                      "M2M, RM (no step awareness)", "T2M + M2M, RM (no step awareness)"]
    assert not rows[0].guided
    assert (rows[1].text_weight, rows[1].motion_weight) == (30.0, 0.0)
    assert (rows[2].text_weight, rows[2].motion_weight) == (0.0, 20.0)
    assert rows[6].reward == "rm.safetensors" and rows[3].reward == "sa.safetensors"
    assert len(bench.table5_rows(30.0, 20.0, None, None)) == 4  # no RM reward given: its rows are left out


def test_table6_pairs_every_guidance_scale():
    rows = bench.table6_rows(10.0, 0.0, [1.0, 2.5], None)
    assert [(r.guidance, r.guided) for r in rows] == [(1.0, False), (1.0, True), (2.5, False), (2.5, True)]


def test_select_grid_skips_the_duplicate_unguided_row():
    rows = bench.select_rows([0.0, 10.0], [0.0, 5.0], None)
    assert [r.name for r in rows] == ["no ReAlign", "μ=0, η=5", "μ=10, η=0", "μ=10, η=5"]


def _result(name, r3, fid, fid_ci, mm=3.0):
    m = lambda v, c=0.01: {"mean": v, "ci95": c}  # noqa: E731
    gen = {"r_precision_top1": m(r3 - 0.2), "r_precision_top2": m(r3 - 0.1), "r_precision_top3": m(r3),
           "fid": m(fid, fid_ci), "mm_dist": m(mm), "diversity": m(9.0)}
    return {"row": {"name": name}, "generated": gen, "real": gen, "s_per_motion": 0.1}


def test_choose_takes_the_best_r3_whose_fid_is_not_worse():
    results = [_result("none", 0.80, 5.0, 0.5), _result("mild", 0.83, 5.4, 0.3),
               _result("hacked", 0.95, 9.0, 0.5), _result("worse", 0.70, 4.0, 0.2)]
    assert bench.choose(results)["row"]["name"] == "mild"  # 5.4 - 0.3 <= 5.0 + 0.5; "hacked" is excluded
    text = bench.report("select", results, "python benchmarks/realign.py select", {
        "cpu": "x", "logical_cpus": 2, "torch": "2", "threads": 2, "load_average": "0", "date_utc": "now"},
        {"generator": "g", "split": "val", "n": 10, "reps": 3, "evaluator": "e", "seconds": 60})
    assert "**mild**" in text and "| hacked | 0.750 ± 0.010 | 0.850 ± 0.010 | 0.950 ± 0.010 | 9.000 ± 0.500" in text
