"""HumanML3D 263-d features: golden vectors from the public data, round trips, mirroring, statistics."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from trustmotion.errors import TrustmotionError
from trustmotion.motion.features import (
    FEATURE_GROUPS,
    canonicalize_joints,
    evaluator_statistics,
    feature_statistics,
    features_to_joints,
    joints_to_features,
    mirror_features,
    mirror_joints,
    validate_features,
    validate_joints,
)
from trustmotion.motion.skeleton import MIRROR_INDEX, example_skeleton_offsets, uniform_skeleton

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def golden(h3d_ref):
    vec = np.load(h3d_ref / "new_joint_vecs" / "012314.npy")
    joints = np.load(h3d_ref / "new_joints" / "012314.npy")
    return vec, joints


@pytest.fixture(scope="module")
def vec612(h3d_ref):
    return np.load(h3d_ref / "extra" / "000612_new_joint_vecs.npy")


@pytest.fixture(scope="module")
def features_012314(golden, data_root):
    return joints_to_features(golden[1], target_offsets=example_skeleton_offsets(data_root))


def _group_errors(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    return {k: float(np.abs(a[:, s] - b[:, s]).max()) for k, s in FEATURE_GROUPS.items()}


def test_feature_groups_tile_263():
    spans = sorted((s.start, s.stop) for s in FEATURE_GROUPS.values())
    assert spans[0][0] == 0 and spans[-1][1] == 263
    assert all(a[1] == b[0] for a, b in zip(spans[:-1], spans[1:], strict=True))


def test_features_to_joints_golden_numpy_and_torch(golden):
    vec, joints = golden
    out = features_to_joints(vec)
    assert isinstance(out, np.ndarray) and out.shape == (170, 22, 3)
    assert np.abs(out - joints).max() < 1e-5
    out_t = features_to_joints(torch.tensor(vec, dtype=torch.float64))
    assert isinstance(out_t, torch.Tensor)
    assert np.abs(out_t.numpy() - joints).max() < 1e-5
    # batched: (2, T, 263) gives both clips
    both = features_to_joints(np.stack([vec, vec[::-1].copy()]))
    assert np.abs(both[0] - joints).max() < 1e-5
    assert np.abs(both[1] - features_to_joints(vec[::-1].copy())).max() < 1e-9


def test_joints_to_features_golden(features_012314, golden):
    """Recompute the stored vector from the stored joints.

    The stored joints are already retargeted, on the floor, at the origin and facing +Z, so that
    preprocessing is (to float32) a no-op. What cannot match everywhere: HumanML3D computed the
    vector from 171 joint frames and new_joints keeps only 170 (features have one frame fewer), and
    the per-frame heading is smoothed with a Gaussian of sigma 20 frames (radius 80). So feature
    frames t >= 170 - 80 = 90 see a different end padding; frames 0..89 must match to float32.
    """
    vec, _ = golden
    feats = features_012314
    assert feats.shape == (169, 263) and feats.dtype == np.float32
    head = _group_errors(feats[:90], vec[:90])
    assert head["foot_contact"] == 0.0
    for k, tol in {"root_rot_vel": 1e-6, "root_lin_vel": 1e-6, "root_y": 1e-6, "ric": 1e-5,
                   "rot6d": 2e-5, "local_vel": 1e-5}.items():  # fmt: skip
        assert head[k] < tol, (k, head[k])
    # whole clip (measured: 3.0e-4, 1.4e-4, 1.2e-7, 6.8e-3, 1.3e-2, 4.1e-4, 0)
    full = _group_errors(feats, vec[:169])
    tol_full = {"root_rot_vel": 6e-4, "root_lin_vel": 3e-4, "root_y": 1e-6, "ric": 1.2e-2,
                "rot6d": 2.5e-2, "local_vel": 8e-4, "foot_contact": 0.0}  # fmt: skip
    for k, tol in tol_full.items():
        assert full[k] <= tol, (k, full[k])


def test_default_target_is_the_example_skeleton(features_012314, golden):
    assert np.array_equal(joints_to_features(golden[1]), features_012314)


def test_round_trip_000612(vec612):
    """features -> joints -> features on a real test-split vector.

    The stored vector has HumanML3D's heading-wrap sign error at frame 142 (the heading crosses pi
    there and the turn of that one frame is stored with the wrong sign), so the joints recovered
    from it are not the motion it was computed from after that frame; with the radius-80 heading
    smoothing, feature frames from 142 - 80 = 62 on cannot match. Frames 0..61 must.
    """
    assert vec612[142, 0] < 0 < min(vec612[141, 0], vec612[143, 0])
    joints = features_to_joints(vec612)
    feats = joints_to_features(joints)
    assert feats.shape == (198, 263)
    head = _group_errors(feats[:62], vec612[:62])
    assert head["foot_contact"] == 0.0
    assert max(head.values()) < 1e-5, head
    assert _group_errors(feats, vec612[:198])["root_y"] < 1e-6
    # our own features of those joints round-trip exactly
    assert np.abs(features_to_joints(feats) - canonicalize_joints(joints)[:-1]).max() < 1e-5


def test_heading_wrap_fix_makes_the_round_trip_exact(vec612):
    joints = features_to_joints(vec612)  # its heading crosses pi again near frame 143
    canon = canonicalize_joints(joints)[:-1]
    fixed = features_to_joints(joints_to_features(joints))
    assert np.abs(fixed - canon).max() < 1e-5
    legacy = features_to_joints(joints_to_features(joints, heading_wrap_fix=False))
    assert np.abs(legacy - canon).max() > 1e-2  # HumanML3D's behaviour: the recovered body jerks


def test_round_trip_joints_012314(features_012314, golden):
    rec = features_to_joints(features_012314)
    assert np.abs(rec - golden[1][:-1]).max() < 1e-5


def test_joints_to_features_canonicalizes(data_root, golden):
    """Moving, turning and scaling the input changes nothing but float error."""
    j = golden[1].astype(np.float64)
    c, s = np.cos(1.1), np.sin(1.1)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    moved = 1.3 * (j @ rot.T) + np.array([2.0, 0.4, -5.0])
    target = example_skeleton_offsets(data_root)
    a = joints_to_features(j, target)
    b = joints_to_features(moved, target)
    assert np.abs(a - b).max() < 1e-4
    f = joints_to_features(j[:30], target)
    assert set(np.unique(f[:, 259:])) <= {0.0, 1.0}
    assert np.abs(f[0, 1:3]).max() < 0.1  # root velocity per frame is small


def test_torch_gradient_flows(golden):
    vec = torch.tensor(golden[0][:40], dtype=torch.float32, requires_grad=True)
    joints = features_to_joints(vec)
    assert joints.dtype == torch.float32 and joints.shape == (40, 22, 3)
    (joints[-1, 20] ** 2).sum().backward()
    g = vec.grad
    assert torch.isfinite(g).all()
    # the last frame's wrist depends on root rotation/velocity of earlier frames and its own ric
    assert g[:39, 0].abs().sum() > 0 and g[:39, 1:3].abs().sum() > 0
    assert g[-1, 4 + 3 * 19 : 4 + 3 * 20].abs().sum() > 0
    assert g[:, 67:].abs().sum() == 0  # rot6d, velocities and contacts do not enter recover_from_ric


def test_mirror_twice_is_identity(golden):
    vec, joints = golden
    assert np.array_equal(mirror_features(mirror_features(vec)), vec)
    assert np.array_equal(mirror_joints(mirror_joints(joints)), joints)
    vt = torch.tensor(vec)
    assert torch.equal(mirror_features(mirror_features(vt)), vt)
    assert np.array_equal(mirror_joints(torch.tensor(joints)).numpy(), mirror_joints(joints))


def test_mirror_features_recover_mirrored_joints(golden):
    vec, _ = golden
    a = features_to_joints(mirror_features(vec))
    b = mirror_joints(features_to_joints(vec))
    assert np.abs(a - b).max() < 1e-5
    orig = features_to_joints(vec)
    assert np.allclose(b[:, 20], orig[:, 21] * [-1, 1, 1])  # left wrist <- mirrored right wrist


def test_mirror_features_match_features_of_mirrored_joints(data_root, golden):
    """Exact on a left/right symmetric skeleton; approximate on the (asymmetric) example skeleton."""
    target = example_skeleton_offsets(data_root)
    sym = 0.5 * (target + (target * [-1, 1, 1])[list(MIRROR_INDEX)])
    j = uniform_skeleton(golden[1].astype(np.float64), sym)
    a = mirror_features(joints_to_features(j, sym))
    b = joints_to_features(mirror_joints(j), sym)
    assert np.abs(a - b).max() < 1e-5
    # the example skeleton's left and right bones differ by up to 9 mm and only the right leg sets
    # the scale, so with it the two only agree roughly (measured ric 0.078, rot6d 0.12)
    a = mirror_features(joints_to_features(golden[1], target))
    b = joints_to_features(mirror_joints(golden[1]), target)
    err = _group_errors(a, b)
    assert err["ric"] < 0.15 and err["rot6d"] < 0.25 and err["root_y"] < 0.01
    assert np.mean(a[:, 259:] == b[:, 259:]) > 0.9


def test_feature_statistics_group_average(golden, vec612):
    clips = [golden[0], vec612.astype(np.float32)]
    mean, std = feature_statistics(clips)
    allf = np.concatenate([c.astype(np.float64) for c in clips])
    assert np.allclose(mean, allf.mean(0), atol=1e-6)
    raw = allf.std(0)
    for s in FEATURE_GROUPS.values():
        assert np.allclose(std[s], raw[s].mean(), rtol=1e-5)
    with pytest.raises(TrustmotionError):
        feature_statistics([])


def test_reference_statistics(h3d_ref):
    """What the public statistics files are.

    Std.npy is constant within each feature group (HumanML3D's group-averaged std). The evaluator's
    t2m_std is also group-constant, but relative to Std.npy its dims 0:4 and 259:263 are divided by
    about 25, not 5: t2m_std / evaluator_statistics(Mean, Std, 5)[1] is 0.199..0.201 there and
    1.002..1.004 elsewhere (the evaluator's statistics come from a slightly different data version:
    its means differ by up to 0.03). So t2m_std ~= evaluator_statistics(Mean, Std, feat_bias=25)
    within 1%.
    """
    mean, std = np.load(h3d_ref / "Mean.npy"), np.load(h3d_ref / "Std.npy")
    t2m_std = np.load(h3d_ref / "extra" / "t2m_std.npy")
    for s in FEATURE_GROUPS.values():
        assert np.ptp(std[s]) == 0
        assert np.ptp(t2m_std[s]) < 1e-12
    e_mean, e_std = evaluator_statistics(mean, std, feat_bias=5.0)
    assert np.array_equal(e_mean, mean)
    assert np.allclose(e_std[0:4], std[0:4] / 5) and np.allclose(e_std[4:259], std[4:259])
    ratio = t2m_std / e_std
    biased = np.r_[0:4, 259:263]
    assert np.all(np.abs(ratio[biased] - 0.2) < 0.002)
    assert np.all(np.abs(ratio[4:259] - 1.0) < 0.005)
    assert np.abs(t2m_std / evaluator_statistics(mean, std, feat_bias=25.0)[1] - 1).max() < 0.011


def test_validation_errors():
    with pytest.raises(TrustmotionError, match="263"):
        validate_features(np.zeros((5, 262)), "x.npy")
    bad = np.zeros((5, 263))
    bad[2, 7] = np.nan
    with pytest.raises(TrustmotionError, match="x.npy: contains 1 NaN"):
        validate_features(bad, "x.npy")
    with pytest.raises(TrustmotionError, match="infinite"):
        validate_features(torch.full((1, 3, 263), float("inf")), "t")
    with pytest.raises(TrustmotionError, match=r"\(\.\.\., T, 22, 3\)"):
        validate_joints(np.zeros((5, 21, 3)), "j")
    with pytest.raises(TrustmotionError, match="at least 2 frames"):
        joints_to_features(np.zeros((1, 22, 3)))
    with pytest.raises(TrustmotionError, match="target_offsets"):
        joints_to_features(np.zeros((3, 22, 3)), target_offsets=np.zeros((21, 3)))
    with pytest.raises(TrustmotionError, match="numeric"):
        validate_features(np.array([["a"] * 263]), "s")
    good = np.ones((4, 263), dtype=np.float32)
    assert validate_features(good) is good


def test_missing_data_dir_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("TRUSTMOTION_DATA", str(tmp_path / "nowhere"))
    with pytest.raises(TrustmotionError, match="data folder not found"):
        joints_to_features(np.random.default_rng(0).normal(size=(4, 22, 3)))
    monkeypatch.setenv("TRUSTMOTION_DATA", str(tmp_path))
    with pytest.raises(TrustmotionError, match="skeleton_example_h3d.npy"):
        joints_to_features(np.random.default_rng(0).normal(size=(4, 22, 3)))
