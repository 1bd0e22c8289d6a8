"""The 22-joint SMPL skeleton of HumanML3D, with its inverse and forward kinematics.

Rotation convention (HumanML3D's, kept so that 6D features match the public data):
``quat[..., 0]`` is the root rotation; for every other joint ``j`` on a kinematic chain
``c = [c0, c1, ...]`` the global rotation of the bone ending at ``c[i]`` is
``quat[c0 root] * quat[c1] * ... * quat[c[i]]`` -- the product runs along the chain and always
starts from the root rotation, even for the arm chains that start at spine3 (joint 9).
Then ``joints[c[i]] = joints[c[i-1]] + qrot(global_rotation, offsets[c[i]])``.
`Skeleton.global_rotations` gives those per-bone global rotations directly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from trustmotion.errors import TrustmotionError
from trustmotion.motion.quaternion import (
    Array,
    _as_like,
    _stack,
    is_torch,
    normalize,
    qbetween,
    qidentity,
    qinv,
    qmul,
    qrot,
)

JOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)
NUM_JOINTS = 22

KINEMATIC_CHAINS: tuple[tuple[int, ...], ...] = (
    (0, 2, 5, 8, 11),
    (0, 1, 4, 7, 10),
    (0, 3, 6, 9, 12, 15),
    (9, 14, 17, 19, 21),
    (9, 13, 16, 18, 20),
)


def _parents_from_chains(chains: tuple[tuple[int, ...], ...], n: int) -> tuple[int, ...]:
    parents = [-1] * n
    for chain in chains:
        for a, b in zip(chain[:-1], chain[1:], strict=True):
            parents[b] = a
    return tuple(parents)


PARENTS: tuple[int, ...] = _parents_from_chains(KINEMATIC_CHAINS, NUM_JOINTS)

# Left <-> right joint permutation (centre joints map to themselves).
_LR_PAIRS = ((1, 2), (4, 5), (7, 8), (10, 11), (13, 14), (16, 17), (18, 19), (20, 21))


def _mirror_index() -> tuple[int, ...]:
    idx = list(range(NUM_JOINTS))
    for a, b in _LR_PAIRS:
        idx[a], idx[b] = b, a
    return tuple(idx)


MIRROR_INDEX: tuple[int, ...] = _mirror_index()

# Face direction joints: right hip, left hip, right shoulder, left shoulder.
FACE_JOINTS: tuple[int, int, int, int] = (2, 1, 17, 16)
LEFT_FOOT_JOINTS: tuple[int, int] = (7, 10)
RIGHT_FOOT_JOINTS: tuple[int, int] = (8, 11)
FOOT_JOINTS: tuple[int, int, int, int] = LEFT_FOOT_JOINTS + RIGHT_FOOT_JOINTS
# Bones whose lengths set the global retargeting scale (right hip->knee, knee->ankle).
LEG_SCALE_JOINTS: tuple[int, int] = (5, 8)

# Rest-pose bone directions of HumanML3D's skeleton (body faces +Z, left side at +X, Y up,
# arms hanging down, feet and head pointing forward).
REST_DIRECTIONS = np.array(
    [
        [0, 0, 0],
        [1, 0, 0],
        [-1, 0, 0],
        [0, 1, 0],
        [0, -1, 0],
        [0, -1, 0],
        [0, 1, 0],
        [0, -1, 0],
        [0, -1, 0],
        [0, 1, 0],
        [0, 0, 1],
        [0, 0, 1],
        [0, 1, 0],
        [1, 0, 0],
        [-1, 0, 0],
        [0, 0, 1],
        [0, -1, 0],
        [0, -1, 0],
        [0, -1, 0],
        [0, -1, 0],
        [0, -1, 0],
        [0, -1, 0],
    ],
    dtype=np.float64,
)

EXAMPLE_SKELETON_FILE = "humanml3d-reference/extra/skeleton_example_h3d.npy"


def _check_joints(joints: Array, name: str, ndim_min: int = 2) -> None:
    shape = tuple(joints.shape)
    if len(shape) < ndim_min or shape[-2:] != (NUM_JOINTS, 3):
        raise TrustmotionError(f"{name}: expected joints of shape (..., {NUM_JOINTS}, 3), got {shape}")


def rotate_xz(points: np.ndarray, yaw: float | np.ndarray) -> np.ndarray:
    """Floor coordinates (..., 2) as (x, z) turned by ``yaw`` radians about +Y (right-handed: +Z turns towards
    +X); the heading a motion's features start from is +Z."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([points[..., 0] * c + points[..., 1] * s, -points[..., 0] * s + points[..., 1] * c], -1)


def facing_direction(joints: Array, face_joints: tuple[int, int, int, int] = FACE_JOINTS) -> Array:
    """Unit horizontal forward direction (..., 3): up x ((r_hip - l_hip) + (r_shoulder - l_shoulder))."""
    return normalize(_forward_unnormalized(joints, face_joints))


def _forward_unnormalized(joints: Array, face_joints: tuple[int, int, int, int]) -> Array:
    # HumanML3D normalizes `across` in 3D, takes up x across, and smooths that before normalizing
    # again; keeping the same order keeps smoothed headings identical.
    r_hip, l_hip, r_sdr, l_sdr = face_joints
    across = (joints[..., r_hip, :] - joints[..., l_hip, :]) + (joints[..., r_sdr, :] - joints[..., l_sdr, :])
    across = normalize(across)
    # up x across with up = +Y is (across_z, 0, -across_x)
    zero = 0 * across[..., 0]
    return _stack([across[..., 2], zero, -across[..., 0]])


class Skeleton:
    """Rest offsets (22, 3) plus HumanML3D's chain-wise inverse and forward kinematics.

    `offsets[j]` is the rest vector from `PARENTS[j]` to `j` (row 0 is ignored). Inverse
    kinematics uses only their directions; forward kinematics uses them as bone vectors.
    """

    def __init__(
        self,
        offsets: Array | None = None,
        chains: tuple[tuple[int, ...], ...] = KINEMATIC_CHAINS,
    ) -> None:
        offsets = REST_DIRECTIONS.copy() if offsets is None else np.asarray(offsets, dtype=np.float64)
        if offsets.shape != (NUM_JOINTS, 3):
            raise TrustmotionError(f"Skeleton offsets: expected shape ({NUM_JOINTS}, 3), got {offsets.shape}")
        self.offsets = offsets
        self.chains = chains
        self.parents = _parents_from_chains(chains, NUM_JOINTS)
        lengths = np.linalg.norm(offsets, axis=-1, keepdims=True)
        self.directions = np.where(lengths > 0, offsets / np.maximum(lengths, 1e-12), 0.0)
        self.directions[0] = 0.0

    def get_offsets_from_joints(self, joints_frame: Array) -> np.ndarray:
        """Offsets (22, 3): this skeleton's rest directions scaled by the bone lengths of one frame."""
        joints_frame = np.asarray(joints_frame, dtype=np.float64)
        if joints_frame.shape != (NUM_JOINTS, 3):
            raise TrustmotionError(
                f"get_offsets_from_joints: expected one frame ({NUM_JOINTS}, 3), got {joints_frame.shape}"
            )
        parents = np.array(self.parents[1:])
        lengths = np.linalg.norm(joints_frame[1:] - joints_frame[parents], axis=-1)
        out = np.zeros((NUM_JOINTS, 3))
        out[1:] = self.directions[1:] * lengths[:, None]
        return out

    def root_rotation(
        self,
        joints: Array,
        face_joints: tuple[int, int, int, int] = FACE_JOINTS,
        smooth_sigma: float = 0.0,
    ) -> Array:
        """Per-frame Y rotation (T, 4) taking the body's facing direction to +Z.

        `smooth_sigma` > 0 Gaussian-smooths the facing direction over frames (HumanML3D uses 20).
        """
        forward = _forward_unnormalized(joints, face_joints)
        if smooth_sigma > 0:
            from scipy.ndimage import gaussian_filter1d

            fw = forward.detach().cpu().numpy() if is_torch(forward) else forward
            fw = gaussian_filter1d(fw, smooth_sigma, axis=-2, mode="nearest")
            forward = _as_like(fw, forward)
        forward = normalize(forward)
        target = _as_like(np.array([0.0, 0.0, 1.0]), forward) + 0 * forward
        return qbetween(forward, target)

    def inverse_kinematics(
        self,
        joints: Array,
        face_joints: tuple[int, int, int, int] = FACE_JOINTS,
        smooth_sigma: float = 0.0,
        first_root_identity: bool = False,
    ) -> Array:
        """Local rotations (..., T, 22, 4) solving `joints` (..., T, 22, 3), numpy or torch.

        Root: the Y rotation taking the facing direction to +Z (a world-to-body heading).
        Along each chain, the shortest-arc rotation taking the rest direction of each bone to
        its observed direction, expressed relative to the rotation accumulated so far on that
        chain. Twist about a bone is not observable from positions and is left at zero.
        `first_root_identity` sets frame 0's root to identity, as HumanML3D's feature code does.
        """
        _check_joints(joints, "inverse_kinematics joints")
        if not is_torch(joints):
            joints = np.asarray(joints, dtype=np.float64)
        root = self.root_rotation(joints, face_joints, smooth_sigma)
        if first_root_identity:
            ident = qidentity(like=root) + 0 * root[..., :1, :]
            root = _cat_time(ident, root[..., 1:, :])
        rest = _as_like(self.directions, joints)
        quats: list = [None] * NUM_JOINTS
        quats[0] = root
        for chain in self.chains:
            acc = root
            for parent, child in zip(chain[:-1], chain[1:], strict=True):
                bone = joints[..., child, :] - joints[..., parent, :]
                u = rest[child] + 0 * bone
                global_rot = qbetween(u, bone)
                local = qmul(qinv(acc), global_rot)
                quats[child] = local
                acc = global_rot
        return _stack(quats, axis=-2)

    def global_rotations(self, quat: Array) -> Array:
        """Chain-accumulated rotations (..., 22, 4): the rotation applied to each joint's offset."""
        out: list = [None] * NUM_JOINTS
        out[0] = quat[..., 0, :]
        for chain in self.chains:
            acc = quat[..., 0, :]
            for child in chain[1:]:
                acc = qmul(acc, quat[..., child, :])
                out[child] = acc
        return _stack(out, axis=-2)

    def forward_kinematics(self, quat: Array, root_pos: Array, offsets: Array | None = None) -> Array:
        """Joint positions (..., 22, 3) from local rotations (..., 22, 4) and root positions (..., 3).

        `offsets` (22, 3) or (..., 22, 3) replaces this skeleton's rest offsets.
        """
        if quat.shape[-2:] != (NUM_JOINTS, 4):
            raise TrustmotionError(
                f"forward_kinematics quat: expected (..., {NUM_JOINTS}, 4), got {tuple(quat.shape)}"
            )
        if tuple(root_pos.shape) != tuple(quat.shape[:-2]) + (3,):
            raise TrustmotionError(
                f"forward_kinematics root_pos: expected {tuple(quat.shape[:-2]) + (3,)}, "
                f"got {tuple(root_pos.shape)}"
            )
        offs = self.offsets if offsets is None else offsets
        offs = _as_like(offs, quat)
        if not is_torch(quat):
            offs = offs.astype(np.result_type(quat, np.float32))
        root_pos = _as_like(root_pos, quat)
        rots = self.global_rotations(quat)
        pos: list = [None] * NUM_JOINTS
        pos[0] = root_pos
        for chain in self.chains:
            for parent, child in zip(chain[:-1], chain[1:], strict=True):
                pos[child] = pos[parent] + qrot(rots[..., child, :], offs[..., child, :] + 0 * root_pos)
        return _stack(pos, axis=-2)

    def uniform_skeleton(self, joints: np.ndarray, target_offsets: np.ndarray) -> np.ndarray:
        """Retarget joints (T, 22, 3) to the bone lengths of `target_offsets` (22, 3).

        Bone directions are kept (IK then FK); the root trajectory is scaled by the ratio of
        target to source leg length, the leg being joints 5 and 8 of the first frame.
        """
        joints = np.asarray(joints, dtype=np.float64)
        _check_joints(joints, "uniform_skeleton joints", ndim_min=3)
        target_offsets = np.asarray(target_offsets, dtype=np.float64)
        if target_offsets.shape != (NUM_JOINTS, 3):
            raise TrustmotionError(
                f"uniform_skeleton target_offsets: expected ({NUM_JOINTS}, 3), got {target_offsets.shape}"
            )
        src = self.get_offsets_from_joints(joints[0])
        src_leg = sum(np.linalg.norm(src[j]) for j in LEG_SCALE_JOINTS)
        tgt_leg = sum(np.linalg.norm(target_offsets[j]) for j in LEG_SCALE_JOINTS)
        if src_leg <= 0:
            raise TrustmotionError("uniform_skeleton joints: first frame has zero leg length (joints 5, 8)")
        scale = tgt_leg / src_leg
        quat = self.inverse_kinematics(joints)
        # Bone lengths from the target, directions from this skeleton's rest pose.
        tgt = self.directions * np.linalg.norm(target_offsets, axis=-1, keepdims=True)
        return self.forward_kinematics(quat, joints[:, 0] * scale, offsets=tgt)


def _cat_time(a: Array, b: Array) -> Array:
    if is_torch(a):
        import torch

        return torch.cat([a, b], dim=-2)
    return np.concatenate([a, b], axis=-2)


def example_skeleton_joints(data_root: str | Path | None = None) -> np.ndarray:
    """The 22 joints (22, 3) of HumanML3D's example skeleton frame from the shared data folder."""
    from trustmotion.paths import require_data_dir

    path = require_data_dir(data_root) / EXAMPLE_SKELETON_FILE
    if not path.is_file():
        raise TrustmotionError(f"{path} not found: the HumanML3D example skeleton is the retarget target")
    arr = np.load(path)
    if arr.ndim != 2 or arr.shape[0] < NUM_JOINTS or arr.shape[1] != 3:
        raise TrustmotionError(f"{path}: expected (>=22, 3) joints, got {arr.shape}")
    return arr[:NUM_JOINTS].astype(np.float64)


def example_skeleton_offsets(data_root: str | Path | None = None) -> np.ndarray:
    """Target offsets (22, 3) for `uniform_skeleton`: rest directions times the example's bone lengths."""
    return Skeleton().get_offsets_from_joints(example_skeleton_joints(data_root))


def uniform_skeleton(joints: np.ndarray, target_offsets: np.ndarray) -> np.ndarray:
    """`Skeleton().uniform_skeleton(joints, target_offsets)`."""
    return Skeleton().uniform_skeleton(joints, target_offsets)
