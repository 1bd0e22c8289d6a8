"""Map any named skeleton onto the 22 HumanML3D (SMPL) joints.

A spec is 22 entries in SMPL order (`H3D_JOINT_NAMES`). Each entry is a source joint name or a rule that
synthesizes a point: `Midpoint`, `Blend` (weighted affine combination), `AlongBone` (a + t·(b − a), t may
leave [0, 1]), `Offset` (a point moved a fixed distance along the unit direction between two points) and
`LocalPoint` (a point fixed in a joint's own frame; needs the global joint rotations). Rule arguments may
themselves be names or rules.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from trustmotion.errors import TrustmotionError

H3D_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)  # fmt: skip
H3D_PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)


class _Ctx:
    def __init__(self, positions: np.ndarray, names: Sequence[str], rotations: np.ndarray | None):
        self.positions = positions
        self.index = {n: k for k, n in enumerate(names)}
        self.rotations = rotations


@dataclass(frozen=True)
class Blend:
    """Σ w_i · p_i over named points (weights should sum to 1 for a position)."""

    weights: tuple[tuple[object, float], ...]

    def names(self) -> set[str]:
        return set().union(*(_names(src) for src, _ in self.weights))

    def compute(self, ctx: _Ctx) -> np.ndarray:
        return sum(w * _point(src, ctx) for src, w in self.weights)


def Midpoint(a: object, b: object) -> Blend:  # noqa: N802 - reads as a rule constructor in specs
    return Blend(((a, 0.5), (b, 0.5)))


@dataclass(frozen=True)
class AlongBone:
    """a + t · (b − a)."""

    a: object
    b: object
    t: float

    def names(self) -> set[str]:
        return _names(self.a) | _names(self.b)

    def compute(self, ctx: _Ctx) -> np.ndarray:
        pa = _point(self.a, ctx)
        return pa + self.t * (_point(self.b, ctx) - pa)


@dataclass(frozen=True)
class Offset:
    """base + distance · unit(to − frm): e.g. drop a synthesized collar a few cm down the spine."""

    base: object
    frm: object
    to: object
    distance: float

    def names(self) -> set[str]:
        return _names(self.base) | _names(self.frm) | _names(self.to)

    def compute(self, ctx: _Ctx) -> np.ndarray:
        d = _point(self.to, ctx) - _point(self.frm, ctx)
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        return _point(self.base, ctx) + self.distance * d / np.maximum(n, 1e-9)


@dataclass(frozen=True)
class LocalPoint:
    """joint + R_joint · offset, with offset in the joint's local frame (source units)."""

    joint: str
    offset: tuple[float, float, float]

    def names(self) -> set[str]:
        return {self.joint}

    def compute(self, ctx: _Ctx) -> np.ndarray:
        if ctx.rotations is None:
            raise TrustmotionError(f"joint map rule LocalPoint({self.joint!r}) needs global joint rotations")
        k = ctx.index[self.joint]
        return ctx.positions[:, k] + np.einsum("tab,b->ta", ctx.rotations[:, k], np.asarray(self.offset))


def _names(src: object) -> set[str]:
    return {src} if isinstance(src, str) else src.names()  # type: ignore[attr-defined]


def _point(src: object, ctx: _Ctx) -> np.ndarray:
    if isinstance(src, str):
        return ctx.positions[:, ctx.index[src]]
    return src.compute(ctx)  # type: ignore[attr-defined]


def missing_joints(joint_names: Sequence[str], spec: Sequence[object]) -> list[str]:
    """Source joints the spec needs that the skeleton lacks (sorted)."""
    have = set(joint_names)
    need = set().union(*(_names(e) for e in spec))
    return sorted(need - have)


def apply_joint_map(
    positions: np.ndarray,
    joint_names: Sequence[str],
    spec: Sequence[object],
    rotations: np.ndarray | None = None,
    source: str = "skeleton",
) -> np.ndarray:
    """(T, J, 3) positions of a named skeleton -> (T, 22, 3) HumanML3D joints (same units).

    `rotations` (T, J, 3, 3) global joint rotations are needed only by LocalPoint rules."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3 or positions.shape[1] != len(joint_names):
        raise TrustmotionError(
            f"{source}: positions must be (T, {len(joint_names)}, 3) for {len(joint_names)} joint names, "
            f"got {positions.shape}"
        )
    if len(spec) != len(H3D_JOINT_NAMES):
        raise TrustmotionError(f"joint map spec must have {len(H3D_JOINT_NAMES)} entries, got {len(spec)}")
    missing = missing_joints(joint_names, spec)
    if missing:
        raise TrustmotionError(f"{source}: joint map needs joints the skeleton lacks: {', '.join(missing)}")
    ctx = _Ctx(positions, joint_names, rotations)
    return np.stack([_point(e, ctx) for e in spec], axis=1)


# ----------------------------------------------------------------------------------------- Bandai
# Exactly the table of shared/data/README.md; spine2 does not exist in Bandai and is the Spine–Chest midpoint.
BANDAI_SPEC: tuple[object, ...] = (
    "Hips", "UpperLeg_L", "UpperLeg_R", "Spine", "LowerLeg_L", "LowerLeg_R", Midpoint("Spine", "Chest"),
    "Foot_L", "Foot_R", "Chest", "Toes_L", "Toes_R", "Neck", "Shoulder_L", "Shoulder_R", "Head",
    "UpperArm_L", "UpperArm_R", "LowerArm_L", "LowerArm_R", "Hand_L", "Hand_R",
)  # fmt: skip
BANDAI_UNIT_TO_METRES = 0.01  # Bandai BVH files are in centimetres


def scale_motion(motion, factor: float):
    """A copy of a bvh.Motion with every length multiplied by `factor`."""
    return replace(
        motion,
        offsets=motion.offsets * factor,
        translations=motion.translations * factor,
        positions=motion.positions * factor,
        end_sites={k: v * factor for k, v in motion.end_sites.items()},
    )


def bandai_to_metres(motion):
    """A Bandai bvh.Motion (centimetres) converted to metres."""
    return scale_motion(motion, BANDAI_UNIT_TO_METRES)


def bandai_joints(motion, dst_fps: float | None = 20.0) -> np.ndarray:
    """Bandai bvh.Motion (cm, 30 fps, Y up, walking along +Z) -> (T', 22, 3) metres at `dst_fps`
    (None keeps the source rate). Bandai already uses HumanML3D's axes, so no rotation is applied.
    Frames are resampled by slerping the joint rotations (see bvh.resample_motion)."""
    from trustmotion.motion.bvh import resample_motion

    if dst_fps is not None:
        motion = resample_motion(motion, dst_fps)  # in rotation space, so bones keep their length
    return apply_joint_map(motion.positions * BANDAI_UNIT_TO_METRES, motion.joint_names, BANDAI_SPEC,
                           source=motion.source)


# ----------------------------------------------------------------------------------------- CMU (Xia)
# The 31-joint CMU skeleton of the Xia style clips. CMU's spine is short: Spine1 carries the neck and the
# zero-length shoulder joints, so it plays spine3; spine2 is the Spine–Spine1 midpoint; collars are half-way
# from Spine1 to the arm roots (the CMU *Shoulder joints sit at Spine1 itself).
CMU_SPEC: tuple[object, ...] = (
    "Hips", "LeftUpLeg", "RightUpLeg", "Spine", "LeftLeg", "RightLeg", Midpoint("Spine", "Spine1"),
    "LeftFoot", "RightFoot", "Spine1", "LeftToeBase", "RightToeBase", "Neck1",
    Midpoint("Spine1", "LeftArm"), Midpoint("Spine1", "RightArm"), "Head", "LeftArm", "RightArm",
    "LeftForeArm", "RightForeArm", "LeftHand", "RightHand",
)  # fmt: skip
CMU_UNIT_TO_METRES = 0.0254 / 0.45  # CMU ASF length unit: 1/0.45 inch
