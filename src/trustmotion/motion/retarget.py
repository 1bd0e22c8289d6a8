"""Motion on a user's own rig: 22 HumanML3D joints written onto any BVH skeleton (``trustmotion export --rig``).

The rig file gives the skeleton: joint names, hierarchy, rest translations (bone lengths and rest pose: the
OFFSETs, or for a joint with position channels the values in them, as ``bvh.read_bvh`` reads them), channel
orders, End Sites, units and up axis (detected from its frames, often a single T-pose, or given). Its joints are
mapped to the 22 by ``joint_map.detect_rig`` or a YAML joint map, and converted and checked, as for importing
(``joint_map.map_motion``). The motion is scaled to the rig's leg length (so a shorter character takes shorter
steps, feet on the floor). Rotations are then solved top-down so the rig's bones point along the motion's: a
joint turns its "anchors" -- the first mapped joints below it, and the points the map fixes in its own frame (an
End Site standing in for a toe, a local point) -- to the directions they have in the motion from its own mapped
joint (or the mapped joint it sits at), by the shortest arc from the rest direction when it has one anchor and by
the best rigid fit (Kabsch) when it has several (``bvh.aim_rotation``). Joints solved are the root, the mapped
joints, joints carrying a mapped point, joints where several anchors branch, and joints at their parent's place
(CMU's LHipJoint, LowerBack, Neck, LeftShoulder: they take up what the rigid fit of their parent leaves); every
other joint (fingers, twist bones, ends) keeps its rest pose relative to its parent. A joint with one or two
rotation channels (a hinge) is turned as far as its axes allow toward the same directions (best angles about
each axis in turn); one without rotation channels stays at rest. The root's position puts the pelvis where the
motion has it.

Where the rig's bones have the motion's lengths (a clip imported from the same rig) the joints come back to
rounding; where they differ (a generated motion has HumanML3D's proportions) the pose is kept, bone by bone,
and positions differ by the proportions: the distance of each of the 22 joints from the scaled motion's is
reported in cm, and the angle of each bone from the motion's in degrees. Joints whose channels cannot turn
their bones where the motion's point are reported apart (``Retargeted.limited``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trustmotion.errors import OutputExistsError, TrustmotionError
from trustmotion.motion.bvh import (
    Motion,
    aim_rotation,
    euler_to_matrix,
    forward_kinematics,
    matrix_to_euler,
    read_bvh,
    write_motion_bvh,
)
from trustmotion.motion.joint_map import (
    CO_LOCATED,
    H3D_JOINT_NAMES,
    H3D_PARENTS,
    Z_UP_TO_Y_UP,
    EndSite,
    LocalPoint,
    RigMap,
    apply_joint_map,
    map_motion,
    read_joint_map,
    rig_map_of,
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
    """The rig in a BVH file; ``joint_map`` a YAML map (None: detect), ``units``/``up`` "auto" or given. Mapped,
    converted and checked as an imported clip is (``joint_map.map_motion``)."""
    path = Path(path)
    skeleton = read_bvh(path)
    spec = read_joint_map(joint_map) if joint_map is not None else None
    try:
        rig_map = rig_map_of(skeleton, spec, f"joint map {joint_map}")
        root_channels = skeleton.channels[skeleton.parents.index(-1)]
        if sum(c.endswith("position") for c in root_channels) != 3:
            raise TrustmotionError("the rig's root has no X, Y and Z position channels, so it cannot move")
        mapped = map_motion(skeleton, rig_map, units, up)
    except TrustmotionError as e:
        raise TrustmotionError(f"{path}: {e}") from None
    return Rig(skeleton, rig_map, mapped.units, mapped.metres_per_unit, mapped.up, path, leg_length(mapped.joints))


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
    # rig joints to be solved whose rotation channels (fewer than three) cannot point their bones as the motion's:
    # the largest angle (degrees) between a bone they turn and the motion's
    limited: dict[str, float] = field(default_factory=dict)

    @property
    def max_error_cm(self) -> float:
        return max(e["max"] for e in self.errors_cm.values())

    def report(self) -> dict:
        return {"scale": round(self.scale, 4), "max_error_cm": self.max_error_cm, "errors_cm": self.errors_cm,
                "bone_errors_deg": self.bone_errors_deg, "limited_joints_deg": self.limited}


def leg_length(joints: np.ndarray) -> float:
    """Median over frames of the left leg, hip -> knee -> ankle, of (T, 22, 3) joints."""
    j = np.asarray(joints, dtype=np.float64)
    return float(np.median(np.linalg.norm(j[:, 1] - j[:, 4], axis=-1) + np.linalg.norm(j[:, 4] - j[:, 7], axis=-1)))


def rest_translations(skeleton: Motion) -> np.ndarray:
    """(J, 3) each joint's rest translation from its parent: its OFFSET, or where it has position channels the
    median of their values over the frames (Bandai's files keep the bone lengths there and zero OFFSETs would read
    the same); the root's OFFSET for the root."""
    rest = np.median(np.asarray(skeleton.translations, dtype=np.float64), axis=0)
    root = skeleton.parents.index(-1)
    rest[root] = skeleton.offsets[root]
    return rest


_LIMITED_DEG = 0.1  # a hinge whose bones are further than this from the motion's is reported


def retarget(joints: np.ndarray, rig: Rig, fps: float = 20.0, scale: bool = True) -> Retargeted:
    """(T, 22, 3) joints in metres, Y up, onto ``rig`` (see the module doc). ``scale``: first scale the motion
    about the origin by the rig's leg length over the motion's, so a shorter character takes shorter steps and
    keeps its feet on the floor; errors are then measured against the scaled motion."""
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
    rest = rest_translations(sk)
    lengths = np.linalg.norm(rest, axis=-1)
    tol = CO_LOCATED * rig.leg / rig.metres_per_unit  # file units
    target_of: dict[int, int] = {}  # rig joint -> the HumanML3D joint the map names it for
    points_in: list[list[tuple[int, np.ndarray]]] = [[] for _ in range(n)]  # points the map fixes in a joint's frame
    for h, entry in enumerate(rig.map.spec):
        if isinstance(entry, str):
            target_of.setdefault(sk.joint_names.index(entry), h)
        elif isinstance(entry, (EndSite, LocalPoint)):
            k = sk.joint_names.index(entry.joint)
            local = sk.end_sites.get(k) if isinstance(entry, EndSite) else entry.offset
            if local is not None:
                points_in[k].append((h, np.asarray(local, dtype=np.float64)))
    children = [[c for c in range(n) if sk.parents[c] == k] for k in range(n)]

    def reach(k: int) -> list[tuple[int, np.ndarray]]:
        out = [(h, v.copy()) for h, v in points_in[k]]
        for c in children[k]:
            if c in target_of:
                out.append((target_of[c], rest[c].copy()))
            else:
                out.extend((h, rest[c] + r) for h, r in reach(c))
        return out

    def anchors(k: int) -> list[tuple[int, np.ndarray]]:
        """(HumanML3D joint, rest vector from k) of the first mapped joints below k and the mapped points in the
        frames of k and of the joints between (those at rest); none at k's own place, which give no direction."""
        return [(h, r) for h, r in reach(k) if np.linalg.norm(r) >= tol]

    root = sk.parents.index(-1)
    pos = np.empty((t, n, 3))
    glob = np.empty((t, n, 3, 3))
    local = np.empty((t, n, 3, 3))
    rotations = np.zeros((t, n, 3))
    translations = np.broadcast_to(rest, (t, n, 3)).copy()
    eye = np.broadcast_to(np.eye(3), (t, 3, 3))
    base: list[int | None] = [None] * n  # the mapped joint k is, or sits below
    along = np.zeros(n)  # how far (bone lengths, file units) k is below it
    limited: dict[str, float] = {}
    for k in range(n):  # parents come before children
        parent = sk.parents[k]
        g_parent = eye if parent < 0 else glob[:, parent]
        below = anchors(k)
        order = sk.rotation_orders[k]
        solve = k == root or k in target_of or bool(points_in[k]) or len(below) >= 2 or lengths[k] < tol
        if k == root:
            if k in target_of:
                pos[:, k] = targets[:, target_of[k]]
            else:  # an unmapped root (Bandai's joint_Root, Unreal's root) moves so the first joint below lands
                if not below:
                    raise TrustmotionError(f"{rig.path}: no mapped joint below the rig's root")
                first, vec = below[0]
                pos[:, k] = targets[:, first] - vec
                solve = False
            translations[:, k] = pos[:, k]
        else:
            pos[:, k] = pos[:, parent] + np.einsum("tab,b->ta", g_parent, rest[k])
        if k in target_of:
            base[k] = k
        elif parent >= 0:
            base[k], along[k] = base[parent], along[parent] + lengths[k]
        # aim along the motion's own bones: from the target of k, or of the mapped joint k sits at
        at_base = base[k] is not None and along[k] < tol
        origin = targets[:, target_of[base[k]]] if at_base else pos[:, k]
        if not solve or not below:
            local[:, k] = np.eye(3)
        else:
            rests = np.stack([r for _, r in below])
            seen = np.stack([targets[:, h] - origin for h, _ in below], axis=1)
            if len(order) == 3:
                g = aim_rotation(g_parent, rests, seen)
                hinge = below[0][0] if len(below) == 1 else None
                c = next((c for c in children[k] if target_of.get(c) == hinge), None)
                if c is not None and len(sk.rotation_orders[c]) == 1 and len(anchors(c)) == 1:
                    # a one-axis hinge below: turn about the bone so the hinge's axis lets it reach its anchor
                    (a, r_a), = anchors(c)
                    axis = np.eye(3)["XYZ".index(sk.rotation_orders[c])]
                    g = _twist_for_hinge(g, seen[:, 0], axis, r_a, targets[:, a] - targets[:, hinge])
                local[:, k] = np.swapaxes(g_parent, 1, 2) @ g
            else:  # a hinge (or a joint without rotation channels): as far as its axes turn
                angles = _hinge_angles(order, np.einsum("tba,tkb->tka", g_parent, seen), rests)
                rotations[:, k, : len(order)] = np.degrees(np.unwrap(angles, axis=0))
                local[:, k] = euler_to_matrix(rotations[:, k, : len(order)], order)
                off = _angle_deg(np.einsum("tab,tbc,kc->tka", g_parent, local[:, k], rests), seen)
                if off > _LIMITED_DEG:
                    limited[sk.joint_names[k]] = round(off, 2)
        glob[:, k] = g_parent @ local[:, k]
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
    return Retargeted(motion, errors, bones, factor, limited)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The largest angle (degrees) between vectors a and b (..., 3)."""
    cos = (a * b).sum(-1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-12)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).max())


def _twist_for_hinge(g: np.ndarray, bone: np.ndarray, axis: np.ndarray, rest: np.ndarray, aim: np.ndarray
                     ) -> np.ndarray:  # fmt: skip
    """A joint's rotations g (T, 3, 3) turned about its bone (T, 3) (world) so that a one-axis hinge below it
    (``axis`` in the joint's frame) can turn its rest vector ``rest`` (3,) (hinge frame) along ``aim`` (T, 3):
    the hinge keeps each vector's component along its axis, so the axis must make the same angle with ``aim``
    as with ``rest``. Of the two turns that do it the smaller is taken (the other bends the hinge backwards)."""
    from scipy.spatial.transform import Rotation

    u = bone / np.maximum(np.linalg.norm(bone, axis=-1, keepdims=True), 1e-12)
    aim = aim / np.maximum(np.linalg.norm(aim, axis=-1, keepdims=True), 1e-12)
    want = float(axis @ rest) / max(float(np.linalg.norm(rest)), 1e-12)
    e = g @ axis  # the hinge's axis in the world, before the turn
    along = np.einsum("ta,ta->t", e, u)
    p = np.einsum("ta,ta->t", e - along[:, None] * u, aim)
    q = np.einsum("ta,ta->t", np.cross(u, e), aim)
    w = along * np.einsum("ta,ta->t", u, aim)
    rho = np.hypot(p, q)
    spread = np.arccos(np.clip((want - w) / np.maximum(rho, 1e-12), -1.0, 1.0))
    turns = np.angle(np.exp(1j * (np.arctan2(q, p)[:, None] + np.stack([spread, -spread], axis=1))))
    psi = np.where(rho > 1e-9, turns[np.arange(len(turns)), np.abs(turns).argmin(axis=1)], 0.0)
    return Rotation.from_rotvec(u * psi[:, None]).as_matrix() @ g


def _axis_angle(axis: str, rests: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """(T,) angles (radians) about a coordinate axis best turning rest vectors (T, K, 3) onto seen (T, K, 3)."""
    e = np.zeros(3)
    e["XYZ".index(axis)] = 1.0
    along = np.einsum("tka,a->tk", rests, e)[..., None] * e
    cos = np.einsum("tka,tka->t", seen, rests - along)
    sin = np.einsum("tka,tka->t", seen, np.cross(e, rests))
    return np.arctan2(sin, cos)


def _hinge_angles(order: str, seen: np.ndarray, rests: np.ndarray, sweeps: int = 200) -> np.ndarray:
    """(T, len(order)) angles (radians) of a joint with fewer than three rotation channels (axes ``order``, as
    ``bvh.euler_to_matrix`` composes them) best turning rest vectors (K, 3) onto ``seen`` (T, K, 3), both in
    the parent's frame: the best angle about one axis in closed form; two axes in turn, from the two first
    angles of the best free rotation, until they settle."""
    t = len(seen)
    if not order:
        return np.zeros((t, 0))
    r = np.broadcast_to(rests, seen.shape)
    if len(order) == 1:
        return _axis_angle(order, r, seen)[:, None]
    third = next(a for a in "XYZ" if a not in order)
    if order[0] == order[1]:
        start = np.zeros((t, 2))
    else:
        free = aim_rotation(np.broadcast_to(np.eye(3), (t, 3, 3)), rests, seen)  # with all three axes
        start = np.radians(matrix_to_euler(free, order + third)[:, :2])
    a, b = start[:, 0], start[:, 1]
    for _ in range(sweeps):
        inner = np.einsum("tab,tkb->tka", euler_to_matrix(np.degrees(b)[:, None], order[1]), r)
        a_new = _axis_angle(order[0], inner, seen)
        outer = np.einsum("tba,tkb->tka", euler_to_matrix(np.degrees(a_new)[:, None], order[0]), seen)
        b_new = _axis_angle(order[1], r, outer)
        done = max(np.abs(np.angle(np.exp(1j * (a_new - a)))).max(), np.abs(np.angle(np.exp(1j * (b_new - b)))).max())
        a, b = a_new, b_new
        if done < 1e-10:
            break
    return np.stack([a, b], axis=1)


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
