"""MDM's results.npy: exact round trips, MDM's own reader, and refusal of anything else."""

from __future__ import annotations

import pickle
from pathlib import Path, PurePosixPath

import numpy as np
import pytest

from trustmotion.errors import TrustmotionError
from trustmotion.motion.results import load_results, results_joints, save_results


def _motions(lengths=(7, 12, 3, 9), seed=0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.normal(size=(n, 22, 3)).astype(np.float32) for n in lengths]


def test_list_round_trip_is_exact_and_zero_padded(tmp_path):
    motions = _motions()
    texts = ["a person walks", "a person jumps", "waves", "sits down"]
    out = save_results(tmp_path / "results.npy", motions, texts, [7, 12, 3, 9], num_repetitions=2)
    res = load_results(out)
    assert res["motion"].shape == (4, 22, 3, 12) and res["motion"].dtype == np.float32
    assert res["text"] == texts
    assert res["lengths"].tolist() == [7, 12, 3, 9] and res["lengths"].dtype == np.int64
    assert res["num_samples"] == 2 and res["num_repetitions"] == 2
    for got, want in zip(results_joints(res), motions, strict=True):
        np.testing.assert_array_equal(got, want)
    assert not res["motion"][0, :, :, 7:].any() and not res["motion"][2, :, :, 3:].any()
    np.testing.assert_array_equal(res["motion"][1], motions[1].transpose(1, 2, 0))


def test_shorter_lengths_and_default_lengths(tmp_path):
    motions = _motions((10, 6))
    res = load_results(save_results(tmp_path / "a.npy", motions, ["x", "y"], [8, 6]))
    assert [j.shape[0] for j in results_joints(res)] == [8, 6]
    np.testing.assert_array_equal(res["motion"][0, :, :, 8:10], motions[0][8:].transpose(1, 2, 0))
    res = load_results(save_results(tmp_path / "b.npy", motions, ["x", "y"]))
    assert res["lengths"].tolist() == [10, 6]


def test_stacked_array_round_trip(tmp_path):
    arr = np.random.default_rng(1).normal(size=(3, 20, 22, 3)).astype(np.float32)
    res = load_results(save_results(tmp_path / "r.npy", arr, ["a", "b", "c"], [20, 16, 4], num_repetitions=3))
    np.testing.assert_array_equal(res["motion"], arr.transpose(0, 2, 3, 1))
    assert res["num_samples"] == 1 and res["num_repetitions"] == 3
    np.testing.assert_array_equal(results_joints(res)[2], arr[2, :4])


def test_mdm_reader_sees_mdm_layout(tmp_path):
    out = save_results(tmp_path / "results.npy", _motions((5, 8)), ["walk", "run"])
    data = np.load(out, allow_pickle=True).item()  # how MDM's visualisation opens it
    assert set(data) == {"motion", "text", "lengths", "num_samples", "num_repetitions"}
    assert data["motion"].shape == (2, 22, 3, 8) and data["motion"].dtype == np.float32
    assert data["text"] == ["walk", "run"] and isinstance(data["num_samples"], int)
    sample = data["motion"][1].transpose(2, 0, 1)[: data["lengths"][1]]  # MDM's per-sample indexing
    assert sample.shape == (8, 22, 3)


def test_loads_a_numpy1_style_mdm_file(tmp_path):
    # MDM files written under numpy 1.x name numpy.core.multiarray; they must still load under numpy 2
    d = {"motion": np.ones((1, 22, 3, 4), np.float32), "text": ["t"], "lengths": np.array([4]),
         "num_samples": np.int64(1), "num_repetitions": 1}
    payload = pickle.dumps(np.array(d, dtype=object), protocol=2).replace(b"numpy._core", b"numpy.core")
    path = tmp_path / "old.npy"
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "|O", "fortran_order": False, "shape": ()})
        fh.write(payload)
    res = load_results(path)
    assert res["num_samples"] == 1 and res["motion"].sum() == 22 * 3 * 4


def test_real_motion_round_trip(h3d_ref, tmp_path):
    ref = np.load(h3d_ref / "new_joints" / "012314.npy")
    res = load_results(save_results(tmp_path / "r.npy", [ref, ref[:40]], ["real", "real prefix"]))
    np.testing.assert_array_equal(results_joints(res)[0], ref)
    np.testing.assert_array_equal(results_joints(res)[1], ref[:40])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"texts": ["only one"]}, "1 captions for 2 motions"),
        ({"texts": "a string"}, "single string"),
        ({"lengths": [5, 9]}, r"lengths\[1\]"),
        ({"lengths": [0, 3]}, r"lengths\[0\]"),
        ({"lengths": [5]}, "expected 2 lengths"),
        ({"num_repetitions": 3}, "num_repetitions"),
        ({"joints": [np.zeros((4, 21, 3))] * 2}, r"joints\[0\]"),
        ({"joints": [np.full((4, 22, 3), np.nan)] * 2}, "NaN"),
        ({"joints": np.zeros((2, 4, 22))}, r"\(N, T, 22, 3\)"),
    ],
)
def test_bad_inputs(tmp_path, kwargs, match):
    args = {"joints": _motions((5, 8)), "texts": ["a", "b"], "lengths": None, "num_repetitions": 1} | kwargs
    with pytest.raises(TrustmotionError, match=match):
        save_results(tmp_path / "r.npy", **args)
    assert not list(tmp_path.iterdir())


def test_overwrite_and_suffix(tmp_path):
    path = save_results(tmp_path / "r.npy", _motions((3,)), ["a"])
    with pytest.raises(TrustmotionError, match="exists"):
        save_results(path, _motions((4,)), ["b"])
    save_results(path, _motions((4,)), ["b"], overwrite=True)
    assert load_results(path)["text"] == ["b"]
    with pytest.raises(TrustmotionError, match=".npy"):
        save_results(tmp_path / "r.pkl", _motions((3,)), ["a"])


def _save_obj(path: Path, obj) -> Path:
    np.save(path, np.array(obj, dtype=object) if isinstance(obj, dict) else obj, allow_pickle=True)
    return path


def test_load_rejects_other_files(tmp_path):
    good = {"motion": np.zeros((2, 22, 3, 5), np.float32), "text": ["a", "b"], "lengths": np.array([5, 5]),
            "num_samples": 2, "num_repetitions": 1}
    cases = {
        "plain": (np.zeros((3, 4)), "expected a pickled dict"),
        "missing": ({k: v for k, v in good.items() if k != "lengths"}, "missing keys lengths"),
        "shape": (good | {"motion": np.zeros((2, 21, 3, 5))}, r"\(N, 22, 3, T\)"),
        "text": (good | {"text": ["a"]}, "2 strings"),
        "long": (good | {"lengths": np.array([5, 6])}, "1..5"),
        "counts": (good | {"num_repetitions": 2}, "num_samples 2 x num_repetitions 2"),
        # any class outside numpy's array reconstructors is refused before it is constructed
        "global": (good | {"extra": PurePosixPath("/etc")}, "not allowed"),
    }
    for name, (obj, match) in cases.items():
        with pytest.raises(TrustmotionError, match=match):
            load_results(_save_obj(tmp_path / f"{name}.npy", obj))
    (tmp_path / "junk.npy").write_bytes(b"not numpy at all")
    with pytest.raises(TrustmotionError, match="not a readable .npy"):
        load_results(tmp_path / "junk.npy")
    with pytest.raises(TrustmotionError, match="no such file"):
        load_results(tmp_path / "absent.npy")
