"""benchmarks/realign.py: the rows of each table and the val selection rule."""

from __future__ import annotations

import pytest

from benchmarks import realign as bench
from trustmotion.errors import TrustmotionError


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


SETTING = {"model": "dip", "generator": "g.safetensors", "precision": "bf16", "split": "test", "n": 588,
           "reps": 20, "seed": 0, "evaluator": "e", "guidance": 7.5}


def _measured(row, setting=SETTING, fid=5.0):
    from dataclasses import asdict

    return {**_result(row.name, 0.8, fid, 0.1), "row": asdict(row), "setting": setting, "seconds": 60.0}


def test_a_row_is_reused_only_in_the_same_setting(tmp_path):
    import json

    t2m, m2m = bench.table5_rows(300.0, 100.0, None, None)[1:3]
    other = {**SETTING, "reps": 2}
    f = tmp_path / "a.json"
    f.write_text(json.dumps({"partial": True, "results": [_measured(t2m), _measured(m2m, other)]}))
    found = bench.load_reusable([f], SETTING)
    assert list(found) == [bench.row_key(_measured(t2m)["row"], SETTING)]
    renamed = {**_measured(t2m)["row"], "name": "another label"}  # the display name is not part of the key
    assert bench.row_key(renamed, SETTING) in found
    later = bench.Row("T2M, step-aware", 300.0, 0.0, None, step_range=(0.5, 1.0))  # other guided steps
    assert bench.row_key(_measured(later)["row"], SETTING) not in found
    (tmp_path / "bad.json").write_text("[1, 2]")
    try:
        bench.load_reusable([tmp_path / "bad.json"], SETTING)
    except bench.TrustmotionError as exc:
        assert "no 'results' list" in str(exc)
    else:
        raise AssertionError("a file without results was accepted")


def test_a_store_keeps_earlier_rows_and_replaces_only_a_remeasured_one():
    base, t2m = bench.table5_rows(300.0, 100.0, None, None)[:2]
    prior = [_measured(base, fid=8.0), _measured(t2m, fid=7.0), _measured(t2m, {**SETTING, "reps": 2}, fid=6.0)]
    merged = bench.merge_results(prior, [_measured(t2m, fid=6.5)])
    assert [(r["row"]["name"], r["setting"]["reps"], r["generated"]["fid"]["mean"]) for r in merged] == [
        ("baseline (no ReAlign)", 20, 8.0), ("T2M, step-aware", 2, 6.0), ("T2M, step-aware", 20, 6.5)]


def test_the_report_lists_missing_rows_and_per_row_threads():
    rows = bench.table5_rows(300.0, 100.0, None, None)
    lane_b = {**_measured(rows[1]), "threads": 2}
    lane_b["row"] = {**lane_b["row"], "name": "old label"}
    done, missing = bench.table_results(rows, [lane_b, {**_measured(rows[0]), "threads": 1}], SETTING)
    assert [r["row"]["name"] for r in done] == ["baseline (no ReAlign)", "T2M, step-aware"]  # table order, names
    text = bench.report("table5", done, "python benchmarks/realign.py table5", {
        "cpu": "x", "logical_cpus": 2, "torch": "2", "threads": 2, "load_average": "0", "date_utc": "now"},
        {"generator": "g", "split": "test", "n": 588, "reps": 20, "evaluator": "e", "seconds": 120}, missing)
    assert "Not run yet (the table is incomplete): M2M, step-aware; T2M + M2M, step-aware." in text
    assert "| s / motion (threads) |" in text and "| 0.100 (1) |" in text and "| 0.100 (2) |" in text
    assert "in order of length" not in text
    info = {"generator": "g", "split": "test", "n": 588, "reps": 20, "evaluator": "e", "seconds": 120,
            "length_sorted": True}  # fmt: skip
    machine = {"cpu": "x", "logical_cpus": 2, "torch": "2", "threads": 2, "load_average": "0", "date_utc": "now"}
    assert "; prompts batched in order of length." in bench.report("table5", done, "cmd", machine, info)


def test_select_names_rows_by_their_guided_steps():
    rows = bench.select_rows([300.0], [0.0], None, [(0.0, 1.0), (0.5, 1.0)])
    assert [r.name for r in rows] == ["no ReAlign", "μ=300, η=0", "μ=300, η=0, steps 0.5:1"]
    assert rows[2].step_range == (0.5, 1.0)


def test_select_at_one_guidance_scale_measures_table6s_rows_on_val():
    from dataclasses import asdict

    rows = bench.select_rows([1000.0], [0.0], None, guidance=1.0)
    assert [r.guidance for r in rows] == [1.0, 1.0]
    cfg1 = bench.table6_rows(1000.0, 0.0, [1.0], None)  # "CFG 1", "CFG 1 + ReAlign"
    assert [bench.row_key(asdict(r), SETTING) for r in rows] == [bench.row_key(asdict(r), SETTING) for r in cfg1]
    default = bench.select_rows([1000.0], [0.0], None)  # the generator's scale: other measurements
    assert not {bench.row_key(asdict(r), SETTING) for r in default} & {bench.row_key(asdict(r), SETTING) for r in rows}
    with pytest.raises(TrustmotionError, match="one --guidance scale"):
        bench.main(["select", "--guidance", "1", "2.5", "--mu", "1000", "--eta", "0"])


def test_the_default_guidance_scale_is_one_measurement_across_tables():
    from dataclasses import asdict

    base = bench.table5_rows(300.0, 100.0, None, None)[0]
    cfg = bench.table6_rows(300.0, 100.0, [2.5, 7.5], None)
    keys = [bench.row_key(asdict(r), SETTING) for r in cfg]
    assert bench.row_key(asdict(base), SETTING) == keys[2]  # "CFG 7.5" is the baseline at the default 7.5
    assert len(set(keys)) == 4
    both = bench.table5_rows(300.0, 100.0, None, None)[3]  # T2M + M2M at the default scale = CFG 7.5 + ReAlign
    assert bench.row_key(asdict(both), SETTING) == keys[3]


def test_the_reproduce_line_measures_the_whole_table():
    argv = ["table5", "--mu", "1000", "--only", "T2M, step-aware", "M2M, step-aware", "--reps", "20",
            "--reuse", "a.json", "b.json", "--report-only", "--json", "a.json"]
    assert bench.whole_table_args(argv) == ["table5", "--mu", "1000", "--reps", "20", "--json", "a.json"]


def test_a_row_stored_in_pieces_resumes_to_the_whole_runs_numbers(tmp_path):
    import types

    import numpy as np
    import torch

    from trustmotion.eval.evaluator import EvaluatorConfig, load_evaluator
    from trustmotion.eval.synthetic import synthetic_samples
    from trustmotion.eval.train_evaluator import TrainConfig, train_evaluator

    torch.set_num_threads(1)

    class Noise:  # a generator object as make_generate calls it
        def generate(self, texts, lengths, seed, guidance=None):
            rng = np.random.default_rng(seed)
            return types.SimpleNamespace(features=[rng.normal(size=(n, 263)).astype(np.float32) for n in lengths])

    path = tmp_path / "ev.safetensors"
    cfg = EvaluatorConfig(text_hidden=16, motion_conv=16, motion_hidden=16, embed_dim=16, dropout=0.0)
    train_evaluator(synthetic_samples(1, 0), synthetic_samples(1, 1), path, cfg,
                    TrainConfig(epochs=1, batch_size=16, threads=1), progress=False)  # fmt: skip
    evaluator = load_evaluator(path)
    samples, row, setting = synthetic_samples(1, 7), bench.Row("baseline (no ReAlign)"), {**SETTING, "reps": 3}
    args = (Noise(), evaluator, samples, 3, 0, None)
    whole = bench.run_rows([row], *args, progress=False, setting=setting)[0]
    assert whole["per_rep"]["reps"] == [0, 1, 2] and bench.is_complete(whole)

    class Stop(Exception):
        pass

    stored = []

    def stop_after_first_piece(done):
        stored.append(done[-1])
        raise Stop  # the run is killed after storing its first piece

    try:
        bench.run_rows([row], *args, progress=False, setting=setting, chunk_reps=1, on_row=stop_after_first_piece)
    except Stop:
        pass
    piece = stored[-1]
    assert bench.reps_done(piece) == 1 and not bench.is_complete(piece)
    assert bench.progress_note(piece, 3) == " (1 of 3 repetitions stored)"
    key = bench.row_key(piece["row"], setting)
    resumed = bench.run_rows([row], *args, progress=False, setting=setting, chunk_reps=2, started={key: piece})[0]
    assert resumed["per_rep"]["reps"] == [0, 1, 2] and bench.is_complete(resumed)
    assert resumed["generated"] == whole["generated"] and resumed["real"] == whole["real"]
    here = bench.piece_machine()
    assert resumed["machines"] == [{**here, "reps": 1}, {**here, "reps": 2}]  # one record per piece
    old_piece = {k: v for k, v in piece.items() if k != "machines"}  # stored before machines were recorded
    again = bench.run_rows([row], *args, progress=False, setting=setting, chunk_reps=2, started={key: old_piece})[0]
    assert again["machines"] == [{**bench.UNRECORDED, "reps": 1}, {**here, "reps": 2}]
    assert bench.is_complete(_measured(row))  # a row stored whole (no per-repetition record) is complete


def test_the_report_names_the_machines_of_rows_measured_on_several():
    rows = bench.table6_rows(1000.0, 0.0, [1.0, 2.5], None)
    amx = {"cpu": "Xeon A", "bf16": "native"}
    ice = {"cpu": "Xeon B", "bf16": "emulated"}
    machine = {"cpu": "x", "logical_cpus": 2, "torch": "2", "threads": 2, "load_average": "0", "date_utc": "now"}
    info = {"generator": "g", "split": "test", "n": 588, "reps": 20, "evaluator": "e", "seconds": 120}
    old = _measured(rows[0])  # stored before machines were recorded
    one = {**_measured(rows[1]), "machines": [{**ice, "reps": 5}, {**ice, "reps": 15}]}
    mixed = {**_measured(rows[2]), "machines": [{**ice, "reps": 5}, {**amx, "reps": 15}]}
    assert bench.machine_labels([old, one, mixed]) == (
        ["A", "B", "B 5 + C 15"], ["A: not recorded", "B: Xeon B, bf16 emulated", "C: Xeon A, bf16 native"])
    text = bench.report("table6", [old, one, mixed], "cmd", machine, info)
    assert "| s / motion (machine) |" in text and "| 0.100 (B 5 + C 15) |" in text
    assert "Machines of the s / motion column: A: not recorded; B: Xeon B, bf16 emulated; C: Xeon A" in text
    # one machine for every row (or none recorded): the report's Machine line covers them, no labels
    assert bench.machine_labels([one, {**mixed, "machines": [{**ice, "reps": 20}]}]) == ([], [])
    assert bench.machine_labels([old, _measured(rows[3])]) == ([], [])
    assert "Machines of" not in bench.report("table6", [one], "cmd", machine, info)


def test_a_piece_records_how_its_bf16_products_were_taken(monkeypatch):
    from trustmotion import runtime

    monkeypatch.setattr(runtime, "native_bf16", lambda device: False)
    assert bench.piece_machine(products="fp32")["bf16"] == "as fp32 products"
    assert bench.piece_machine(products="onednn")["bf16"] == "emulated"
    assert bench.piece_machine()["bf16"] == "emulated"
    monkeypatch.setattr(runtime, "native_bf16", lambda device: True)
    assert bench.piece_machine(products="onednn")["bf16"] == "native"
    ice = {"cpu": "Xeon B", "bf16": "emulated", "reps": 2}
    fast = {"cpu": "Xeon B", "bf16": "as fp32 products", "reps": 18}
    row = {**_measured(bench.table6_rows(1000.0, 0.0, [7.5], None)[0]), "machines": [ice, fast]}
    assert bench.machine_labels([row, _measured(bench.table6_rows(1000.0, 0.0, [1.0], None)[0])]) == (
        ["A 2 + B 18", "C"], ["A: Xeon B, bf16 emulated", "B: Xeon B, bf16 as fp32 products", "C: not recorded"])
