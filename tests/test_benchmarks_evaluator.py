"""benchmarks/evaluator.py on the synthetic corpus: corrupted-ground-truth rows through the real protocol, one
repetition; the table's structure, the embedding cache, and monotonic degradation on well separated noise."""

import sys

import numpy as np
import pytest
import torch

from trustmotion.errors import TrustmotionError
from trustmotion.eval.evaluator import EvaluatorConfig, load_evaluator
from trustmotion.eval.protocol import METRICS, ProtocolConfig, draw_rep, run_protocol
from trustmotion.eval.synthetic import synthetic_samples
from trustmotion.eval.train_evaluator import TrainConfig, train_evaluator
from trustmotion.paths import REPO_ROOT

sys.path.insert(0, str(REPO_ROOT))
from benchmarks import evaluator as bench  # noqa: E402

torch.set_num_threads(1)  # the machine is shared
TINY = EvaluatorConfig(text_hidden=32, motion_conv=32, motion_hidden=32, embed_dim=32, dropout=0.0)
LEVELS = (3.0, 6.0, 12.0)  # clearly separated, in units of the set's per-feature std


@pytest.fixture(scope="module")
def judge(tmp_path_factory):
    path = tmp_path_factory.mktemp("ev") / "tiny.safetensors"
    train_evaluator(synthetic_samples(4, 0), synthetic_samples(1, 1), path, TINY,
                    TrainConfig(epochs=30, lr=3e-3, batch_size=16, threads=1), progress=False)  # fmt: skip
    return load_evaluator(path)


@pytest.fixture(scope="module")
def test_set():
    return synthetic_samples(2, seed=7)  # 64 samples: two pools of 32


@pytest.fixture(scope="module")
def std(test_set):
    return np.concatenate([s.features for s in test_set]).std(axis=0)


@pytest.fixture(scope="module")
def study(judge, test_set, std):
    return bench.run_study(judge, test_set, std, reps=1, train_samples=synthetic_samples(2, seed=3),
                           levels=LEVELS, clear_levels=LEVELS, diversity_times=50, progress=False)  # fmt: skip


def test_table_structure(study):
    names = ["Real"] + [f"noise σ={lv:g}" for lv in LEVELS] + ["time reversal", "captions shuffled"]
    assert list(study["rows"]) == names
    for row in study["rows"].values():
        assert set(row) == set(METRICS)
        for k in METRICS:
            assert set(row[k]) == {"mean", "ci95"}
        assert row["multimodality"] == {"mean": None, "ci95": None}  # MultiModality off
        assert all(row[k]["ci95"] is None for k, _ in bench.COLUMNS)  # one repetition: no interval
    assert study["fid_real_train_vs_test"] is not None and study["fid_real_train_vs_test"] > 0
    assert study["reps"] == 1 and study["n_samples"] == 64 and study["config"]["pool_used"] == 32
    st = study["stability"]
    assert st["seeds"] == [0, 1] and st["row"] == "noise σ=6" and set(st["rows"]) == {"Real", "noise σ=6"}
    real0, real1 = st["rows"]["Real"]
    assert real0 == study["rows"]["Real"] and real1 != real0  # the second seed draws other crops
    # every seed-0 run re-used the Real row's text and two crop embeddings: 3 hits per later run
    assert study["cache"]["hits"] == 3 * (len(names) - 2)

    text = bench.report(study, "python benchmarks/evaluator.py --reps 1", bench.machine_info(), "synthetic",
                        "test", "tiny.safetensors", 1.0)  # fmt: skip
    assert "**1 repetitions**" in text and "torch " in text and "python benchmarks/evaluator.py" in text
    assert "| Row | FID ↓ | R@1 ↑ | R@2 ↑ | R@3 ↑ | MM-Dist ↓ | Diversity → |" in text
    for name in names:
        assert f"| {name} | " in text
    assert "## Stability across protocol seeds" in text and "FID rises" in text and "R@3 falls" in text


def test_monotonic_degradation_on_separated_noise(study):
    rows = study["rows"]
    mono = bench.monotonic(rows, LEVELS)
    assert mono["fid"]["monotonic"], mono["fid"]
    assert mono["r_precision_top3"]["monotonic"], mono["r_precision_top3"]
    real, worst = rows["Real"], rows[f"noise σ={LEVELS[-1]:g}"]
    assert real["r_precision_top3"]["mean"] > 0.6  # far above the 3/32 chance on separable data
    assert worst["fid"]["mean"] > 10 * max(real["fid"]["mean"], 1e-3)
    shuffled = rows["captions shuffled"]
    assert shuffled["r_precision_top3"]["mean"] < 0.5 * real["r_precision_top3"]["mean"]
    assert shuffled["fid"]["mean"] < worst["fid"]["mean"]  # the motion set is still the real one
    # the verdict flags a step that goes the wrong way
    flipped = {**rows, "noise σ=6": rows["Real"], "Real": rows["noise σ=6"]}
    assert not bench.monotonic(flipped, LEVELS)["fid"]["monotonic"]


def test_generator_returns_the_protocols_second_crop(judge, test_set):
    cfg = ProtocolConfig(reps=1, multimodality=False, diversity_times=50)
    gen = bench.CorruptedGroundTruth(test_set, cfg)
    draw = draw_rep(test_set, np.random.default_rng([0, 0]), cfg.shorten_prob)
    seed = 0  # repetition 0, chunk 0 of protocol seed 0
    out = gen(draw.prompts[:64], draw.lengths[:64], seed)
    assert all(np.array_equal(a, b) for a, b in zip(out, draw.real_again, strict=True))
    # uncorrupted second crops reproduce the Real row's R-precision exactly
    r = run_protocol(judge, test_set, bench.CorruptedGroundTruth(test_set, cfg), cfg, progress=False)
    for k in ("r_precision_top1", "r_precision_top3", "fid", "mm_dist"):
        assert r["rows"]["generated"][k]["mean"] == pytest.approx(r["rows"]["real"][k]["mean"])
    with pytest.raises(TrustmotionError, match="does not match"):
        gen(draw.prompts[1:3], draw.lengths[1:3], seed)
    with pytest.raises(TrustmotionError, match="multimodality"):
        bench.CorruptedGroundTruth(test_set, ProtocolConfig())


def test_corruptions_and_cache(judge, test_set):
    perm = bench.shuffle_order(50, np.random.default_rng(0))
    assert sorted(perm.tolist()) == list(range(50)) and not np.any(perm == np.arange(50))
    m = [np.arange(12, dtype=np.float32).reshape(4, 3)]
    assert np.array_equal(bench.time_reversal(m, np.random.default_rng(0))[0], m[0][::-1])
    noisy = bench.gaussian_noise(2.0, np.array([1.0, 0.0, 10.0]))(m * 200, np.random.default_rng(0))
    diff = np.concatenate(noisy) - np.concatenate(m * 200)
    assert np.all(diff[:, 1] == 0) and 15 < diff[:, 2].std() < 25 and 1.5 < diff[:, 0].std() < 2.5
    cached = bench.CachedEvaluator(judge, capacity=2)
    clips = [s.features for s in test_set[:8]]
    a = cached.embed_motions(clips)
    b = cached.embed_motions([c.copy() for c in clips])  # same content, new arrays: a hit
    c = cached.embed_motions(bench.time_reversal(clips, None))
    assert cached.hits == 1 and cached.misses == 2 and np.array_equal(a, b) and not np.allclose(a, c)
    np.testing.assert_allclose(a, judge.embed_motions(clips), rtol=0, atol=0)
