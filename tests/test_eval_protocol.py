"""The evaluation protocol end to end on synthetic data, with oracle, noise and broken generators."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from trustmotion.errors import TrustmotionError
from trustmotion.eval.evaluator import EvaluatorConfig
from trustmotion.eval.protocol import (
    METRICS,
    ProtocolConfig,
    format_table,
    parse_where,
    run_protocol,
    select_samples,
    summarise,
    write_result,
)
from trustmotion.eval.sampling import crop_window
from trustmotion.eval.synthetic import synthetic_samples
from trustmotion.eval.train_evaluator import TrainConfig, train_evaluator

TINY = EvaluatorConfig(text_hidden=32, motion_conv=32, motion_hidden=32, embed_dim=32, dropout=0.0)
SMALL = dict(reps=3, mm_texts=6, mm_generations=10, mm_times=5, diversity_times=50)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    torch.set_num_threads(1)
    from trustmotion.eval.evaluator import load_evaluator

    path = tmp_path_factory.mktemp("ev") / "tiny.safetensors"
    train_evaluator(synthetic_samples(4, 0), synthetic_samples(1, 1), path, TINY,
                    TrainConfig(epochs=30, lr=3e-3, batch_size=16, threads=1), progress=False)  # fmt: skip
    return load_evaluator(path)


@pytest.fixture(scope="module")
def test_set():
    return synthetic_samples(2, seed=7)  # 64 samples, two per caption


def oracle(samples):
    """Returns a real clip with the prompt's caption, cut to the length: a perfect generator."""
    by_caption = {}
    for s in samples:
        by_caption.setdefault(s.captions[0], []).append(s.features)

    def generate(texts, lengths, seed):
        rng = np.random.default_rng(seed)
        out = []
        for t, n in zip(texts, lengths, strict=True):
            clips = by_caption[t]
            f = clips[int(rng.integers(len(clips)))]
            out.append(f[:n] if len(f) >= n else np.concatenate([f, np.repeat(f[-1:], n - len(f), 0)]))
        return out

    return generate


def noise(texts, lengths, seed):
    rng = np.random.default_rng(seed)
    return [rng.normal(size=(n, 263)).astype(np.float32) for n in lengths]


def test_crop_window_rules():
    rng = np.random.default_rng(0)
    seen = set()
    for n in (40, 57, 120, 196, 199):
        for _ in range(50):
            start, length = crop_window(n, rng)
            assert length % 4 == 0 and length <= min(n, 196) and start + length <= n
            seen.add((n, length))
    assert (199, 196) in seen and (199, 192) in seen  # the one-unit-shorter coin happens


def test_protocol_result_shape_and_oracle_vs_noise(trained, test_set):
    train = synthetic_samples(2, seed=3)
    good = run_protocol(trained, test_set, oracle(test_set), ProtocolConfig(**SMALL), train_samples=train,
                        info={"split": "test"}, progress=False)  # fmt: skip
    bad = run_protocol(trained, test_set, noise, ProtocolConfig(**SMALL), progress=False)
    assert set(good) == {"rows", "fid_real_train_vs_test", "config", "per_rep"}
    assert good["per_rep"]["reps"] == [0, 1, 2] and len(good["per_rep"]["generated"]["fid"]) == 3
    for result in (good, bad):
        for row in ("real", "generated"):
            assert set(result["rows"][row]) == set(METRICS)
            for k in METRICS:
                assert set(result["rows"][row][k]) == {"mean", "ci95"}
    real, gen, noisy = good["rows"]["real"], good["rows"]["generated"], bad["rows"]["generated"]
    assert real["multimodality"] == {"mean": None, "ci95": None}
    assert real["r_precision_top3"]["mean"] > 0.6  # far above the 3/32 chance on separable data
    assert gen["r_precision_top3"]["mean"] > 0.6 and noisy["r_precision_top3"]["mean"] < 0.25
    assert gen["fid"]["mean"] < 0.2 * noisy["fid"]["mean"]
    assert real["fid"]["mean"] <= gen["fid"]["mean"] + 1.0
    assert good["fid_real_train_vs_test"] is not None and good["fid_real_train_vs_test"] < noisy["fid"]["mean"]
    assert 0 <= gen["multimodality"]["mean"] < noisy["multimodality"]["mean"]
    cfg = good["config"]
    assert cfg["reps"] == 3 and cfg["n_samples"] == 64 and cfg["split"] == "test"
    assert cfg["generated_length_mismatches"] == 0 and cfg["deviations"]
    table = format_table(good)
    assert "Real" in table and "Generated" in table and f"{real['fid']['mean']:.3f}" in table


def test_protocol_is_deterministic_and_passes_ground_truth_lengths(trained, test_set):
    seen = []

    def recording(texts, lengths, seed):
        seen.append((list(texts), list(lengths), seed))
        return noise(texts, lengths, seed)

    cfg = ProtocolConfig(reps=2, multimodality=False, diversity_times=50)
    a = run_protocol(trained, test_set, recording, cfg, progress=False)
    first = list(seen)
    b = run_protocol(trained, test_set, recording, cfg, progress=False)
    assert a["rows"] == b["rows"] and seen[len(first):] == first
    by_caption = {s.captions[0] for s in test_set}
    for texts, lengths, _ in first:
        assert all(t in by_caption for t in texts)
        assert all(n % 4 == 0 and 36 <= n <= 120 for n in lengths)  # 40 frames, one unit shorter: 36
    assert first[0][2] != first[1][2]  # each repetition has its own generator seed
    c = run_protocol(trained, test_set, noise, ProtocolConfig(reps=2, seed=1, multimodality=False,
                                                              diversity_times=50), progress=False)  # fmt: skip
    assert c["rows"]["generated"]["fid"] != a["rows"]["generated"]["fid"]


def test_multimodality_zero_for_a_deterministic_generator(trained, test_set):
    gen = oracle(test_set[::2])  # one clip per caption
    fixed = lambda texts, lengths, seed: gen(texts, lengths, 0)  # noqa: E731 - ignores the seed
    r = run_protocol(trained, test_set[::2], fixed, ProtocolConfig(**SMALL), progress=False)
    assert r["rows"]["generated"]["multimodality"]["mean"] == pytest.approx(0.0, abs=1e-5)


def test_small_sets_cap_pool_and_pairs(trained, test_set):
    r = run_protocol(trained, test_set[:20], noise, ProtocolConfig(reps=1, multimodality=False), progress=False)
    cfg = r["config"]
    assert cfg["pool_used"] == 20 and cfg["diversity_times_used"] == 20
    assert any("pool of 20" in d for d in cfg["deviations"])
    only_real = run_protocol(trained, test_set, None, ProtocolConfig(reps=1), progress=False)
    assert set(only_real["rows"]) == {"real"}


def test_broken_generators_give_clear_errors(trained, test_set):
    with pytest.raises(TrustmotionError, match="returned"):
        run_protocol(trained, test_set, lambda t, n, s: noise(t, n, s)[:-1], ProtocolConfig(reps=1),
                     progress=False)  # fmt: skip
    with pytest.raises(TrustmotionError, match="NaN"):
        run_protocol(trained, test_set, lambda t, n, s: [np.full((k, 263), np.nan) for k in n],
                     ProtocolConfig(reps=1), progress=False)  # fmt: skip
    with pytest.raises(TrustmotionError, match="shape"):
        run_protocol(trained, test_set, lambda t, n, s: [np.zeros((k, 22, 3)) for k in n],
                     ProtocolConfig(reps=1), progress=False)  # fmt: skip


def test_subset_selection(test_set):
    labels = {s.id: {"unsafe": "kick" in s.captions[0], "content": s.captions[0].split()[2]} for s in test_set}
    unsafe = select_samples(test_set, where="unsafe=true", labels=labels)
    assert unsafe and all("kick" in s.captions[0] for s in unsafe) and len(unsafe) == 16
    assert len(select_samples(test_set, where="unsafe=false,content=walks", labels=labels)) == 16
    ids = [test_set[0].id, test_set[5].id]
    assert [s.id for s in select_samples(test_set, ids=ids)] == ids
    assert parse_where("unsafe=true,style=old") == [("unsafe", True), ("style", "old")]
    with pytest.raises(TrustmotionError):
        select_samples(test_set, ids=["nope"])
    with pytest.raises(TrustmotionError):
        select_samples(test_set, where="unsafe=true", labels={})
    with pytest.raises(TrustmotionError):
        parse_where("unsafe")


def test_write_result_is_json(tmp_path, trained, test_set):
    r = run_protocol(trained, test_set, noise, ProtocolConfig(reps=1, multimodality=False), progress=False)
    back = json.loads(write_result(r, tmp_path / "r.json").read_text())
    assert back["rows"]["generated"]["fid"]["mean"] == pytest.approx(r["rows"]["generated"]["fid"]["mean"])


def test_mm_reps_limits_multimodality_to_the_first_repetitions(trained, test_set):
    calls: list[int] = []

    def counting(texts, lengths, seed):
        calls.append(len(texts))
        return noise(texts, lengths, seed)

    cfg = ProtocolConfig(**{**SMALL, "mm_reps": 1})
    r = run_protocol(trained, test_set, counting, cfg, progress=False)
    # 3 repetitions of the whole set plus one repetition of 6 texts x 10 generations
    assert sum(calls) == 3 * len(test_set) + 6 * 10
    assert r["config"]["mm_reps_used"] == 1
    assert any("first 1 of 3 repetitions" in d for d in r["config"]["deviations"])
    mm = r["rows"]["generated"]["multimodality"]
    assert mm["mean"] > 0 and mm["ci95"] is None  # one repetition: no interval
    with pytest.raises(TrustmotionError, match="mm_reps must be at least 1"):
        run_protocol(trained, test_set, noise, ProtocolConfig(**{**SMALL, "mm_reps": 0}), progress=False)


def test_length_sorted_batches_return_motions_in_prompt_order(trained, test_set):
    gen = oracle(test_set[::2])  # one clip per caption: a motion depends on its prompt and length only
    calls = {False: [], True: []}

    def make(sort):
        def generate(texts, lengths, seed):
            calls[sort].append(list(zip(texts, lengths, strict=True)))
            return gen(texts, lengths, 0)

        return generate

    cfg = dict(reps=2, multimodality=False, diversity_times=50, generate_batch=16)
    plain = run_protocol(trained, test_set, make(False), ProtocolConfig(**cfg), progress=False)
    done = run_protocol(trained, test_set, make(True), ProtocolConfig(**cfg, length_sorted=True), progress=False)
    # a motion put back at the wrong index would change R-precision, FID and MM-Dist
    assert done["rows"] == plain["rows"] and done["config"]["length_sorted"] is True
    per_rep = len(test_set) // 16
    for rep in range(2):
        plain_rep = calls[False][rep * per_rep : (rep + 1) * per_rep]
        sorted_rep = calls[True][rep * per_rep : (rep + 1) * per_rep]
        assert sorted(sum(sorted_rep, [])) == sorted(sum(plain_rep, []))  # the same prompts, reordered
        flat = [n for chunk in sorted_rep for _, n in chunk]
        assert flat == sorted(flat)  # chunks in order of length, so each is padded to a nearby length
        assert len({n for _, n in sum(plain_rep, [])}) > 1  # the draw mixes lengths, so the order matters


def test_a_run_in_pieces_joins_to_the_whole_run(trained, test_set):
    cfg = dict(reps=3, multimodality=False, diversity_times=50)
    whole = run_protocol(trained, test_set, noise, ProtocolConfig(**cfg), progress=False)
    a = run_protocol(trained, test_set, noise, ProtocolConfig(**cfg, rep_range=(0, 1)), progress=False)
    b = run_protocol(trained, test_set, noise, ProtocolConfig(**cfg, rep_range=(1, 3)), progress=False)
    assert a["per_rep"]["reps"] + b["per_rep"]["reps"] == whole["per_rep"]["reps"] == [0, 1, 2]
    for row in ("real", "generated"):
        joined = {k: a["per_rep"][row][k] + b["per_rep"][row][k] for k in whole["per_rep"][row]}
        assert joined == whole["per_rep"][row] and summarise(joined) == whole["rows"][row]
    assert b["rows"] != whole["rows"]  # a piece alone is not the whole
    for bad in ((1, 1), (2, 4), (-1, 2)):
        with pytest.raises(TrustmotionError, match="rep_range"):
            run_protocol(trained, test_set, noise, ProtocolConfig(**cfg, rep_range=bad), progress=False)


def test_content_accuracy_judges_the_motion_not_the_text(trained, test_set, tmp_path):
    """With a content judge, each row gets content top-1/top-3: high for the oracle, low for noise; samples of
    unknown content are left out, and say so."""
    from trustmotion.eval.content import ContentConfig, ContentTrainConfig, load_content_judge, train_content_judge

    train = synthetic_samples(4, 0)
    verb = lambda s: s.group.split("-")[0]  # noqa: E731
    train_content_judge(train, [verb(s) for s in train], test_set[:8], [verb(s) for s in test_set[:8]],
                        tmp_path / "judge.safetensors", ContentConfig(hidden=32, layers=2, kernel=3, dropout=0.0),
                        ContentTrainConfig(steps=60, batch_size=16, lr=3e-3, warmup_steps=5, val_every=30,
                                           ckpt_every=30, progress=False))  # fmt: skip
    judge = load_content_judge(tmp_path / "judge.safetensors")
    contents = [verb(s) for s in test_set]
    contents[0] = None  # a sample without a label
    cfg = ProtocolConfig(**{**SMALL, "reps": 2, "multimodality": False})
    good = run_protocol(trained, test_set, oracle(test_set), cfg, progress=False, judge=judge, contents=contents)
    bad = run_protocol(trained, test_set, noise, cfg, progress=False, judge=judge, contents=contents)
    real, gen = good["rows"]["real"], good["rows"]["generated"]
    assert real["content_top1"]["mean"] > 0.8 and gen["content_top1"]["mean"] > 0.8
    assert bad["rows"]["generated"]["content_top1"]["mean"] < 0.6 < gen["content_top1"]["mean"]
    assert gen["content_top3"]["mean"] >= gen["content_top1"]["mean"]
    assert good["config"]["content_samples"] == len(test_set) - 1
    assert any("content accuracy over the 63 of 64" in d for d in good["config"]["deviations"])
    assert "Content@1" in format_table(good)
    plain = run_protocol(trained, test_set, oracle(test_set), cfg, progress=False)
    assert plain["rows"]["generated"]["content_top1"] == {"mean": None, "ci95": None}
    assert "Content@1" not in format_table(plain)
    with pytest.raises(TrustmotionError, match="one content label per sample"):
        run_protocol(trained, test_set, noise, cfg, progress=False, judge=judge, contents=contents[:3])
