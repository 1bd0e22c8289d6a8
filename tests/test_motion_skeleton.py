"""Quaternion helpers and the 22-joint skeleton: invariants, IK/FK on a real HumanML3D clip."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from trustmotion.errors import TrustmotionError
from trustmotion.motion import quaternion as Q
from trustmotion.motion.skeleton import (
    FACE_JOINTS,
    FOOT_JOINTS,
    JOINT_NAMES,
    KINEMATIC_CHAINS,
    MIRROR_INDEX,
    PARENTS,
    REST_DIRECTIONS,
    Skeleton,
    example_skeleton_offsets,
    facing_direction,
    uniform_skeleton,
)

torch.set_num_threads(1)
RNG = np.random.default_rng(7)


def _rand_quat(n: int) -> np.ndarray:
    return Q.qnormalize(RNG.normal(size=(n, 4)))


@pytest.fixture(scope="module")
def clip(h3d_ref) -> np.ndarray:
    return np.load(h3d_ref / "new_joints" / "012314.npy").astype(np.float64)


# ---- quaternion helpers ------------------------------------------------------------------


def test_qrot_matches_matrix_and_scipy():
    q = _rand_quat(50)
    v = RNG.normal(size=(50, 3))
    ref = Rotation.from_quat(q[:, [1, 2, 3, 0]]).apply(v)
    assert np.abs(Q.qrot(q, v) - ref).max() < 1e-12
    assert np.abs(np.einsum("nij,nj->ni", Q.quat_to_matrix(q), v) - ref).max() < 1e-12


def test_qmul_composes_and_qinv_inverts():
    q, r = _rand_quat(20), _rand_quat(20)
    v = RNG.normal(size=(20, 3))
    assert np.abs(Q.qrot(Q.qmul(q, r), v) - Q.qrot(q, Q.qrot(r, v))).max() < 1e-12
    assert np.abs(Q.qmul(q, Q.qinv(q)) - [1, 0, 0, 0]).max() < 1e-12


def test_matrix_quat_cont6d_round_trips():
    q = _rand_quat(200)
    q2 = Q.matrix_to_quat(Q.quat_to_matrix(q))
    assert np.abs(np.abs((q * q2).sum(-1)) - 1).max() < 1e-12  # same rotation up to sign
    assert (q2[:, 0] >= 0).all()
    m = Q.quat_to_matrix(q)
    assert np.abs(Q.cont6d_to_matrix(Q.quat_to_cont6d(q)) - m).max() < 1e-12
    # the 6D form is the first two matrix columns
    assert np.allclose(Q.quat_to_cont6d(q), np.concatenate([m[..., :, 0], m[..., :, 1]], -1))
    # Gram-Schmidt turns a perturbed 6D vector into a proper rotation
    r = Q.cont6d_to_matrix(Q.quat_to_cont6d(q) + 0.1 * RNG.normal(size=(200, 6)))
    assert np.abs(r @ np.swapaxes(r, -1, -2) - np.eye(3)).max() < 1e-12
    assert np.abs(np.linalg.det(r) - 1).max() < 1e-12


def test_qbetween_including_opposite_vectors():
    a, b = RNG.normal(size=(100, 3)), RNG.normal(size=(100, 3))
    q = Q.qbetween(a, b)
    assert np.abs(Q.normalize(Q.qrot(q, a)) - Q.normalize(b)).max() < 1e-12
    # shortest arc: no twist, rotation axis is perpendicular to both
    assert np.abs((q[:, 1:] * a).sum(-1)).max() < 1e-12
    for v in ([1.0, 0, 0], [0, 1.0, 0], [0.3, -0.2, 0.9]):
        v = np.array(v)
        out = Q.qrot(Q.qbetween(v, -v), v)
        assert np.abs(out + v).max() < 1e-12


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_orders_match_scipy_intrinsic(order):
    ang = RNG.uniform(-1.5, 1.5, size=(30, 3))
    q = Q.quat_from_euler(ang, order)
    ref = Rotation.from_euler(order, ang).as_quat()[:, [3, 0, 1, 2]]  # upper case = intrinsic
    assert np.abs(np.abs((q * ref).sum(-1)) - 1).max() < 1e-12
    assert np.abs(Q.quat_to_euler(q, order) - ang).max() < 1e-9
    deg = Q.quat_to_euler(Q.quat_from_euler(np.degrees(ang), order.lower(), degrees=True), order, degrees=True)
    assert np.abs(deg - np.degrees(ang)).max() < 1e-7


def test_bad_euler_order_is_a_clear_error():
    with pytest.raises(TrustmotionError, match="Euler order"):
        Q.quat_from_euler(np.zeros(3), "XXY")


def test_torch_matches_numpy_and_is_differentiable():
    q, v = _rand_quat(10), RNG.normal(size=(10, 3))
    qt = torch.tensor(q, requires_grad=True)
    out = Q.qrot(qt, torch.tensor(v))
    assert isinstance(out, torch.Tensor)
    assert np.abs(out.detach().numpy() - Q.qrot(q, v)).max() < 1e-12
    m = Q.cont6d_to_matrix(Q.quat_to_cont6d(qt))
    (out.sum() + m.sum() + Q.matrix_to_quat(m).sum()).backward()
    assert qt.grad is not None and torch.isfinite(qt.grad).all() and qt.grad.abs().sum() > 0
    qb = Q.qbetween(torch.tensor(v), torch.tensor(-v))  # degenerate branch stays finite
    assert torch.isfinite(qb).all()
    e = Q.quat_from_euler(torch.tensor([[0.1, 0.2, 0.3]]), "ZXY")
    assert np.allclose(e.numpy(), Q.quat_from_euler(np.array([[0.1, 0.2, 0.3]]), "ZXY"))


# ---- skeleton constants ------------------------------------------------------------------


def test_joint_tables_are_consistent():
    assert len(JOINT_NAMES) == 22 and JOINT_NAMES[0] == "pelvis" and JOINT_NAMES[21] == "right_wrist"
    assert JOINT_NAMES[9] == "spine3" and JOINT_NAMES[15] == "head"
    for chain in KINEMATIC_CHAINS:
        for a, b in zip(chain[:-1], chain[1:], strict=True):
            assert PARENTS[b] == a
    assert PARENTS[0] == -1 and sorted({j for c in KINEMATIC_CHAINS for j in c}) == list(range(22))
    for j, m in enumerate(MIRROR_INDEX):
        assert MIRROR_INDEX[m] == j
        name = JOINT_NAMES[j]
        swapped = name.replace("left", "@").replace("right", "left").replace("@", "right")
        assert JOINT_NAMES[m] == swapped
        # rest pose is mirror symmetric (X flipped)
        assert np.allclose(REST_DIRECTIONS[m], REST_DIRECTIONS[j] * [-1, 1, 1])
    assert [JOINT_NAMES[i] for i in FACE_JOINTS] == ["right_hip", "left_hip", "right_shoulder", "left_shoulder"]
    assert [JOINT_NAMES[i] for i in FOOT_JOINTS] == ["left_ankle", "left_foot", "right_ankle", "right_foot"]


# ---- kinematics --------------------------------------------------------------------------


def test_ik_then_fk_reproduces_real_clip(clip):
    sk = Skeleton()
    offsets = sk.get_offsets_from_joints(clip[0])
    quat = sk.inverse_kinematics(clip)
    assert quat.shape == (170, 22, 4)
    assert np.abs(np.linalg.norm(quat, axis=-1) - 1).max() < 1e-9
    rec = sk.forward_kinematics(quat, clip[:, 0], offsets)
    # bone lengths of the stored clip vary by 2e-6 over time (float32), so FK with frame-0
    # lengths reproduces it to that level
    assert np.abs(rec - clip).max() < 1e-5
    # same through torch, and the smoothed-heading variant solves the same positions
    qt = sk.inverse_kinematics(torch.tensor(clip), smooth_sigma=20.0, first_root_identity=True)
    rect = Skeleton(offsets).forward_kinematics(qt, torch.tensor(clip[:, 0]))
    assert np.abs(rect.numpy() - clip).max() < 1e-5
    # global_rotations take each rest direction onto the observed bone direction
    g = sk.global_rotations(quat)
    bone = clip[:, 12] - clip[:, 9]  # neck from spine3
    assert np.abs(Q.qrot(g[:, 12], REST_DIRECTIONS[12]) - Q.normalize(bone)).max() < 1e-6


def test_ik_root_rotation_faces_plus_z(clip):
    root = Skeleton().inverse_kinematics(clip)[:, 0]
    fwd = Q.qrot(root, facing_direction(clip))
    assert np.abs(fwd - [0, 0, 1]).max() < 1e-9
    assert np.abs(root[:, [1, 3]]).max() < 1e-12  # a pure Y rotation


def test_fk_of_identity_is_rest_pose():
    offsets = REST_DIRECTIONS * 0.3
    quat = np.zeros((2, 22, 4))
    quat[..., 0] = 1
    joints = Skeleton(offsets).forward_kinematics(quat, np.array([[0, 1.0, 0], [1.0, 1.0, 2.0]]))
    assert np.allclose(joints[0, 4], [0.3, 0.7, 0.0])  # left hip +X, knee below it
    assert np.allclose(joints[1, 15] - joints[1, 0], [0, 1.2, 0.3])  # spine1-3 + neck up, head forward
    # IK of the rest pose: identity everywhere
    q = Skeleton(offsets).inverse_kinematics(joints)
    assert np.abs(np.abs(q[..., 0]) - 1).max() < 1e-12


def test_fk_shape_errors_are_clear():
    with pytest.raises(TrustmotionError, match="forward_kinematics"):
        Skeleton().forward_kinematics(np.zeros((3, 21, 4)), np.zeros((3, 3)))
    with pytest.raises(TrustmotionError, match="inverse_kinematics"):
        Skeleton().inverse_kinematics(np.zeros((3, 22, 2)))


def test_stored_clip_uses_the_example_skeleton(data_root, clip):
    """HumanML3D retargets every clip to the example skeleton: its bone lengths match to float32."""
    target = example_skeleton_offsets(data_root)
    assert target.shape == (22, 3)
    own = Skeleton().get_offsets_from_joints(clip[0])
    assert np.abs(np.linalg.norm(own, axis=1) - np.linalg.norm(target, axis=1)).max() < 1e-5
    # retargeting an already-uniform clip changes nothing
    assert np.abs(uniform_skeleton(clip, target) - clip).max() < 1e-5


def test_uniform_skeleton_sets_lengths_and_scales_root(data_root, clip):
    target = example_skeleton_offsets(data_root)
    big = clip * 1.7
    out = uniform_skeleton(big, target)
    lengths = np.linalg.norm(out[:, 1:] - out[:, list(PARENTS[1:])], axis=-1)
    assert np.abs(lengths - np.linalg.norm(target[1:], axis=1)).max() < 1e-9
    assert np.abs(out[:, 0] - clip[:, 0]).max() < 1e-5  # leg-length scale undoes the 1.7
    # bone directions are kept
    d_in = Q.normalize(big[:, 18] - big[:, 16])
    d_out = Q.normalize(out[:, 18] - out[:, 16])
    assert np.abs(d_in - d_out).max() < 1e-9
