"""Motion on a user's own rig: 22 HumanML3D joints written onto any BVH skeleton (``trustmotion export --rig``).

The rig file gives the skeleton: joint names, hierarchy, rest OFFSETs (bone lengths and rest pose), channel
orders, End Sites, units and up axis (detected from its frames, often a single T-pose, or given). Its joints are
mapped to the 22 by ``joint_map.detect_rig`` or a YAML joint map, as for importing. The motion is scaled to
the rig's leg length (so a shorter character takes shorter steps, feet on the floor). Rotations are then solved
top-down so the rig's bones point along the motion's: a joint turns the first mapped joints below it (its
"anchors") to the directions they have in the motion from its own mapped joint (or the mapped joint it sits
below), by the shortest arc from the rest direction when it has one anchor and by the best rigid fit (Kabsch)
when it has several. Joints solved are the root, the mapped joints, joints where
several anchors branch, and joints at their parent's place (CMU's LHipJoint, LowerBack, Neck, LeftShoulder:
they take up what the rigid fit of their parent leaves); every other joint (fingers, twist bones, ends) keeps
its rest pose relative to its parent. The root's position puts the pelvis where the motion has it.

Where the rig's bones have the motion's lengths (a clip imported from the same rig) the joints come back to
rounding; where they differ (a generated motion has HumanML3D's proportions) the pose is kept, bone by bone,
and positions differ by the proportions: the distance of each of the 22 joints from the scaled motion's is
reported in cm, and the angle of each bone from the motion's in degrees.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trustmotion.errors import OutputExistsError, TrustmotionError
from trustmotion.motion.bvh import (
    Motion,
    forward_kinematics,
    global_rotations,
    kabsch,
    matrix_to_euler,
    read_bvh,
    write_motion_bvh,
)
from trustmotion.motion.joint_map import (
    CO_LOCATED,
    H3D_JOINT_NAMES,
    H3D_PARENTS,
    LENGTH_UNITS,
    Z_UP_TO_Y_UP,
    RigMap,
    apply_joint_map,
    detect_rig,
    detect_units,
    detect_up,
    missing_joints,
    read_joint_map,
)


@dataclass(frozen=True)
class Rig:
    """A user's skeleton read from a BVH file, with its map to the 22 joints, unit and up axis."""

    skeleton: Motion  # the file as read (its frames serve detection only)
    map: RigMap
    units: str
    metres_per_unit: float
    up: str  # "y" or "z"
    path: Path
    leg: float  # metres, hip -> knee -> ankle (joints whose offset is under 1% of it sit at their parent's place)

    def report(self) -> dict:
        return {"rig": str(self.path), **self.map.report(), "units": self.units, "up": self.up}


def read_rig(path: str | Path, joint_map: str | Path | None = None, units: str = "auto", up: str = "auto") -> Rig:
    """The rig in a BVH file; ``joint_map`` a YAML map (None: detect), ``units``/``up`` "auto" or given."""
    path = Path(path)
    skeleton = read_bvh(path)
    if joint_map is not None:
        spec = read_joint_map(joint_map)
        lacking = missing_joints(skeleton.joint_names, spec)
        if lacking:
            raise TrustmotionError(f"{path}: the joint map {joint_map} names joints the rig lacks: "
                                   + ", ".join(lacking))
        rig_map = RigMap(f"joint map {joint_map}", spec)
    else:
        try:
            rig_map = detect_rig(skeleton)
        except TrustmotionError as e:
            raise TrustmotionError(f"{path}: {e}") from None
    root_channels = skeleton.channels[skeleton.parents.index(-1)]
    if sum(c.endswith("position") for c in root_channels) != 3:
        raise TrustmotionError(f"{path}: the rig's root has no X, Y and Z position channels, so it cannot move")
    joints = _mapped(skeleton, rig_map, skeleton.positions, global_rotations(skeleton))
    leg = leg_length(joints)
    try:
        if units == "auto":
            units, factor = detect_units(joints)
        elif units in LENGTH_UNITS:
            factor = LENGTH_UNITS[units]
        else:
            raise TrustmotionError(f"units must be auto or one of {', '.join(LENGTH_UNITS)}, not {units!r}")
        if up == "auto":
            up = detect_up(joints * factor)
        elif up not in ("y", "z"):
            raise TrustmotionError(f"up must be auto, y or z, not {up!r}")
    except TrustmotionError as e:
        raise TrustmotionError(f"{path}: {e}") from None
    return Rig(skeleton, rig_map, units, factor, up, path, leg * factor)


def _mapped(skeleton: Motion, rig_map: RigMap, positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    end_sites = {skeleton.joint_names[k]: v for k, v in skeleton.end_sites.items()}
    return apply_joint_map(positions, skeleton.joint_names, rig_map.spec, rotations=rotations,
                           source=skeleton.source, end_sites=end_sites)  # fmt: skip


@dataclass
class Retargeted:
    motion: Motion  # on the rig, in its units and axes
    errors_cm: dict[str, dict[str, float]]  # per HumanML3D joint: mean and max distance from the motion's
    bone_errors_deg: dict[str, dict[str, float]]  # per HumanML3D bone (named by its child): angle from the motion's
    scale: float  # the factor the motion was scaled by to the rig's size (1.0 without scaling)

    @property
    def max_error_cm(self) -> float:
        return max(e["max"] for e in self.errors_cm.values())

    def report(self) -> dict:
        return {"scale": round(self.scale, 4), "max_error_cm": self.max_error_cm, "errors_cm": self.errors_cm,
                "bone_errors_deg": self.bone_errors_deg}


def leg_length(joints: np.ndarray) -> float:
    """Median over frames of the left leg, hip -> knee -> ankle, of (T, 22, 3) joints."""
    j = np.asarray(joints, dtype=np.float64)
    return float(np.median(np.linalg.norm(j[:, 1] - j[:, 4], axis=-1) + np.linalg.norm(j[:, 4] - j[:, 7], axis=-1)))


def retarget(joints: np.ndarray, rig: Rig, fps: float = 20.0, scale: bool = True) -> Retargeted:
    """(T, 22, 3) joints in metres, Y up, onto ``rig`` (see the module doc). ``scale``: first scale the motion
    about the origin by the rig's leg length over the motion's, so a shorter character takes shorter steps and
    keeps its feet on the floor; errors are then measured against the scaled motion."""
    from trustmotion.motion.quaternion import qbetween, quat_to_matrix

    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 3 or j.shape[1:] != (22, 3) or len(j) < 1 or not np.isfinite(j).all():
        raise TrustmotionError(f"retarget: expected finite (T, 22, 3) joints, got {j.shape}")
    if not np.isfinite(fps) or fps <= 0:
        raise TrustmotionError(f"retarget: fps must be positive, got {fps!r}")
    sk = rig.skeleton
    factor = rig.leg / leg_length(j) if scale else 1.0
    j = j * factor
    # the motion in the rig's axes and units: Z up is (x, y, z) -> (x, -z, y), the inverse of the import's turn
    targets = (j @ Z_UP_TO_Y_UP if rig.up == "z" else j) / rig.metres_per_unit
    n, t = sk.n_joints, len(j)
    target_of: dict[int, int] = {}
    for h, entry in enumerate(rig.map.spec):
        if isinstance(entry, str):
            target_of.setdefault(sk.joint_names.index(entry), h)
    children = [[c for c in range(n) if sk.parents[c] == k] for k in range(n)]

    def anchors(k: int) -> list[tuple[int, np.ndarray]]:
        """The first mapped joints below k, with their rest vectors from k (joints between them at rest)."""
        out = []
        for c in children[k]:
            if c in target_of:
                out.append((c, sk.offsets[c].copy()))
            else:
                out.extend((m, sk.offsets[c] + r) for m, r in anchors(c))
        return out

    lengths = np.linalg.norm(sk.offsets, axis=-1)
    root = sk.parents.index(-1)
    pos = np.empty((t, n, 3))
    glob = np.empty((t, n, 3, 3))
    translations = np.broadcast_to(sk.offsets, (t, n, 3)).copy()
    eye = np.broadcast_to(np.eye(3), (t, 3, 3))
    base: list[int | None] = [None] * n
    for k in range(n):  # parents come before children
        parent = sk.parents[k]
        g_parent = eye if parent < 0 else glob[:, parent]
        below = anchors(k)
        at_parent = lengths[k] * rig.metres_per_unit < CO_LOCATED * rig.leg
        solve = len(sk.rotation_orders[k]) == 3 and (k == root or k in target_of or len(below) >= 2 or at_parent)
        if k == root:
            if k in target_of:
                pos[:, k] = targets[:, target_of[k]]
            else:  # an unmapped root (Bandai's joint_Root, Unreal's root) moves so the first joint below lands
                if not below:
                    raise TrustmotionError(f"{rig.path}: no mapped joint below the rig's root")
                first, rest = below[0]
                pos[:, k] = targets[:, target_of[first]] - rest
                solve = False
            translations[:, k] = pos[:, k]
        else:
            pos[:, k] = pos[:, parent] + np.einsum("tab,b->ta", g_parent, sk.offsets[k])
        # aim along the motion's own bones: from the target of k, or of the mapped joint k sits below
        base[k] = k if k in target_of else (base[parent] if parent >= 0 else None)
        origin = pos[:, k] if base[k] is None else targets[:, target_of[base[k]]]
        if not solve or not below:
            glob[:, k] = g_parent
        elif len(below) == 1:
            (m, rest), = below
            aim = np.einsum("tba,tb->ta", g_parent, targets[:, target_of[m]] - origin)  # parent^T · aim
            glob[:, k] = g_parent @ quat_to_matrix(qbetween(np.broadcast_to(rest, aim.shape), aim))
        else:
            rests = np.stack([r for _, r in below])
            seen = np.stack([targets[:, target_of[m]] - origin for m, _ in below], axis=1)
            glob[:, k] = kabsch(rests, seen)
    local = glob.copy()
    for k in range(n):
        if sk.parents[k] >= 0:
            local[:, k] = np.swapaxes(glob[:, sk.parents[k]], 1, 2) @ glob[:, k]
    rotations = np.zeros((t, n, 3))
    for order in set(sk.rotation_orders):
        ks = [k for k, o in enumerate(sk.rotation_orders) if o == order]
        if len(order) == 3:
            euler = matrix_to_euler(local[:, ks].reshape(-1, 3, 3), order).reshape(t, len(ks), 3)
            rotations[:, ks] = np.degrees(np.unwrap(np.radians(euler), axis=0))  # continuous curves
    positions, glob = forward_kinematics(sk.parents, translations, local)
    motion = Motion(list(sk.joint_names), list(sk.parents), sk.offsets.copy(), [list(c) for c in sk.channels],
                    rotations, list(sk.rotation_orders), translations, positions, float(fps),
                    f"{sk.source} (retargeted)", dict(sk.end_sites))  # fmt: skip
    got = _mapped(sk, rig.map, positions, glob)
    dist = np.linalg.norm(got - targets, axis=-1) * rig.metres_per_unit * 100.0
    errors = {h: {"mean": round(float(dist[:, k].mean()), 3), "max": round(float(dist[:, k].max()), 3)}
              for k, h in enumerate(H3D_JOINT_NAMES)}  # fmt: skip
    bones = {}
    for k, h in enumerate(H3D_JOINT_NAMES[1:], start=1):
        a, b = got[:, k] - got[:, H3D_PARENTS[k]], targets[:, k] - targets[:, H3D_PARENTS[k]]
        cos = (a * b).sum(-1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-12)
        deg = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        bones[h] = {"mean": round(float(deg.mean()), 2), "max": round(float(deg.max()), 2)}
    return Retargeted(motion, errors, bones, factor)


def write_on_rig(joints: np.ndarray, path: str | Path, rig: Rig, fps: float = 20.0, scale: bool = True,
                 overwrite: bool = False) -> Retargeted:  # fmt: skip
    """``retarget`` and write the result as a BVH in the rig's skeleton; an existing file is kept unless
    ``overwrite`` (checked before solving)."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(path)
    result = retarget(joints, rig, fps, scale=scale)
    write_motion_bvh(result.motion, path, overwrite=overwrite)
    return result
