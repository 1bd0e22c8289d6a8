"""HumanML3D's 263-dimensional motion features: computing them from joints and back.

Layout per frame (FEATURE_GROUPS): root angular velocity about Y, root XZ velocity in the
root frame, root height, root-relative joint positions (joints 1..21), 6D rotations (joints
1..21), local joint velocities (22 joints), foot contacts (left 7, 10; right 8, 11).
A clip of T joint frames gives T - 1 feature frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from trustmotion.errors import TrustmotionError
from trustmotion.motion.quaternion import (
    Array,
    _as_like,
    _stack,
    is_torch,
    qbetween,
    qinv,
    qmul,
    qrot,
    quat_to_cont6d,
)
from trustmotion.motion.skeleton import (
    LEFT_FOOT_JOINTS,
    MIRROR_INDEX,
    NUM_JOINTS,
    RIGHT_FOOT_JOINTS,
    Skeleton,
    example_skeleton_offsets,
    facing_direction,
)

FEATURE_DIM = 263
FPS = 20
FOOT_CONTACT_THRESHOLD = 0.002
# HumanML3D smooths the facing direction over frames with this Gaussian sigma (in frames).
HEADING_SMOOTH_SIGMA = 20.0
# The per-frame heading inside HumanML3D's feature code takes the hip vector the other way round
# (left - right) while the shoulders stay right - left: (1, 2, 17, 16) instead of FACE_JOINTS.
# Checked on new_joint_vecs/012314: only this reproduces the stored root angular velocity.
# The first-frame alignment to +Z does use FACE_JOINTS.
HEADING_FACE_JOINTS = (1, 2, 17, 16)

FEATURE_GROUPS: dict[str, slice] = {
    "root_rot_vel": slice(0, 1),
    "root_lin_vel": slice(1, 3),
    "root_y": slice(3, 4),
    "ric": slice(4, 67),
    "rot6d": slice(67, 193),
    "local_vel": slice(193, 259),
    "foot_contact": slice(259, 263),
}


def _describe_bad_values(arr: Any) -> str | None:
    if is_torch(arr):
        import torch

        finite = torch.isfinite(arr)
        if bool(finite.all()):
            return None
        n_nan = int(torch.isnan(arr).sum())
    else:
        finite = np.isfinite(arr)
        if finite.all():
            return None
        n_nan = int(np.isnan(arr).sum())
    n_bad = int((~finite).sum())
    return f"{n_nan} NaN and {n_bad - n_nan} infinite values"


def _numeric(arr: Any, name: str) -> Any:
    """A torch tensor as is, anything else as a numeric numpy array, or one clear error."""
    if is_torch(arr):
        return arr
    try:
        arr = np.asarray(arr, dtype=np.float64) if not isinstance(arr, np.ndarray) else arr
    except (TypeError, ValueError) as exc:
        raise TrustmotionError(f"{name}: not a numeric array ({exc})") from None
    if not np.issubdtype(arr.dtype, np.number):
        raise TrustmotionError(f"{name}: expected a numeric array, got dtype {arr.dtype}")
    return arr


def validate_features(arr: Any, name: str = "features") -> Any:
    """`arr` unchanged if it is (..., T, 263) with T >= 1 and all values finite; else TrustmotionError.

    numpy-convertible inputs come back as float arrays; torch tensors come back as they are.
    """
    arr = _numeric(arr, name)
    shape = tuple(arr.shape)
    if len(shape) < 2 or shape[-1] != FEATURE_DIM:
        raise TrustmotionError(f"{name}: expected HumanML3D features of shape (..., T, 263), got {shape}")
    if shape[-2] < 1:
        raise TrustmotionError(f"{name}: has no frames (shape {shape})")
    bad = _describe_bad_values(arr)
    if bad:
        raise TrustmotionError(f"{name}: contains {bad}")
    return arr


def validate_joints(arr: Any, name: str = "joints", min_frames: int = 1) -> Any:
    """`arr` unchanged if it is (..., T, 22, 3) with T >= min_frames and finite; else TrustmotionError."""
    arr = _numeric(arr, name)
    shape = tuple(arr.shape)
    if len(shape) < 3 or shape[-2:] != (NUM_JOINTS, 3):
        raise TrustmotionError(f"{name}: expected joints of shape (..., T, 22, 3), got {shape}")
    if shape[-3] < min_frames:
        raise TrustmotionError(f"{name}: needs at least {min_frames} frames, got {shape[-3]}")
    bad = _describe_bad_values(arr)
    if bad:
        raise TrustmotionError(f"{name}: contains {bad}")
    return arr


def _resolve_offsets(target_offsets: Any, data_root: str | Path | None) -> np.ndarray:
    if target_offsets is None:
        # require_data_dir / example_skeleton_offsets raise TrustmotionError when the file is missing.
        return example_skeleton_offsets(data_root)
    offs = np.asarray(target_offsets, dtype=np.float64)
    if offs.shape != (NUM_JOINTS, 3):
        raise TrustmotionError(f"target_offsets: expected shape ({NUM_JOINTS}, 3), got {offs.shape}")
    return offs


def _foot_contacts(positions: np.ndarray, threshold: float) -> np.ndarray:
    """(T-1, 4) contacts: squared displacement of each foot joint between frames below `threshold`."""
    disp = ((positions[1:] - positions[:-1]) ** 2).sum(-1)  # (T-1, 22)
    feet = list(LEFT_FOOT_JOINTS) + list(RIGHT_FOOT_JOINTS)
    return (disp[:, feet] < threshold).astype(np.float64)


def canonicalize_joints(joints: np.ndarray, target_offsets: np.ndarray | None = None, data_root=None):
    """HumanML3D's position preprocessing: uniform skeleton, floor at min Y, first root XZ at the
    origin, first frame facing +Z. Returns float64 (T, 22, 3)."""
    j = np.asarray(validate_joints(joints, "joints", min_frames=1), dtype=np.float64)
    if j.ndim != 3:
        raise TrustmotionError(f"joints: expected one clip (T, 22, 3), got {j.shape}")
    offsets = _resolve_offsets(target_offsets, data_root)
    pos = Skeleton().uniform_skeleton(j, offsets)
    pos[..., 1] -= pos[..., 1].min()
    pos -= pos[0, 0] * np.array([1.0, 0.0, 1.0])
    q0 = qbetween(facing_direction(pos[0]), np.array([0.0, 0.0, 1.0]))
    return qrot(np.broadcast_to(q0, pos.shape[:-1] + (4,)), pos)


def joints_to_features(
    joints: np.ndarray,
    target_offsets: np.ndarray | None = None,
    foot_threshold: float = FOOT_CONTACT_THRESHOLD,
    data_root: str | Path | None = None,
    heading_wrap_fix: bool = True,
) -> np.ndarray:
    """HumanML3D features (T-1, 263) float32 from world joints (T, 22, 3), Y up.

    Any length unit works (the uniform-skeleton step rescales by leg length to the target's metres),
    and neither the start position nor the initial heading matters.

    `target_offsets` (22, 3) is the uniform-skeleton target; by default the example skeleton
    from the shared data folder (`data_root`, else the default one). Vectorized over frames.
    `heading_wrap_fix=False` reproduces HumanML3D's sign error in the root angular velocity on
    frames where the heading crosses +-pi; with the default, features_to_joints gives back the
    canonicalized input exactly.
    """
    j = validate_joints(joints, "joints", min_frames=2)
    if is_torch(j):
        j = j.detach().cpu().numpy()
    pos = canonicalize_joints(j, target_offsets, data_root)  # global positions, (T, 22, 3)
    t = pos.shape[0]
    contacts = _foot_contacts(pos, foot_threshold)

    quat = Skeleton().inverse_kinematics(
        pos, face_joints=HEADING_FACE_JOINTS, smooth_sigma=HEADING_SMOOTH_SIGMA, first_root_identity=True
    )
    cont6d = quat_to_cont6d(quat)  # (T, 22, 6)
    r_rot = quat[:, 0]  # world -> body-heading rotation per frame

    root_vel = qrot(r_rot[1:], pos[1:, 0] - pos[:-1, 0])
    r_vel = qmul(r_rot[1:], qinv(r_rot[:-1]))
    if heading_wrap_fix:
        # When the heading crosses +-pi the two root quaternions lie in opposite hemispheres and the
        # relative one has w < 0; HumanML3D keeps it, so arcsin below flips the sign of that frame's
        # turn (seen in extra/000612, frame 142) and the recovered motion jerks. q and -q are the
        # same rotation, so taking w >= 0 is exact.
        r_vel = np.where(r_vel[:, :1] < 0, -r_vel, r_vel)
    # Y component of the relative heading quaternion: arcsin gives half the turn angle, which is
    # what features_to_joints integrates (it builds (cos a, 0, sin a, 0) from the sum).
    rot_vel = np.arcsin(np.clip(r_vel[:, 2], -1.0, 1.0))

    rel = pos - pos[:, :1] * np.array([1.0, 0.0, 1.0])
    ric = qrot(np.broadcast_to(r_rot[:, None], rel.shape[:-1] + (4,)), rel)
    local_vel = qrot(
        np.broadcast_to(r_rot[:-1, None], (t - 1, NUM_JOINTS, 4)),
        pos[1:] - pos[:-1],
    )
    feats = np.concatenate(
        [
            rot_vel[:, None],
            root_vel[:, [0, 2]],
            ric[:-1, 0, 1:2],
            ric[:-1, 1:].reshape(t - 1, -1),
            cont6d[:-1, 1:].reshape(t - 1, -1),
            local_vel.reshape(t - 1, -1),
            contacts,
        ],
        axis=-1,
    )
    return feats.astype(np.float32)


def _cat(xs: list, axis: int) -> Any:
    if is_torch(xs[0]):
        import torch

        return torch.cat(xs, dim=axis)
    return np.concatenate(xs, axis=axis)


def _cumsum(x: Any, axis: int) -> Any:
    return x.cumsum(dim=axis) if is_torch(x) else np.cumsum(x, axis=axis)


def recover_root(features: Array) -> tuple[Array, Array]:
    """Root heading quaternions (..., T, 4) and root positions (..., T, 3) from features."""
    f = features
    zero = 0 * f[..., :1, 0]
    ang = _cumsum(_cat([zero, f[..., :-1, 0]], axis=-1), axis=-1)
    c = ang.cos() if is_torch(ang) else np.cos(ang)
    s = ang.sin() if is_torch(ang) else np.sin(ang)
    z = 0 * ang
    r_quat = _stack([c, z, s, z])
    vx = _cat([zero, f[..., :-1, 1]], axis=-1)
    vz = _cat([zero, f[..., :-1, 2]], axis=-1)
    vel = qrot(qinv(r_quat), _stack([vx, z, vz]))
    xz = _cumsum(vel, axis=-2)
    root = _stack([xz[..., 0], f[..., 3], xz[..., 2]])
    return r_quat, root


def features_to_joints(features: Array) -> Array:
    """Joints (..., T, 22, 3) from features (..., T, 263) (HumanML3D's recover_from_ric).

    numpy in -> numpy out, torch in -> torch out (differentiable).
    """
    f = validate_features(features, "features")
    if not is_torch(f) and not np.issubdtype(f.dtype, np.floating):
        f = f.astype(np.float64)
    r_quat, root = recover_root(f)
    local = f[..., 4:67].reshape(tuple(f.shape[:-1]) + (NUM_JOINTS - 1, 3))
    inv = qinv(r_quat)[..., None, :]
    inv = inv.expand(local.shape[:-1] + (4,)) if is_torch(inv) else np.broadcast_to(inv, local.shape[:-1] + (4,))
    world = qrot(inv, local)
    offset = _stack([root[..., 0], 0 * root[..., 1], root[..., 2]])[..., None, :]
    return _cat([root[..., None, :], world + offset], axis=-2)


# Per-group index permutations and sign flips for left/right mirroring (X negated).
def _mirror_plan() -> tuple[np.ndarray, np.ndarray]:
    perm = np.arange(FEATURE_DIM)
    sign = np.ones(FEATURE_DIM)
    sign[0] = -1.0  # turning left <-> right
    sign[1] = -1.0  # root X velocity
    joints21 = [MIRROR_INDEX[j] - 1 for j in range(1, NUM_JOINTS)]
    for k, src in enumerate(joints21):
        base, sbase = 4 + 3 * k, 4 + 3 * src
        perm[base : base + 3] = np.arange(sbase, sbase + 3)
        sign[base] = -1.0
        base, sbase = 67 + 6 * k, 67 + 6 * src
        perm[base : base + 6] = np.arange(sbase, sbase + 6)
        # M R M with M = diag(-1, 1, 1): column 0 -> (x, -y, -z), column 1 -> (-x, y, z)
        sign[base : base + 6] = [1.0, -1.0, -1.0, -1.0, 1.0, 1.0]
    for k in range(NUM_JOINTS):
        base, sbase = 193 + 3 * k, 193 + 3 * MIRROR_INDEX[k]
        perm[base : base + 3] = np.arange(sbase, sbase + 3)
        sign[base] = -1.0
    perm[259:263] = [261, 262, 259, 260]  # left feet <-> right feet
    return perm, sign


_MIRROR_PERM, _MIRROR_SIGN = _mirror_plan()


def mirror_features(features: Array) -> Array:
    """Features of the left/right mirrored motion (X negated), same shape and type."""
    f = validate_features(features, "features")
    sign = _as_like(_MIRROR_SIGN, f)
    if is_torch(f):
        import torch

        perm = torch.as_tensor(_MIRROR_PERM, device=f.device)
        return f.index_select(-1, perm) * sign
    return f[..., _MIRROR_PERM] * sign.astype(f.dtype)


def mirror_joints(joints: Array) -> Array:
    """Joints (..., 22, 3) mirrored: X negated and left/right joints swapped."""
    if tuple(joints.shape[-2:]) != (NUM_JOINTS, 3):
        raise TrustmotionError(f"joints: expected shape (..., 22, 3), got {tuple(joints.shape)}")
    sign = _as_like(np.array([-1.0, 1.0, 1.0]), joints)
    if is_torch(joints):
        import torch

        return joints.index_select(-2, torch.as_tensor(MIRROR_INDEX, device=joints.device)) * sign
    return joints[..., list(MIRROR_INDEX), :] * sign.astype(np.result_type(joints, np.float32))


def group_average_std(std: np.ndarray) -> np.ndarray:
    """Replace each feature group's std by the group's mean std (HumanML3D's Std.npy convention)."""
    out = np.array(std, dtype=np.float64, copy=True)
    for sl in FEATURE_GROUPS.values():
        out[sl] = out[sl].mean()
    return out


def feature_statistics(clips: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and group-averaged std (263,) over all frames of `clips` ((T, 263) each)."""
    if len(clips) == 0:
        raise TrustmotionError("feature_statistics: no clips given")
    total = 0
    s1 = np.zeros(FEATURE_DIM)
    s2 = np.zeros(FEATURE_DIM)
    # Two passes in float64 so 400k frames need no concatenated copy and lose no precision.
    for i, c in enumerate(clips):
        c = validate_features(c, f"clips[{i}]")
        if c.ndim != 2:
            raise TrustmotionError(f"clips[{i}]: expected (T, 263), got {c.shape}")
        total += c.shape[0]
        s1 += c.sum(0, dtype=np.float64)
    mean = s1 / total
    for c in clips:
        s2 += ((np.asarray(c, dtype=np.float64) - mean) ** 2).sum(0)
    std = np.sqrt(s2 / total)
    return mean.astype(np.float32), group_average_std(std).astype(np.float32)


def evaluator_statistics(mean: np.ndarray, std: np.ndarray, feat_bias: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Evaluator normalization: `std` with root dims 0:4 and foot contacts 259:263 divided by `feat_bias`."""
    mean = np.asarray(mean)
    std = np.array(std, copy=True)
    if mean.shape != (FEATURE_DIM,) or std.shape != (FEATURE_DIM,):
        raise TrustmotionError(f"evaluator_statistics: expected (263,) mean/std, got {mean.shape}, {std.shape}")
    if feat_bias <= 0:
        raise TrustmotionError(f"evaluator_statistics: feat_bias must be positive, got {feat_bias}")
    std[0:4] = std[0:4] / feat_bias
    std[259:263] = std[259:263] / feat_bias
    return mean.copy(), std
