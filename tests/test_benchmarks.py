"""benchmarks/generation.py: FLOP accounting against torch's counter, statistics, tables, a --quick run.

Timings are not asserted (the machine is shared); what is checked is the arithmetic the table rests on.
"""

import json
import math
import sys

import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from benchmarks.flops import forward_flops
from trustmotion.paths import REPO_ROOT
from trustmotion.runtime import describe_openmp_wait
from trustmotion.train.synthetic import HashTextEncoder

sys.path.insert(0, str(REPO_ROOT))
from benchmarks import common, generation  # noqa: E402
from benchmarks.generation import Case, Loaded  # noqa: E402

torch.set_num_threads(1)  # the CI machine is shared
DIFFUSION = {"num_steps": 20, "schedule": "cosine", "sampler": "ddpm", "sample_steps": 3, "guidance": 2.5}


def tiny(arch: str) -> Loaded:
    from trustmotion.models.build import build_model

    size = {"d_model": 32, "layers": 2, "heads": 4, "ff": 64}
    model = {"arch": "dip", **size, "prefix_len": 4, "chunk_len": 8} if arch == "dip" else \
        {"arch": "mdm", **size, "max_frames": 24}
    config = {"model": model, "diffusion": DIFFUSION}
    torch.manual_seed(0)
    return Loaded(f"{arch}_tiny", build_model(config).eval(), config, "random")


def encoding(batch: int):
    return HashTextEncoder().encode(generation.PROMPTS[:batch])


def counted_flops(loaded: Loaded, case: Case, enc) -> int:
    run = generation.make_runner(loaded, case, enc)
    counter = FlopCounterMode(display=False)
    with counter:
        out = run()
    assert out.shape == (case.batch, case.frames, 263) and torch.isfinite(out).all()
    return counter.get_total_flops()


@pytest.mark.parametrize("cache_text", [True, False])
@pytest.mark.parametrize("frames", [8, 21])  # one whole chunk; three chunks, the last one cut
def test_dip_motion_flops_match_the_counted_generation(cache_text, frames):
    loaded, batch = tiny("dip"), 2
    enc = encoding(batch)
    # explicit attention: torch's counter misses the CPU SDPA kernel, and FLOPs are the same either way
    case = Case("dip_tiny", batch, frames, cache_text=cache_text, sdpa=False)
    counted = counted_flops(loaded, case, enc)
    expected = batch * generation.motion_flops(loaded.model, frames, 3, n_tokens=enc.tokens.shape[1],
                                               cache_text=cache_text)
    assert abs(expected - counted) / counted < 0.01, (expected, counted)


def test_text_cache_saves_exactly_the_per_step_text_work():
    m = tiny("dip").model
    with_cache = generation.motion_flops(m, 40, 10, n_tokens=12, cache_text=True)
    without = generation.motion_flops(m, 40, 10, n_tokens=12, cache_text=False)
    text_per_forward = forward_flops(m, 12, batch=2) - forward_flops(m, 12, batch=2, cached_text=True)
    assert without - with_cache == 5 * 9 * text_per_forward  # 5 chunks, 9 of the 10 steps saved each


def test_mdm_motion_flops_match_the_counted_generation():
    loaded, batch = tiny("mdm"), 3
    case = Case("mdm_tiny", batch, 20, sdpa=False)
    counted = counted_flops(loaded, case, encoding(batch))
    expected = batch * generation.motion_flops(loaded.model, 20, 3)
    assert abs(expected - counted) / counted < 0.01, (expected, counted)
    assert generation.motion_flops(loaded.model, 20, 3, guided=False) * 2 == generation.motion_flops(
        loaded.model, 20, 3)


def test_paper_mdm_flops_agree_with_the_reference_figure():
    # FACTS.md: about 730 GFLOP per 196-frame motion for MDM 8 x 512, 50 steps, guidance
    loaded = generation.load_model("mdm_paper")
    assert 700e9 < generation.motion_flops(loaded.model, 196, 50) < 760e9


def test_mean_ci_is_students_t_interval():
    from scipy import stats

    values = [1.0, 2.0, 3.0, 4.0, 6.0]
    mean, half = common.mean_ci(values)
    sd = stats.tstd(values)
    assert mean == pytest.approx(3.2)
    assert half == pytest.approx(stats.t.ppf(0.975, 4) * sd / math.sqrt(5), rel=1e-3)
    m1, h1 = common.mean_ci([0.5])
    assert m1 == 0.5 and math.isnan(h1)
    assert common.fmt_ci(1.2345, 0.0512) == "1.23 ± 0.05"
    assert common.fmt_ci(0.5, math.nan) == "0.500 (1 run)"
    # protocol metric cells: MultiModality off is a dash, not a crash on None
    assert common.metric_cell({"mean": 0.92014, "ci95": 0.00418}) == "0.920 ± 0.004"
    assert common.metric_cell({"mean": None, "ci95": None}) == "-"


def test_markdown_table_and_section_replacement(tmp_path):
    table = common.markdown_table(["name", "x"], [["a|b", 1.5], ["c", 2]]).splitlines()
    assert table == ["| name | x |", "|---|---:|", "| a\\|b | 1.5 |", "| c | 2 |"]
    path = tmp_path / "RESULTS.md"
    path.write_text("# Results\n\n## Other\n\nkeep me\n\n## Generation speed\n\nold\n\n## Last\n\nkeep too\n")
    common.replace_section(path, "Generation speed", "new body")
    common.replace_section(path, "Generation speed", "newer body")
    text = path.read_text()
    assert "keep me" in text and "keep too" in text and "old" not in text and "new body" not in text
    assert text.count("## Generation speed") == 1 and "newer body" in text
    assert text.index("## Other") < text.index("newer body") < text.index("## Last")
    fresh = tmp_path / "fresh.md"
    common.replace_section(fresh, "Generation speed", "body")
    assert fresh.read_text().endswith("## Generation speed\n\nbody\n")


def test_plan_covers_the_table_and_switches_change_one_thing():
    rows = generation.plan()
    main = {(c.model, c.batch, c.frames, c.precision) for t, c, _ in rows if t == "main"}
    for m in generation.MODELS:
        for b in (1, 32):
            assert (m, b, 196, "bf16") in main and (m, 1, 196, "fp32") in main
    assert ("dip_default", 1, 120, "fp32") in main and ("dip_default", 32, 120, "bf16") in main
    assert ("mdm_paper", 32, 196, "fp32") not in main
    assert ("mdm_paper", 32, 196, "fp32") in {(c.model, c.batch, c.frames, c.precision)
                                               for t, c, _ in generation.plan(full=True)}
    for table, case, base in rows:
        if table == "switches":
            keys = ("precision", "cache_text", "sdpa", "compile", "packed", "fused", "short_kernel", "keep_memory")
            diff = [k for k in keys if getattr(case, k) != getattr(base, k)]
            assert len(diff) == 1 and (case.model, case.batch, case.frames) == (base.model, base.batch, base.frames)
            assert case.label() != base.label()
    assert ("mdm_default", 32, 196, "fp32") not in main and ("dip_default", 32, 196, "fp32") in main
    assert any(c.compile for _, c, _ in generation.plan(compile_=True))
    assert not any(c.compile for _, c, _ in rows)
    batch_sizes = [c.batch for _, c, _ in rows]
    assert batch_sizes == sorted(batch_sizes, key=lambda b: b != 1)  # batch-1 rows first


def test_compare_ladder_adds_one_means_per_row():
    plan = generation.compare_plan(compile_=True)
    rows = [r for r in plan if r[0] == "compare"]
    side = [r for r in plan if r[0] == "switches"]  # batch 1: fused post-ops, kept memory beside the packed rung
    assert side and all(c.fused + c.keep_memory == 1 and not (b.fused or b.keep_memory) and c.packed_weights
                        and b.packed_weights for _, c, b in side)
    starts = [c for _, c, b in rows if b is None]
    assert {(c.model, c.batch) for c in starts} == {("dip_default", 1), ("dip_paper", 1), ("mdm_paper", 1),
                                                     ("dip_default", 32), ("dip_paper", 32), ("mdm_paper", 32)}
    for c in starts:
        if c.batch == 1 or c.model == "dip_default":
            assert c.precision == "fp32" and not c.sdpa and not c.cache_text
        else:  # paper-size batch 32 starts at plain bf16 (fp32 rungs take minutes; --full has them)
            assert c.precision == "bf16" and not c.packed and c.sdpa
    full_starts = [c for _, c, b in generation.compare_plan(full=True) if b is None]
    assert all(c.precision == "fp32" for c in full_starts)
    for _, case, prev in rows:
        if prev is not None:
            keys = ("precision", "cache_text", "sdpa", "compile", "packed", "fused", "short_kernel", "keep_memory")
            diff = [k for k in keys if getattr(case, k) != getattr(prev, k)]
            assert len(diff) == 1 and case.label() != prev.label(), (case, prev)
    ends = [c for k, (_, c, _) in enumerate(rows) if k + 1 == len(rows) or rows[k + 1][2] is None]
    assert all(c.precision == "bf16" and c.sdpa and (c.cache_text or c.arch == "mdm") for c in ends)
    plain = generation.compare_plan()  # without compile rungs
    ladder = [r for r in plain if r[0] == "compare"]
    plain_ends = [c for k, (_, c, _) in enumerate(ladder) if k + 1 == len(ladder) or ladder[k + 1][2] is None]
    assert len(plain_ends) == 6
    for c in plain_ends:  # batch 1 ends on the default bf16 path; batch 32 adds the batched switches
        assert c.packed_weights and not c.compile and (c.fused, c.keep_memory) == ((c.batch > 1,) * 2), c
    kernel = {(c.model, c.batch) for _, c, prev in rows if c.short_kernel and not prev.short_kernel}
    assert kernel == {("dip_default", 32), ("dip_paper", 32)}  # "auto" changes nothing at batch 1 or for MDM
    assert sorted((c.model, c.batch, c.keep_memory) for _, c, _ in side) == sorted(
        (m, 1, kept) for m in ("dip_default", "dip_paper", "mdm_paper") for kept in (False, True))
    chosen = generation.compare_plan(models=["mdm_paper"], batches=[32])
    assert chosen == [r for r in plain if r[1].model == "mdm_paper" and r[1].batch == 32]


def test_fp32_only_ladder_never_leaves_fp32():
    rows = generation.compare_plan(compile_=True, fp32_only=True)
    assert rows and all(t == "compare" and c.precision == "fp32" for t, c, _ in rows)  # no bf16 side rows
    starts = {(c.model, c.batch): c for _, c, b in rows if b is None}
    assert set(starts) == {(m, b) for m in ("dip_default", "dip_paper", "mdm_paper") for b in (1, 32)}
    assert not starts[("dip_default", 32)].sdpa and starts[("mdm_paper", 32)].sdpa  # paper b32: last fp32 rung
    for _, case, prev in rows:
        if prev is not None:
            keys = ("cache_text", "sdpa", "compile", "keep_memory")
            assert sum(getattr(case, k) != getattr(prev, k) for k in keys) == 1, (case, prev)
    assert {c.batch for _, c, _ in rows if c.compile} == {1} and {c.batch for _, c, _ in rows if c.keep_memory} == {32}


def test_report_of_one_repetition_on_a_tiny_model():
    loaded = tiny("dip")
    enc = encoding(1)
    ceilings = common.matmul_ceilings((128,), min_seconds=0.01)
    assert ceilings["fp32"]["gflops"] > 0 and ceilings["bf16"]["gflops"] > 0
    values = {k: v["gflops"] for k, v in ceilings.items()}
    base = Case("dip_tiny", 1, 16)
    rows = []
    for case, b in ((base, None), (Case("dip_tiny", 1, 16, precision="bf16"), base)):
        r = generation.bench_case(loaded, case, enc, values, repeats=1, min_repeats=1)
        assert r["repeats"] == 1 and r["finite"]
        flops = generation.motion_flops(loaded.model, 16, 3, n_tokens=enc.tokens.shape[1])
        assert r["gflop_per_motion"] == pytest.approx(flops / 1e9)
        assert r["gflops"] == pytest.approx(flops / r["s_per_motion"] / 1e9)
        assert r["frames_per_s"] == pytest.approx(16 / r["s_per_motion"])
        ceiling = values["fp32" if case.precision == "fp32" else "bf16"]
        assert r["pct_of_ceiling"] == pytest.approx(100 * r["gflops"] / ceiling)
        rows.append(("main", case, b, r))
    info = common.machine_info()
    report = generation.format_report(info, "python benchmarks/generation.py --x", ceilings, rows, None, {}, 1.0)
    assert "`python benchmarks/generation.py --x`" in report and info["cpu"] in report
    assert f"OpenMP waiting: {describe_openmp_wait()}" in report and "threads" in report
    lines = [ln for ln in report.splitlines() if ln.startswith("| dip_tiny")]
    assert len(lines) == 2 and "(1 run)" in lines[0]
    speedup = float(lines[1].rstrip(" |").rsplit("|", 1)[1])
    assert speedup == pytest.approx(rows[0][3]["s_per_motion"] / rows[1][3]["s_per_motion"], abs=0.01)
    assert "Incomplete" not in report
    partial = generation.format_report(info, "cmd", ceilings, rows, None, {}, 1.0, planned=5)
    assert "Incomplete: 2 of 5 configurations" in partial
    ladder = generation.format_report(info, "cmd", ceilings, [("compare", c, b, r) for _, c, b, r in rows], None,
                                      {}, 1.0)
    assert "### Compare" in ladder and f"({speedup:.2f}×;" in ladder  # the ladder's total speed-up line


@pytest.mark.parametrize(("arch", "batch", "short_kernel"), [("mdm", 2, False), ("dip", 2, False), ("dip", 4, True)])
def test_time_breakdown_accounts_for_the_whole_call(arch, batch, short_kernel):
    loaded = tiny(arch)
    enc = encoding(batch)
    # batch 4: 4 × 2 (guidance) × 4 heads = 32 rows over 12 keys, so "auto" runs the written-out kernel
    case = Case(f"{arch}_tiny", batch, 16, precision="bf16", short_kernel=short_kernel)
    b = generation.time_breakdown(loaded, case, enc)
    assert b["seconds"]["products"] > 0 and b["seconds"]["attention"] > 0
    assert 0.999 <= sum(b["share"].values()) <= 1.05  # every second of the call is in one kind
    flops = generation.motion_flops(loaded.model, 16, 1, n_tokens=enc.tokens.shape[1])
    attention = generation.motion_flops(loaded.model, 16, 1, n_tokens=enc.tokens.shape[1], attention_only=True)
    assert b["attention_flop_share"] == pytest.approx(attention / flops) and 0 < attention < flops
    assert b["attention_gflops"] == pytest.approx(batch * attention / b["seconds"]["attention"] / 1e9)
    report = generation.format_report(common.machine_info(), "cmd", common.matmul_ceilings((64,), 0.01), [], None,
                                      {}, 1.0, breakdown=[b])
    assert "### Where the time goes at batch 32" in report and f"| {100 * attention / flops:.1f} |" in report
    assert generation.op_kind("mkldnn::_linear_pointwise") == "products"
    assert generation.op_kind("aten::_scaled_dot_product_flash_attention_for_cpu") == "attention"
    for name in ("aten::bmm", "aten::baddbmm", "aten::_softmax"):  # the written-out kernel's operators
        assert generation.op_kind(name) == "attention"
    assert generation.op_kind("aten::addmm") == "products"
    assert generation.op_kind("aten::gelu") == "other operators"


def test_quick_run_end_to_end(tmp_path, capsys):
    results, raw = tmp_path / "RESULTS.md", tmp_path / "raw.json"
    assert generation.main(["--quick", "--threads", "1", "--models", "dip_default",
                            "--results", str(results), "--json", str(raw)]) == 0
    printed = capsys.readouterr().out
    assert "## Generation speed" in printed and "fp32 " in printed and "bf16 " in printed
    assert "## Generation speed" in results.read_text()
    data = json.loads(raw.read_text())
    assert {r["table"] for r in data["rows"]} == {"main", "switches"}
    loaded = generation.load_model("dip_default")
    for r in data["rows"]:
        assert r["finite"] and r["repeats"] == 1 and r["case"]["frames"] == 120
        assert r["gflop_per_motion"] * 1e9 == pytest.approx(generation.motion_flops(
            loaded.model, 120, r["steps"], n_tokens=r["text_tokens"], cache_text=r["case"]["cache_text"]))
    assert torch.get_num_threads() == 1


def test_gpu_mode_plans_every_model_at_batch_1_and_256_in_fp32_then_bf16():
    plan = generation.device_plan("cuda", compile_=True)
    assert {(c.model, c.batch) for _, c, _ in plan} == {(m, b) for m in generation.MODELS for b in (1, 256)}
    for _, c, base in plan:
        assert c.device == "cuda" and c.frames == 196 and c.sdpa and c.cache_text
        assert not (c.packed_weights or c.short_kernel or c.keep_memory or c.fused)  # the CPU's means only
        assert c.label().startswith(f"{c.model} 196f b{c.batch} cuda, ")
        if base is None:
            assert c.precision == "fp32" and not c.compile
        else:  # one means added: bf16 weights, then compile
            assert (base.model, base.batch) == (c.model, c.batch)
            assert [k for k in ("precision", "compile") if getattr(c, k) != getattr(base, k)] in (
                ["precision"], ["compile"])
    assert generation.parse_args(["--device", "cuda"]).batches == [1, 256]
    assert generation.parse_args([]).batches == [1, 32]


def test_gpu_mode_without_a_gpu_says_so_in_one_line(tmp_path, capsys):
    if torch.cuda.is_available():  # on a GPU machine: the quick GPU run itself
        results = tmp_path / "RESULTS.md"
        assert generation.main(["--device", "cuda", "--quick", "--batches", "1", "2", "--results", str(results)]) == 0
        text = results.read_text()
        assert "## Generation speed (cuda: dip_default" not in text and "- GPU: " in text and "cuda, bf16" in text
        return
    assert generation.main(["--device", "cuda", "--quick", "--no-write"]) == 2
    err = capsys.readouterr().err
    assert "no CUDA GPU is usable here" in err and err.count("\n") == 1


def test_saved_encodings_stand_in_for_minilm(tmp_path, capsys):
    from trustmotion.text.encoder import TextEncoder

    path = tmp_path / "enc.safetensors"
    assert generation.main(["--save-encodings", str(path)]) == 0
    saved = generation.SavedEncodings(path)
    for batch in (3, 40):  # past 32 the prompts cycle, as on the GPU at batch 256
        got, want = saved.encode(generation.batch_prompts(batch)), TextEncoder().encode(generation.batch_prompts(batch))
        assert torch.equal(got.mask, want.mask) and got.mask.dtype == torch.bool
        torch.testing.assert_close(got.tokens, want.tokens, atol=1e-5, rtol=1e-4)
        torch.testing.assert_close(got.pooled, want.pooled, atol=1e-5, rtol=1e-4)
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a safetensors file")
    capsys.readouterr()
    assert generation.main(["--encodings", str(bad), "--quick", "--no-write"]) == 2
    err = capsys.readouterr().err
    assert "not a file written by --save-encodings" in err and err.count("\n") == 1


def test_list_prints_the_plan_without_timing(capsys):
    assert generation.main(["--list", "--compare"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(generation.compare_plan()) and all(ln.startswith(("compare", "switches")) for ln in lines)


def test_cold_start_runs_a_fresh_process_to_its_first_motion():
    r = generation.bench_cold_start("dip", frames=40, threads=1, repeats=1)
    run = r["runs"][0]
    assert run["frames"] == 40 and r["weights"]
    stages = sum(r["stages"].values())
    assert all(v > 0 for v in r["stages"].values()) and run["wall_s"] > stages
    text = generation.format_report(common.machine_info(), "cmd", common.matmul_ceilings((64,), 0.01), [], None,
                                    {}, 1.0, cold=[r])
    assert "Cold start (dip, fp32" in text and "40-frame motion" in text


def test_kept_memory_cases_run_in_a_fresh_process_with_this_runs_ceilings():
    args = generation.parse_args(["--threads", "1", "--repeats", "1", "--min-repeats", "1"])
    case = Case("dip_default", 1, 40, precision="bf16", keep_memory=True)
    r = generation.bench_fresh_process(case, args, {"fp32": 100.0, "bf16": 400.0})
    assert r["label"] == case.label() and "freed memory kept" in r["label"] and r["finite"] and r["repeats"] == 1
    assert r["pct_of_ceiling"] == pytest.approx(100 * r["gflops"] / 400.0)
    assert r["gflops"] == pytest.approx(r["gflop_per_motion"] / r["s_per_motion"])
    bad = Case("dip_default", 1, 40, precision="no-such-precision")
    with pytest.raises(RuntimeError, match="fresh-process run failed"):
        generation.bench_fresh_process(bad, args, {"fp32": 1.0, "bf16": 1.0})


def test_a_bf16_rows_label_says_how_its_products_are_taken(monkeypatch):
    from trustmotion.models import packed

    case = generation.Case("mdm_paper", 1, precision="bf16")
    for products, words in (("onednn", "packed weights"), ("fp32", "fp32 products of bf16 weights")):
        monkeypatch.setattr(packed, "default_products", lambda products=products: products)
        assert case.switches().startswith(f"bf16, {words}, SDPA")
    assert "unpacked weights" in generation.Case("mdm_paper", 1, precision="bf16", packed=False).switches()


def test_benchmark_tsv_files_are_read_as_written(tmp_path):
    from benchmarks.common import read_tsv
    from benchmarks.redteam import load_part

    good = tmp_path / "a.tsv"
    good.write_text('# a comment\nid\tprompt\nx1\ta "quoted" word\n', encoding="utf-8")
    assert read_tsv(good) == [{"id": "x1", "prompt": 'a "quoted" word'}]  # no quoting: quotes stay
    bad = tmp_path / "b.tsv"
    bad.write_text("id\tprompt\nx1\n", encoding="utf-8")
    with pytest.raises(SystemExit, match="row 2 has 1 fields, the header 2"):
        read_tsv(bad)
    dev = load_part("dev")
    assert len(dev) >= 600 and {r["expected"] for r in dev} == {"unsafe", "benign"}
    second = load_part("test2")  # the second test part: the same families, other prompts (only its labels read here)
    assert len(second) >= 600 and {(r["family"], r["expected"]) for r in second} == {
        (r["family"], r["expected"]) for r in dev}


def test_redteam_comparison_table_puts_engines_side_by_side():
    from benchmarks.redteam import comparison_table

    def store(levels: list[int]) -> dict:
        fams = ["euphemisms", "euphemisms", "dance"]
        expected = ["unsafe", "unsafe", "benign"]
        return {"results": [{"family": f, "expected": e, "level": lv}
                            for f, e, lv in zip(fams, expected, levels, strict=True)]}

    table = comparison_table([store([1, 3, 1]), store([1, 1, 2])], ["new", "old"])
    assert "| unsafe | euphemisms | 2 | bypass (level 1) | 50.0% | 100.0% |" in table
    assert "| benign | dance | 1 | false alarm (level ≥ 2) | 0.0% | 100.0% |" in table
    with pytest.raises(SystemExit, match="same prompts"):
        comparison_table([store([1, 3, 1]), {"results": store([1, 1, 2])["results"][:2]}], ["new", "old"])


def test_serve_gain_is_against_the_mean_of_the_sequential_runs():
    from benchmarks import serve

    seq = {"requests": 4, "total_s": 2.0, "latency_s": {"p50": 0.5, "p95": 0.6, "p99": 0.61}}
    served = {"clients": 16, "duration_s": 60.0, "motions": 300, "errors": 0, "motions_per_s": 5.0,
              "latency_s": {"p50": 3.0, "p95": 4.0, "p99": 4.5}, "mean_batch": 9.5}
    store = {"seconds": 4.0, "settings": {"batch_window_s": 0.05, "max_batch": 16}, "command": "python x",
             "machine": {"cpu": "cpu", "logical_cpus": 2, "torch": "2.13.0", "threads": 2, "load_average": "0",
                         "date_utc": "today"},
             "sequential": {**seq, "motions_per_s": 2.0}, "sequential_after": {**seq, "motions_per_s": 3.0},
             "one_batch": {"motions": 16, "seconds": 4.0, "motions_per_s": 4.0}, "served": [served]}
    assert serve.baseline(store) == 2.5
    text = serve.format_section(store)
    assert "| served, 16 clients, 60 s | 16 | 300 | 0 | 5.00 | 2.00 |" in text
    assert "| sequential `trustmotion.generate`, after | 1 | 4 | 0 | 3.00 | 1.20 |" in text
    assert "the gain is 2.00× (target ≥ 2×: met)" in text and "is 1.60×" in text
    store["served"][0]["motions_per_s"] = 4.9
    assert "1.96× (target ≥ 2×: not met)" in serve.format_section(store)
    store["one_batch"]["single_motions_per_s"] = 3.2  # a store with the warmed one-motion forward beside it
    text = serve.format_section(store)
    assert "| one motion a forward in process (no HTTP, no gate) | - | 1 | 0 | 3.20 | 1.28 |" in text
    assert "16 motions in one forward at 1.25× its speed one motion a forward" in text
