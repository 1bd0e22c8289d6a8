"""Map any named skeleton onto the 22 HumanML3D (SMPL) joints.

A spec is 22 entries in SMPL order (`H3D_JOINT_NAMES`). Each entry is a source joint name or a rule that
synthesizes a point: `Midpoint`, `Blend` (weighted affine combination), `AlongBone` (a + t·(b − a), t may
leave [0, 1]), `Offset` (a point moved a fixed distance along the unit direction between two points) and
`LocalPoint` (a point fixed in a joint's own frame; needs the global joint rotations) and `EndSite` (the
End Site below a joint, a LocalPoint whose offset the BVH gives). Rule arguments may themselves be names or
rules.

`detect_rig` writes the spec of a skeleton it has not seen from its joint names and hierarchy (CMU/Motionbuilder,
Mixamo, Bandai/Unity, SMPL and Unreal naming); `read_joint_map` reads one from a YAML file. `detect_units` and
`detect_up` tell a clip's length unit and up axis from its 22 mapped joints. `rig_map_of` and `map_motion` are
the one sequence (map -> units -> up -> checks) that importing a clip and reading a user's rig share.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from trustmotion.errors import TrustmotionError

H3D_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)  # fmt: skip
H3D_PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)


class _Ctx:
    def __init__(self, positions: np.ndarray, names: Sequence[str], rotations: np.ndarray | None,
                 end_sites: Mapping[str, np.ndarray] | None = None):
        self.positions = positions
        self.index = {n: k for k, n in enumerate(names)}
        self.rotations = rotations
        self.end_sites = end_sites or {}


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


@dataclass(frozen=True)
class EndSite:
    """The End Site below a joint (a point fixed in its frame at the End Site OFFSET; needs global rotations)."""

    joint: str

    def names(self) -> set[str]:
        return {self.joint}

    def compute(self, ctx: _Ctx) -> np.ndarray:
        if self.joint not in ctx.end_sites:
            raise TrustmotionError(f"joint map rule EndSite({self.joint!r}): the skeleton has no End Site there")
        return LocalPoint(self.joint, tuple(float(x) for x in ctx.end_sites[self.joint])).compute(ctx)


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
    end_sites: Mapping[str, np.ndarray] | None = None,
) -> np.ndarray:
    """(T, J, 3) positions of a named skeleton -> (T, 22, 3) HumanML3D joints (same units).

    `rotations` (T, J, 3, 3) global joint rotations are needed only by LocalPoint and EndSite rules,
    `end_sites` (joint name -> End Site OFFSET) only by EndSite rules."""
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
    ctx = _Ctx(positions, joint_names, rotations, end_sites)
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


# ----------------------------------------------------------------------------------------- describing a spec
def describe_entry(entry: object) -> str:
    """A spec entry in words: the joint's name, or the rule that synthesises the point."""
    if isinstance(entry, str):
        return entry
    if isinstance(entry, Blend):
        if len(entry.weights) == 2 and entry.weights[0][1] == entry.weights[1][1] == 0.5:
            return f"midpoint of {describe_entry(entry.weights[0][0])} and {describe_entry(entry.weights[1][0])}"
        return "blend of " + ", ".join(f"{w:g}·{describe_entry(src)}" for src, w in entry.weights)
    if isinstance(entry, AlongBone):
        return f"{entry.t:.0%} of the way from {describe_entry(entry.a)} to {describe_entry(entry.b)}"
    if isinstance(entry, Offset):
        return (f"{describe_entry(entry.base)} moved {entry.distance:g} along {describe_entry(entry.frm)}"
                f"->{describe_entry(entry.to)}")
    if isinstance(entry, LocalPoint):
        return f"point ({', '.join(f'{x:g}' for x in entry.offset)}) in {entry.joint}'s frame"
    if isinstance(entry, EndSite):
        return f"End Site below {entry.joint}"
    raise TrustmotionError(f"not a joint map entry: {entry!r}")


def split_spec(spec: Sequence[object]) -> tuple[dict[str, str], dict[str, str]]:
    """({HumanML3D joint: source joint} for the entries that are joints, {HumanML3D joint: rule in words} for the
    synthesised ones)."""
    mapped = {h: e for h, e in zip(H3D_JOINT_NAMES, spec, strict=True) if isinstance(e, str)}
    synthesised = {h: describe_entry(e) for h, e in zip(H3D_JOINT_NAMES, spec, strict=True) if not isinstance(e, str)}
    return mapped, synthesised


# ----------------------------------------------------------------------------------------- rig detection
# A joint name is a side marker plus a core word: "mixamorig:LeftUpLeg" is (left, "upleg"), "thigh_l" (left,
# "thigh"), "L_Hip" (left, "hip"), "LHipJoint" (left, "hipjoint"), "UpperArm_R" (right, "upperarm").
_NAMESPACE = re.compile(r"^(?:mixamorig\d*[_:]?|bip0*1[ _])", re.IGNORECASE)
_SIDE_PATTERNS = (
    re.compile(r"^(left|right)(?P<rest>.+)$", re.IGNORECASE),  # LeftUpLeg, left_hip
    re.compile(r"^(?P<rest>.+?)(left|right)$", re.IGNORECASE),  # HandLeft
    re.compile(r"^([lr])[_ .\-](?P<rest>.+)$", re.IGNORECASE),  # L_Hip, l_knee, "L Thigh"
    re.compile(r"^(?P<rest>.+)[_ .\-]([lr])$", re.IGNORECASE),  # thigh_l, Hand_L, hand.L
    re.compile(r"^([LR])(?P<rest>[A-Z].*)$"),  # LHipJoint, RThumb (not LowerBack)
)
_SIDES = {"l": "left", "r": "right", "left": "left", "right": "right"}

# Sided roles with the core words that name them, most specific first. Roles are filled in this order and a
# joint fills one role only, which settles the words rigs use differently: SMPL's "foot" is the toe once
# "ankle" took the ankle, and its "shoulder" the upper arm (CMU's "shoulder" is the collar, its upper arm "arm").
_SIDED_ROLES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("thigh", ("upleg", "upperleg", "thigh", "hip")),
    ("knee", ("leg", "lowerleg", "calf", "shin", "knee")),
    ("ankle", ("ankle", "foot")),
    ("toe", ("toebase", "toe", "toes", "toe0", "ball", "foot")),
    ("upper arm", ("upperarm", "arm", "shoulder")),
    ("elbow", ("forearm", "lowerarm", "elbow")),
    ("wrist", ("wrist", "hand")),
    ("collar", ("collar", "clavicle", "shoulder")),
)
_OPTIONAL_ROLES = ("toe", "collar")  # synthesised when missing (End Site below the ankle, midpoint)
_NECK = re.compile(r"^neck\d*$")
_CONVENTIONS = {"upleg": "CMU/Motionbuilder", "upperleg": "Bandai/Unity", "thigh": "Unreal", "hip": "SMPL"}
CO_LOCATED = 0.01  # a bone shorter than 1% of the leg (hip to ankle) joins two joints at one point


def split_joint_name(name: str) -> tuple[str | None, str]:
    """(side "left"/"right" or None, core word) of a joint name: a namespace ("mixamorig:", "Bip01 ") dropped,
    the side marker taken out and the rest lower-cased without separators."""
    base = _NAMESPACE.sub("", name.rsplit(":", 1)[-1])
    for pattern in _SIDE_PATTERNS:
        m = pattern.match(base)
        if m:
            side = next(g for k, g in enumerate(m.groups(), start=1) if k != pattern.groupindex["rest"])
            return _SIDES[side.lower()], re.sub(r"[^a-z0-9]", "", m.group("rest").lower())
    return None, re.sub(r"[^a-z0-9]", "", base.lower())


@dataclass(frozen=True)
class RigMap:
    """How a skeleton maps to the 22 joints: its naming convention (or where the map came from) and the spec."""

    convention: str
    spec: tuple[object, ...]

    def report(self) -> dict:
        mapped, synthesised = split_spec(self.spec)
        return {"convention": self.convention, "mapped": mapped, "synthesised": synthesised}


def _bone_lengths(motion) -> np.ndarray:
    """(J,) each joint's median distance from its parent over the clip (0 for the root), in file units."""
    lengths = np.median(np.linalg.norm(np.asarray(motion.translations), axis=-1), axis=0)
    lengths[[k for k, p in enumerate(motion.parents) if p < 0]] = 0.0
    return lengths


def detect_rig(motion) -> RigMap:
    """The spec of a BVH skeleton (a ``bvh.Motion``) from its joint names and hierarchy.

    Limbs by name (`_SIDED_ROLES`; chains checked against the hierarchy), the head by the name "Head", the neck
    as the first joint named Neck, Neck1, neck_01 ... between the legs' branch point and the head that is not at
    its parent's place; the pelvis is where the two thighs branch. The spine is the joints between pelvis and
    neck (again leaving out those at their parent's place, as CMU's LowerBack): spine1 the first, spine3 the
    last, spine2 the middle one or the midpoint of the middle two (one or no spine joint: points along the
    pelvis-neck line). A collar at its parent's place (CMU's LeftShoulder) or missing is the midpoint of spine3
    and the upper arm; a missing toe is the End Site below the ankle. The thigh and the upper arm must be the
    joints above the knee and the elbow (only joints at either one's place between them): a word like "shoulder"
    or "hip" that finds the joint above an upper arm or thigh named otherwise refuses the rig. Raises
    TrustmotionError saying what is missing or inconsistent."""
    names = list(motion.joint_names)
    parents = list(motion.parents)
    lengths = _bone_lengths(motion)
    parts = [split_joint_name(n) for n in names]

    def ancestors(k: int) -> list[int]:  # k, its parent, ..., the root
        out = [k]
        while parents[out[-1]] >= 0:
            out.append(parents[out[-1]])
        return out

    def below(a: int, b: int) -> bool:  # b is a strict descendant of a
        return a != b and a in ancestors(b)

    roles: dict[tuple[str, str], int] = {}
    missing: list[str] = []
    for side in ("left", "right"):
        used: set[int] = set()
        for role, words in _SIDED_ROLES:
            for word in words:
                found = [k for k, (s, core) in enumerate(parts) if s == side and core == word and k not in used]
                if len(found) > 1:
                    raise TrustmotionError(f"cannot map automatically: {len(found)} joints could be the {side} "
                                           f"{role} ({', '.join(names[k] for k in found)})")
                if found:
                    roles[(side, role)] = found[0]
                    used.add(found[0])
                    break
            else:
                if role not in _OPTIONAL_ROLES:
                    missing.append(f"{side} {role}")
    heads = [k for k, (s, core) in enumerate(parts) if s is None and core == "head"]
    if not heads:
        missing.append("head")
    if missing:
        raise TrustmotionError("cannot map automatically: no joint named as the " + ", ".join(missing)
                               + " (give a joint map file)")
    if len(heads) > 1:
        raise TrustmotionError("cannot map automatically: several joints named Head ("
                               + ", ".join(names[k] for k in heads) + ")")
    head = heads[0]

    for side in ("left", "right"):
        chains = (("thigh", "knee", "ankle", "toe"), ("collar", "upper arm", "elbow", "wrist"))
        for chain in chains:
            present = [r for r in chain if (side, r) in roles]
            for a, b in zip(present[:-1], present[1:], strict=True):
                if not below(roles[(side, a)], roles[(side, b)]):
                    raise TrustmotionError(f"cannot map automatically: the {side} {b} "
                                           f"({names[roles[(side, b)]]}) is not below the {side} {a} "
                                           f"({names[roles[(side, a)]]}) in the hierarchy")
    left_up = ancestors(roles[("left", "thigh")])
    pelvis = next(k for k in ancestors(roles[("right", "thigh")]) if k in left_up and k != roles[("left", "thigh")])
    leg = lengths[[k for k in ancestors(roles[("left", "ankle")]) if below(roles[("left", "thigh")], k)
                   or k == roles[("left", "ankle")]]].sum()
    tol = CO_LOCATED * leg
    for side in ("left", "right"):  # a word can name the joint above the limb's root ("shoulder", "hip")
        for upper, lower in (("thigh", "knee"), ("upper arm", "elbow")):
            u, e = roles[(side, upper)], roles[(side, lower)]
            between = list(reversed(ancestors(e)[1 : ancestors(e).index(u)]))  # u (excl.) -> e (excl.)
            for i, k in enumerate(between):
                if lengths[between[: i + 1]].sum() >= tol and lengths[between[i + 1 :] + [e]].sum() >= tol:
                    raise TrustmotionError(f"cannot map automatically: {names[k]} lies between the {side} {upper} "
                                           f"by name ({names[u]}) and the {side} {lower} ({names[e]}), so the "
                                           f"{upper} is not the joint above the {lower} (give a joint map file)")
    if not below(pelvis, head):
        raise TrustmotionError(f"cannot map automatically: the head ({names[head]}) is not below the joint where "
                               f"the legs branch ({names[pelvis]})")
    path = [k for k in reversed(ancestors(head)) if below(pelvis, k) and k != head]  # pelvis (excl.) -> head
    necks = [k for k in path if parts[k][0] is None and _NECK.match(parts[k][1])]
    if not necks:
        raise TrustmotionError(f"cannot map automatically: no joint named Neck between {names[pelvis]} and "
                               f"{names[head]} (give a joint map file)")
    neck = next((k for k in necks if lengths[k] >= tol), necks[-1])
    spine = [k for k in path[: path.index(neck)] if lengths[k] >= tol]
    for side in ("left", "right"):
        if not below(pelvis, roles[(side, "upper arm")]):
            raise TrustmotionError(f"cannot map automatically: the {side} upper arm "
                                   f"({names[roles[(side, 'upper arm')]]}) is not below {names[pelvis]}")

    n = lambda k: names[k]  # noqa: E731 - short in the spec below
    pel, nk = n(pelvis), n(neck)
    if len(spine) >= 2:
        m = len(spine) // 2
        mid: object = n(spine[m]) if len(spine) % 2 else Midpoint(n(spine[m - 1]), n(spine[m]))
        spine1, spine2, spine3 = n(spine[0]), mid, n(spine[-1])
    elif len(spine) == 1:  # as for the AMP humanoid's single chest joint (data/extras.py)
        s = n(spine[0])
        spine1, spine2, spine3 = AlongBone(pel, s, 0.47), s, AlongBone(s, nk, 0.2)
    else:  # SMPL's spine joints sit at 23%, 49% and 59% of pelvis -> neck
        spine1, spine2, spine3 = (AlongBone(pel, nk, t) for t in (0.23, 0.49, 0.59))

    def limb(side: str, role: str) -> object:
        k = roles.get((side, role))
        if role == "collar" and (k is None or lengths[k] < tol):
            return Midpoint(spine3, n(roles[(side, "upper arm")]))
        if role == "toe" and k is None:
            ankle = roles[(side, "ankle")]
            site = motion.end_sites.get(ankle)
            if site is None or np.linalg.norm(site) < tol:
                raise TrustmotionError(f"cannot map automatically: no toe joint below the {side} ankle "
                                       f"({names[ankle]}) and no End Site to stand in for it")
            return EndSite(names[ankle])
        return n(k)

    spec = (
        pel, limb("left", "thigh"), limb("right", "thigh"), spine1, limb("left", "knee"), limb("right", "knee"),
        spine2, limb("left", "ankle"), limb("right", "ankle"), spine3, limb("left", "toe"), limb("right", "toe"),
        nk, limb("left", "collar"), limb("right", "collar"), n(head), limb("left", "upper arm"),
        limb("right", "upper arm"), limb("left", "elbow"), limb("right", "elbow"), limb("left", "wrist"),
        limb("right", "wrist"),
    )  # fmt: skip
    if any(name.lower().startswith("mixamorig") for name in names):
        convention = "Mixamo"
    else:
        convention = _CONVENTIONS.get(parts[roles[("left", "thigh")]][1], "by joint names")
    return RigMap(convention, spec)


# ----------------------------------------------------------------------------------------- joint map files
_RULE_ARITY = {"midpoint": 2, "along": 3, "offset": 4, "local": 2}


def _rule_from_yaml(value: object, where: str) -> object:
    if isinstance(value, str) and value.strip():
        return value.strip()
    if not isinstance(value, dict) or len(value) != 1:
        raise TrustmotionError(f"{where}: expected a joint name or one rule ({{midpoint: [a, b]}}, "
                               "{along: [a, b, t]}, {blend: [[a, w], ...]}, {offset: [base, from, to, d]}, "
                               f"{{local: [joint, [x, y, z]]}}, {{end_site: joint}}), got {value!r}")
    (kind, args), = value.items()

    def number(x: object) -> float:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise TrustmotionError(f"{where}: {kind}: {x!r} is not a number")
        return float(x)

    if kind == "end_site":
        if not isinstance(args, str) or not args.strip():
            raise TrustmotionError(f"{where}: end_site takes one joint name, got {args!r}")
        return EndSite(args.strip())
    if kind == "blend":
        if not isinstance(args, list) or not args or not all(isinstance(a, list) and len(a) == 2 for a in args):
            raise TrustmotionError(f"{where}: blend takes a list of [point, weight] pairs, got {args!r}")
        return Blend(tuple((_rule_from_yaml(a, where), number(w)) for a, w in args))
    if kind not in _RULE_ARITY:
        raise TrustmotionError(f"{where}: unknown rule {kind!r} (midpoint, along, blend, offset, local, end_site)")
    if not isinstance(args, list) or len(args) != _RULE_ARITY[kind]:
        raise TrustmotionError(f"{where}: {kind} takes a list of {_RULE_ARITY[kind]} values, got {args!r}")
    if kind == "midpoint":
        return Midpoint(_rule_from_yaml(args[0], where), _rule_from_yaml(args[1], where))
    if kind == "along":
        return AlongBone(_rule_from_yaml(args[0], where), _rule_from_yaml(args[1], where), number(args[2]))
    if kind == "offset":
        return Offset(*(_rule_from_yaml(a, where) for a in args[:3]), number(args[3]))
    joint, off = args
    if not isinstance(joint, str) or not isinstance(off, list) or len(off) != 3:
        raise TrustmotionError(f"{where}: local takes [joint name, [x, y, z]], got {args!r}")
    return LocalPoint(joint, tuple(number(x) for x in off))


def joint_map_from_dict(mapping: object, source: str = "joint map") -> tuple[object, ...]:
    """A spec from {HumanML3D joint name: source joint name or rule} (the YAML map's content); every one of the
    22 joints must be given, and no other key."""
    if not isinstance(mapping, dict):
        raise TrustmotionError(f"{source}: expected a mapping of the 22 HumanML3D joint names, got "
                               f"{type(mapping).__name__}")
    keys = [str(k) for k in mapping]
    unknown = [k for k in keys if k not in H3D_JOINT_NAMES]
    if unknown:
        raise TrustmotionError(f"{source}: unknown HumanML3D joint(s) {', '.join(unknown)} (the 22 are "
                               f"{', '.join(H3D_JOINT_NAMES)})")
    absent = [h for h in H3D_JOINT_NAMES if h not in keys]
    if absent:
        raise TrustmotionError(f"{source}: no entry for {', '.join(absent)} (every one of the 22 joints is needed)")
    return tuple(_rule_from_yaml(mapping[h], f"{source}: {h}") for h in H3D_JOINT_NAMES)


def read_joint_map(path: str | Path) -> tuple[object, ...]:
    """The spec in a YAML joint map file (see docs/corpus.md): one line per HumanML3D joint."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8-sig"))
    except OSError as e:
        raise TrustmotionError(f"{path}: cannot read the joint map ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        raise TrustmotionError(f"{path}: the joint map is not UTF-8 text (invalid byte at offset {e.start})") from None
    except yaml.YAMLError as e:
        raise TrustmotionError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    return joint_map_from_dict(data, str(path))


# ----------------------------------------------------------------------------------------- units and up axis
LENGTH_UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": CMU_UNIT_TO_METRES}
_COMMON_UNITS = ("m", "cm", "mm")
# thigh + shin (0.821 m, both legs' mean) plus pelvis -> neck (0.539 m) of HumanML3D's example skeleton
# (humanml3d-reference/extra/skeleton_example_h3d.npy)
REFERENCE_BODY_SIZE_M = 1.360
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # (x, y, z) -> (x, z, -y)


def body_size(joints: np.ndarray) -> float:
    """Median over frames of the mean leg (hip -> knee -> ankle) plus the pelvis -> neck distance, in the joints'
    units: pose-independent enough to tell a unit by."""
    j = np.asarray(joints, dtype=np.float64)

    def dist(a: int, b: int) -> np.ndarray:
        return np.linalg.norm(j[:, a] - j[:, b], axis=-1)

    legs = (dist(1, 4) + dist(4, 7) + dist(2, 5) + dist(5, 8)) / 2
    return float(np.median(legs + dist(0, 12)))


def detect_units(joints: np.ndarray) -> tuple[str, float]:
    """(unit name, metres per unit) for (T, 22, 3) joints in a file's units: the unit of `LENGTH_UNITS` that
    makes the body closest to HumanML3D's example skeleton, metres, centimetres and millimetres first (within
    a factor of 2), inches and CMU's 1/0.45 inch only when none of those fits."""
    size = body_size(joints)
    if not size > 0:
        raise TrustmotionError("cannot tell the length unit: the skeleton has no size")

    def off(unit: str) -> float:
        return abs(math.log(size * LENGTH_UNITS[unit] / REFERENCE_BODY_SIZE_M))

    for group in (_COMMON_UNITS, tuple(LENGTH_UNITS)):
        best = min(group, key=off)
        if off(best) < math.log(2.0):
            return best, LENGTH_UNITS[best]
    raise TrustmotionError(f"cannot tell the length unit: the body measures {size:.4g} file units (legs plus "
                           f"pelvis to neck), not a person's size in {', '.join(LENGTH_UNITS)}; give the units")


def detect_up(joints: np.ndarray) -> str:
    """"y" or "z": the axis the body points along (ankles -> pelvis -> neck) over most of the clip."""
    j = np.asarray(joints, dtype=np.float64)

    def unit(v: np.ndarray) -> np.ndarray:
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)

    up = np.median(unit(j[:, 12] - j[:, 0]) + unit(j[:, 0] - (j[:, 7] + j[:, 8]) / 2), axis=0)
    axis = int(np.argmax(np.abs(up)))
    if abs(up[axis]) < 0.5 * np.linalg.norm(up) or np.linalg.norm(up) < 0.5:
        raise TrustmotionError("cannot tell the up axis: the body is not upright for most of the clip; give it")
    if up[axis] < 0 or axis == 0:
        raise TrustmotionError(f"the body points along {'-' if up[axis] < 0 else '+'}{'XYZ'[axis]}: only Y-up and "
                               "Z-up files are read")
    return "yz"[axis - 1]


# ----------------------------------------------------------------------------------------- a clip in the 22 joints
@dataclass(frozen=True)
class MappedMotion:
    """A clip in the 22 joints, (T, 22, 3) metres with Y up, and how it got there."""

    map: RigMap
    joints: np.ndarray
    units: str
    metres_per_unit: float
    up: str  # the file's up axis, "y" or "z"


def rig_map_of(motion, spec: Sequence[object] | None = None, map_name: str = "joint map") -> RigMap:
    """The map of a ``bvh.Motion``: ``spec`` (a joint map already read) checked against its joints, else detected
    (``detect_rig``)."""
    if spec is None:
        return detect_rig(motion)
    lacking = missing_joints(motion.joint_names, spec)
    if lacking:
        raise TrustmotionError(f"the joint map names joints this skeleton lacks: {', '.join(lacking)}")
    return RigMap(map_name, tuple(spec))


def map_motion(motion, rig_map: RigMap, units: str = "auto", up: str = "auto") -> MappedMotion:
    """A ``bvh.Motion``'s 22 joints in metres, Y up: mapped by ``rig_map``, ``units`` ("auto" or a name of
    `LENGTH_UNITS`) and ``up`` ("auto", "y" or "z") detected or given, then checked: the body must stand upright
    (when the up axis was detected) and its toes point the way its hips and shoulders face (else left and right
    are swapped). Raises TrustmotionError saying what is wrong."""
    from trustmotion.motion.bvh import global_rotations

    if units != "auto" and units not in LENGTH_UNITS:
        raise TrustmotionError(f"units must be auto or one of {', '.join(LENGTH_UNITS)}, not {units!r}")
    if up not in ("auto", "y", "z"):
        raise TrustmotionError(f"up must be auto, y or z, not {up!r}")
    end_sites = {motion.joint_names[k]: v for k, v in motion.end_sites.items()}
    joints = apply_joint_map(motion.positions, motion.joint_names, rig_map.spec, rotations=global_rotations(motion),
                             source=motion.source, end_sites=end_sites)  # fmt: skip
    unit, factor = detect_units(joints) if units == "auto" else (units, LENGTH_UNITS[units])
    joints = joints * factor
    axis = detect_up(joints) if up == "auto" else up
    if axis == "z":
        joints = joints @ Z_UP_TO_Y_UP.T
    check_body(joints, up_detected=up == "auto", up=axis)
    return MappedMotion(rig_map, joints, unit, factor, axis)


def check_body(joints: np.ndarray, up_detected: bool = True, up: str = "y") -> None:
    """Refuse (T, 22, 3) Y-up joints whose conversion went wrong: not upright (``up_detected`` only) or toes
    pointing back from where the hips and shoulders face."""
    from trustmotion.motion.skeleton import facing_direction

    if up_detected:
        spine = joints[:, 12] - joints[:, 0]
        upright = np.median(spine[:, 1] / np.maximum(np.linalg.norm(spine, axis=-1), 1e-12))
        if upright < 0.5:
            raise TrustmotionError(f"the body is not upright with {up.upper()} up; give the up axis")
    facing = np.asarray(facing_direction(joints))
    toes = joints[:, [10, 11]] - joints[:, [7, 8]]
    toes[..., 1] = 0.0
    toes /= np.maximum(np.linalg.norm(toes, axis=-1, keepdims=True), 1e-12)
    forward = float(np.median(np.einsum("tfa,ta->tf", toes, facing)))
    if forward < 0:
        raise TrustmotionError("the toes point backwards from where the hips and shoulders face: left and right "
                               "look swapped (a mirrored file, or a joint map with the sides exchanged)")
