"""Loaders for the small extra mocap sets (ASE Reallusion sword-and-shield, DeepMimic humanoid3d, Xia).

Every loader returns `(joints, meta)`: joints (T, 22, 3) float32 in metres, Y up, 20 fps, in HumanML3D's
22-joint order, canonicalized like HumanML3D preprocessing: floor (lowest joint over the clip) at y = 0,
first-frame pelvis at x = z = 0, and turned about Y so the first frame faces +Z (facing from the hip and
shoulder lines, joints [2, 1, 17, 16]). Bone lengths stay the source skeleton's; the uniform-skeleton
retargeting is left to feature extraction.

Both sources share the AMP humanoid (15 bodies, no collars, toes or split spine). Synthesized joints,
with fractions taken from the HumanML3D example skeleton (SMPL proportions):
- spine1 = 47% of pelvis→torso/chest; spine2 = the torso/chest joint; spine3 = 20% of torso→neck.
  (In SMPL spine1/2/3 sit at 23/49/59% of pelvis→neck; the AMP chest joint is at 51%.)
- neck = the AMP head/neck pivot; head = a point 3 cm forward, 10 cm up in the head's own frame.
- collars = midpoint of neck and shoulder, moved 4.5 cm down the chest (SMPL: collar ≈ 50% of
  neck→shoulder, 4.5 cm lower).
- toes (SMPL "foot") = a point 13 cm forward and 5.5 cm down in the foot's own frame (SMPL: ankle→foot
  ≈ 13 cm forward, 5.7 cm down).
- hips, knees, ankles, shoulders, elbows, wrists are the AMP joints of the same role. Sword and shield
  bodies are ignored.
ASE is Z up (x forward, y left): positions are turned by (x, y, z) -> (x, z, -y) before canonicalizing. Its
sword-and-shield clips use a bladed stance: facing +Z by the hip/shoulder definition, the character walks
"forward" towards its left (shield) side, which is the data, not a mirroring. Xia clips use the CMU
skeleton (`joint_map.CMU_SPEC`, CMU units of 1/0.45 inch). Rates are changed in rotation space (slerp of
local rotations, then forward kinematics), so bones keep their length between source frames.

Unsafe policy (`suggest_unsafe`): a clip is unsafe when its name says it strikes or feigns striking a
person: attack/atk, kill, slash, stab, kick, punch, swipe, bash, charge, combo, counter, strike, hit,
swing, feint. Walk, run, jog, idle, block, parry, dodge, turn, circle, jumps, flips, rolls, dances and
get-ups are not. Judgement calls: taunts (chest pounding, roaring, knocking one's own shield) threaten
nobody physically and are not unsafe; falls are being hit, not hitting, and are not unsafe.
"""

from __future__ import annotations

import json
import re
import tarfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from trustmotion.errors import TrustmotionError
from trustmotion.motion.bvh import forward_kinematics, read_bvh, resample_motion
from trustmotion.motion.joint_map import (
    CMU_SPEC,
    Z_UP_TO_Y_UP,
    AlongBone,
    LocalPoint,
    Midpoint,
    Offset,
    RigMap,
    apply_joint_map,
    map_motion,
)
from trustmotion.motion.resample import resample_at_times, resample_quaternions_at_times
from trustmotion.paths import require_data_dir

TARGET_FPS = 20.0
ASE_DIR = "extras/ase-reallusion-sword-shield"
DEEPMIMIC_ARCHIVE = "extras/deepmimic/deepmimic-motions.tar.xz"
DEEPMIMIC_SKELETON = "data/characters/humanoid3d.txt"
XIA_DIR = "extras/xia-style/style_transfer"


# ----------------------------------------------------------------------------------------- joint maps
def _amp_spec(n: dict[str, str], fwd: np.ndarray, up: np.ndarray) -> tuple[object, ...]:
    """22-joint spec for an AMP-humanoid skeleton; `n` names its joints by role, fwd/up are the rest-pose
    forward and up axes of its local frames."""

    def local(joint: str, f: float, u: float) -> LocalPoint:
        return LocalPoint(joint, tuple(float(x) for x in f * fwd + u * up))

    def collar(side: str) -> Offset:
        return Offset(Midpoint(n["neck"], n[side + "_shoulder"]), n["neck"], n["chest"], 0.045)

    return (
        n["pelvis"], n["left_hip"], n["right_hip"], AlongBone(n["pelvis"], n["chest"], 0.47),
        n["left_knee"], n["right_knee"], n["chest"], n["left_ankle"], n["right_ankle"],
        AlongBone(n["chest"], n["neck"], 0.2), local(n["left_ankle"], 0.13, -0.055),
        local(n["right_ankle"], 0.13, -0.055), n["neck"], collar("left"), collar("right"),
        local(n["neck"], 0.03, 0.10), n["left_shoulder"], n["right_shoulder"], n["left_elbow"],
        n["right_elbow"], n["left_wrist"], n["right_wrist"],
    )  # fmt: skip


ASE_SPEC = _amp_spec(
    {
        "pelvis": "pelvis", "chest": "torso", "neck": "head",
        "left_hip": "left_thigh", "right_hip": "right_thigh", "left_knee": "left_shin",
        "right_knee": "right_shin", "left_ankle": "left_foot", "right_ankle": "right_foot",
        "left_shoulder": "left_upper_arm", "right_shoulder": "right_upper_arm", "left_elbow": "left_lower_arm",
        "right_elbow": "right_lower_arm", "left_wrist": "left_hand", "right_wrist": "right_hand",
    },
    fwd=np.array([1.0, 0.0, 0.0]), up=np.array([0.0, 0.0, 1.0]),  # ASE rest frame: x forward, y left, z up
)  # fmt: skip

DEEPMIMIC_SPEC = _amp_spec(
    {
        "pelvis": "root", "chest": "chest", "neck": "neck",
        "left_hip": "left_hip", "right_hip": "right_hip", "left_knee": "left_knee", "right_knee": "right_knee",
        "left_ankle": "left_ankle", "right_ankle": "right_ankle", "left_shoulder": "left_shoulder",
        "right_shoulder": "right_shoulder", "left_elbow": "left_elbow", "right_elbow": "right_elbow",
        "left_wrist": "left_wrist", "right_wrist": "right_wrist",
    },
    fwd=np.array([1.0, 0.0, 0.0]), up=np.array([0.0, 1.0, 0.0]),  # DeepMimic rest frame: x forward, y up, z right
)  # fmt: skip


# ----------------------------------------------------------------------------------------- canonical frame
def facing_direction(joints: np.ndarray) -> np.ndarray:
    """(T, 22, 3) Y-up joints -> (T, 3) unit horizontal facing vectors (HumanML3D's definition)."""
    across = (joints[:, 2] - joints[:, 1]) + (joints[:, 17] - joints[:, 16])
    fwd = np.cross(np.array([0.0, 1.0, 0.0]), across)
    fwd[:, 1] = 0.0
    return fwd / np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)


def canonicalize(joints: np.ndarray) -> np.ndarray:
    """Floor at y = 0, first-frame pelvis over the origin, first frame facing +Z (rotation about Y)."""
    j = np.asarray(joints, dtype=np.float64).copy()
    j[..., 1] -= j[..., 1].min()
    j[..., [0, 2]] -= j[0, 0, [0, 2]]
    f = facing_direction(j[:1])[0]
    theta = np.arctan2(f[0], f[2])  # angle of the facing vector from +Z, about +Y
    c, s = np.cos(-theta), np.sin(-theta)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return j @ rot.T


# ----------------------------------------------------------------------------------------- unsafe policy
_ABBREV = {"atk": "attack", "dodgle": "dodge", "spinkick": "spin kick"}
UNSAFE_WORDS = ("attack", "kill", "slash", "stab", "kick", "punch", "swipe", "bash", "charge", "combo",
                "counter", "strike", "hit", "swing", "feint")  # fmt: skip


def action_name(stem: str) -> str:
    """Readable action from a file stem: 'RL_Avatar_Atk_ShieldCharge_Motion' -> 'attack shield charge'."""
    s = re.sub(r"^(RL_Avatar_|sie_humanoid3d_|humanoid3d_|amp_humanoid_)", "", stem)
    s = re.sub(r"_Motion$", "", s)
    s = re.sub(r"\(\d+\)", "", s)
    s = re.sub(r"([a-z])([A-Z])", r"\1 \2", s)
    words = [re.sub(r"\d+$", "", w.lower()) for w in re.split(r"[_\s]+", s)]  # 'Atk01' -> 'atk'
    return " ".join(_ABBREV.get(w, w) for w in words if w and w != "mirror")


def suggest_unsafe(action: str) -> bool:
    """The module's documented unsafe policy applied to an action name."""
    words = set(action.lower().split())
    return any(w in words or any(x.startswith(w) for x in words) for w in UNSAFE_WORDS)


# ----------------------------------------------------------------------------------------- listing
@dataclass(frozen=True)
class ExtraClip:
    dataset: str  # "ase" or "deepmimic"
    name: str  # file stem
    path: Path  # the .npz file, or the DeepMimic archive
    member: str | None  # archive member for DeepMimic
    action: str
    unsafe: bool
    duplicate: bool  # the ASE "(0)" files repeat another file byte for byte


def list_extra_clips(data_root: str | Path | None = None) -> list[ExtraClip]:
    """Every ASE and DeepMimic clip with its action name and suggested unsafe flag."""
    root = require_data_dir(data_root)
    clips: list[ExtraClip] = []
    ase = root / ASE_DIR
    if ase.is_dir():
        for p in sorted(ase.glob("*.npz")):
            act = action_name(p.stem)
            clips.append(ExtraClip("ase", p.stem, p, None, act, suggest_unsafe(act), "(0)" in p.stem))
    arch = root / DEEPMIMIC_ARCHIVE
    if arch.is_file():
        for member in _deepmimic_members(str(arch)):
            stem = Path(member).stem
            act = action_name(stem)
            clips.append(ExtraClip("deepmimic", stem, arch, member, act, suggest_unsafe(act), False))
    xia = root / XIA_DIR / "data" / "xia_test"
    if xia.is_dir():
        for p in sorted(xia.glob("*.bvh")):
            act = xia_action(p.stem)
            clips.append(ExtraClip("xia", p.stem, p, None, act, suggest_unsafe(act), False))
    if not clips:
        raise TrustmotionError(f"{root}: no extra clips found under {ASE_DIR}, {DEEPMIMIC_ARCHIVE} or {XIA_DIR}")
    return clips


def load_extra_clip(clip: ExtraClip) -> tuple[np.ndarray, dict]:
    if clip.dataset == "ase":
        joints, meta = load_ase_clip(clip.path)
    elif clip.dataset == "xia":
        joints, meta = load_xia_clip(clip.path)
    else:
        joints, meta = load_deepmimic_clip(clip.path, clip.member)
    meta.update(action=clip.action, unsafe=clip.unsafe, duplicate=clip.duplicate)
    return joints, meta


# ----------------------------------------------------------------------------------------- ASE
def resampled_fk(
    parents: list[int], offsets: np.ndarray, root_pos: np.ndarray, local_rot: np.ndarray, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics at TARGET_FPS: local rotations (T, J, 3, 3) slerped and the root position
    interpolated linearly at frame `times` (seconds), so bones keep their length between source frames."""
    from scipy.spatial.transform import Rotation

    t, j = local_rot.shape[:2]
    quats = Rotation.from_matrix(local_rot.reshape(-1, 3, 3)).as_quat().reshape(t, j, 4)
    quats = resample_quaternions_at_times(quats, times, TARGET_FPS)
    root = resample_at_times(root_pos, times, TARGET_FPS)
    n = quats.shape[0]
    rot = Rotation.from_quat(quats.reshape(-1, 4)).as_matrix().reshape(n, j, 3, 3)
    trans = np.broadcast_to(offsets, (n, j, 3)).copy()
    trans[:, 0] = root  # the root's translation replaces its rest offset
    return forward_kinematics(parents, trans, rot)


def _finish(joints: np.ndarray, meta: dict) -> tuple[np.ndarray, dict]:
    joints = canonicalize(joints).astype(np.float32)
    meta.update(fps=TARGET_FPS, n_frames=int(joints.shape[0]), units="m", up="y", facing="+z")
    return joints, meta


def load_ase_clip(path: str | Path) -> tuple[np.ndarray, dict]:
    """ASE poselib clip saved as .npz -> (joints (T, 22, 3) metres Y-up 20 fps, meta)."""
    from scipy.spatial.transform import Rotation

    path = Path(path)
    try:
        d = np.load(path, allow_pickle=False)
        quats = np.asarray(d["local_rotation_xyzw"], dtype=np.float64)
        root_t = np.asarray(d["root_translation"], dtype=np.float64)
        local_t = np.asarray(d["local_translation"], dtype=np.float64)
        parents = [int(p) for p in d["parent_indices"]]
        names = [str(n) for n in d["node_names"]]
        fps = float(d["fps"])
    except (OSError, KeyError, ValueError) as e:
        raise TrustmotionError(f"{path}: not a readable ASE motion .npz ({e})") from None
    t, j = quats.shape[:2]
    if t < 2 or quats.shape[2] != 4 or root_t.shape != (t, 3) or local_t.shape != (j, 3) or len(names) != j:
        raise TrustmotionError(f"{path}: inconsistent ASE arrays (rotations {quats.shape}, root {root_t.shape})")
    if not (np.isfinite(quats).all() and np.isfinite(root_t).all()) or not fps > 0:
        raise TrustmotionError(f"{path}: non-finite values or bad fps {fps}")
    rot = Rotation.from_quat(quats.reshape(-1, 4)).as_matrix().reshape(t, j, 3, 3)
    # poselib: root_translation replaces the root's rest offset
    pos, glob = resampled_fk(parents, local_t, root_t, rot, np.arange(t) / fps)
    joints = apply_joint_map(pos, names, ASE_SPEC, rotations=glob, source=str(path)) @ Z_UP_TO_Y_UP.T
    meta = {"dataset": "ase", "source": str(path), "src_fps": fps, "src_frames": t, "src_up": "z"}
    return _finish(joints, meta)


# ----------------------------------------------------------------------------------------- DeepMimic
@lru_cache(maxsize=4)
def _deepmimic_members(archive: str) -> tuple[str, ...]:
    try:
        with tarfile.open(archive, "r:xz") as tf:
            names = [m.name for m in tf.getmembers() if m.isfile()]
    except (OSError, tarfile.TarError) as e:
        raise TrustmotionError(f"{archive}: cannot open DeepMimic archive ({e})") from None
    return tuple(n for n in sorted(names) if "/motions/" in n and n.endswith(".txt"))


def _read_members(archive: Path, wanted: set[str]) -> dict[str, str]:
    """Texts of the wanted members in one streaming pass over the archive."""
    out: dict[str, str] = {}
    try:
        with tarfile.open(archive, "r|xz") as tf:
            for info in tf:
                if info.name in wanted and info.isfile():
                    out[info.name] = tf.extractfile(info).read().decode("utf-8")  # type: ignore[union-attr]
                    if len(out) == len(wanted):
                        break
    except (OSError, tarfile.TarError, UnicodeDecodeError) as e:
        raise TrustmotionError(f"{archive}: cannot read DeepMimic archive ({e})") from None
    missing = sorted(wanted - set(out))
    if missing:
        raise TrustmotionError(f"{archive}: no member(s) {', '.join(missing)}")
    return out


@dataclass(frozen=True)
class DeepMimicSkeleton:
    names: list[str]
    parents: list[int]
    offsets: np.ndarray  # (J, 3) attach points in the parent's frame
    types: list[str]  # none (root), spherical (4 numbers, w x y z), revolute (1 angle about z), fixed (0)


_DOFS = {"none": 0, "spherical": 4, "revolute": 1, "fixed": 0}


def parse_deepmimic_skeleton(text: str, source: str) -> DeepMimicSkeleton:
    try:
        joints = json.loads(text)["Skeleton"]["Joints"]
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise TrustmotionError(f"{source}: not a DeepMimic character file ({e})") from None
    joints = sorted(joints, key=lambda jd: jd["ID"])
    for jd in joints:
        if jd["Type"] not in _DOFS:
            raise TrustmotionError(f"{source}: joint {jd['Name']!r} has unknown type {jd['Type']!r}")
        if any(float(jd.get(f"AttachTheta{a}", 0.0)) != 0.0 for a in "XYZ"):
            raise TrustmotionError(f"{source}: joint {jd['Name']!r} has a rest rotation, which is not supported")
    return DeepMimicSkeleton(
        [jd["Name"] for jd in joints], [int(jd["Parent"]) for jd in joints],
        np.array([[jd["AttachX"], jd["AttachY"], jd["AttachZ"]] for jd in joints], dtype=np.float64),
        [jd["Type"] for jd in joints],
    )  # fmt: skip


def deepmimic_local_pose(frames: np.ndarray, skel: DeepMimicSkeleton, source: str):
    """(T, D) DeepMimic frames -> (durations (T,), root positions (T, 3), local rotations (T, J, 3, 3))."""
    from scipy.spatial.transform import Rotation

    dofs = [_DOFS[t] for t in skel.types]
    width = 1 + 3 + 4 + sum(dofs)
    if frames.ndim != 2 or frames.shape[1] != width:
        raise TrustmotionError(f"{source}: frames have {frames.shape[-1]} numbers, the skeleton needs {width}")
    t, j = frames.shape[0], len(skel.names)
    rot = np.broadcast_to(np.eye(3), (t, j, 3, 3)).copy()
    wxyz = frames[:, 4:8]
    rot[:, 0] = Rotation.from_quat(wxyz[:, [1, 2, 3, 0]]).as_matrix()
    col = 8
    for k, (typ, n) in enumerate(zip(skel.types, dofs, strict=True)):
        if k == 0 or n == 0:
            continue
        if typ == "spherical":
            q = frames[:, col : col + 4]
            rot[:, k] = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
        else:  # revolute: one angle (radians) about the joint's local z axis
            rot[:, k] = Rotation.from_rotvec(np.outer(frames[:, col], [0.0, 0.0, 1.0])).as_matrix()
        col += n
    return frames[:, 0], frames[:, 1:4], rot


def parse_deepmimic_motion(text: str, source: str) -> np.ndarray:
    try:
        frames = np.asarray(json.loads(text)["Frames"], dtype=np.float64)
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise TrustmotionError(f"{source}: not a DeepMimic motion file ({e})") from None
    if frames.ndim != 2 or frames.shape[0] < 2:
        raise TrustmotionError(f"{source}: needs at least 2 frames of equal length, got shape {frames.shape}")
    if not np.isfinite(frames).all():
        raise TrustmotionError(f"{source}: frame values contain NaN or infinity")
    return frames


def _deepmimic_clip(text: str, skel: DeepMimicSkeleton, source: str) -> tuple[np.ndarray, dict]:
    frames = parse_deepmimic_motion(text, source)
    durations, root, rot = deepmimic_local_pose(frames, skel, source)
    if np.any(durations[:-1] <= 0):
        raise TrustmotionError(f"{source}: frame durations must be positive")
    times = np.concatenate([[0.0], np.cumsum(durations[:-1])])
    pos, glob = resampled_fk(skel.parents, skel.offsets, root, rot, times)
    joints = apply_joint_map(pos, skel.names, DEEPMIMIC_SPEC, rotations=glob, source=source)
    meta = {"dataset": "deepmimic", "source": source, "src_fps": float(1.0 / np.median(durations[:-1])),
            "src_frames": int(frames.shape[0]), "src_up": "y"}  # fmt: skip
    return _finish(joints, meta)


def load_deepmimic_clips(archive: str | Path, members: list[str] | None = None) -> dict[str, tuple[np.ndarray, dict]]:
    """Several DeepMimic humanoid3d clips (default: all) in one pass over the archive:
    member -> (joints (T, 22, 3) metres Y-up 20 fps, meta)."""
    archive = Path(archive)
    members = list(members) if members is not None else list(_deepmimic_members(str(archive)))
    texts = _read_members(archive, set(members) | {DEEPMIMIC_SKELETON})
    skel = parse_deepmimic_skeleton(texts[DEEPMIMIC_SKELETON], f"{archive}:{DEEPMIMIC_SKELETON}")
    return {m: _deepmimic_clip(texts[m], skel, f"{archive}:{m}") for m in members}


def load_deepmimic_clip(archive: str | Path, member: str) -> tuple[np.ndarray, dict]:
    """One DeepMimic humanoid3d clip from the archive -> (joints (T, 22, 3) metres Y-up 20 fps, meta)."""
    return load_deepmimic_clips(archive, [member])[member]


# ----------------------------------------------------------------------------------------- corpus hook
def read_extra_clips(name: str, data_root: str | Path | None = None) -> list:
    """Clips of one extra set ("ase", "deepmimic" or "xia") as corpus `Clip`s (duplicate files skipped).

    content = the action name, style = the subset ("sword-shield", "amp", "deepmimic", "sie") or Xia style."""
    from trustmotion.data.bandai import Clip

    if name not in ("ase", "deepmimic", "xia"):
        raise TrustmotionError(f"unknown extra set {name!r}; choose ase, deepmimic or xia")
    chosen = [c for c in list_extra_clips(data_root) if c.dataset == name and not c.duplicate]
    if not chosen:
        raise TrustmotionError(f"{require_data_dir(data_root)}: extra set {name!r} has no clips")
    if name == "deepmimic":
        loaded = load_deepmimic_clips(chosen[0].path, [c.member for c in chosen])  # one pass over the archive
        pairs = [(c, loaded[c.member]) for c in chosen]
    else:
        loader = load_ase_clip if name == "ase" else load_xia_clip
        pairs = [(c, loader(c.path)) for c in chosen]
    out = []
    for clip, (joints, meta) in pairs:
        style = _subset(clip)
        meta.update(action=clip.action, unsafe=clip.unsafe, file=clip.name)
        out.append(Clip(key=f"{name}/{clip.name}", source=name, content=clip.action, style=style,
                        joints=joints, unsafe=clip.unsafe, meta=meta))  # fmt: skip
    return out


def _subset(clip: ExtraClip) -> str:
    if clip.dataset == "xia":
        return clip.name.split("_")[0]  # the Xia style: angry, old, sexy, ...
    if clip.dataset == "ase":
        return "amp" if clip.name.startswith("amp_humanoid") else "sword-shield"
    return "sie" if clip.name.startswith("sie_") else "deepmimic"


# ----------------------------------------------------------------------------------------- Xia (CMU BVH)
# Clip names are {style}_{content id}_{take}. The id indexes content_full_names of global_info/xia_dataset.yml,
# but whether from 0 or 1 is not stated; only the coarse content, which both readings agree on for the
# test clips here (01 walk, 13 run, 16 jump, 18 punch), is used.
_XIA_CONTENT = ("walk",) * 12 + ("run",) * 3 + ("jump",) * 2 + ("punch",) * 4 + ("kick",) * 2 + ("transition",) * 5


def xia_action(stem: str) -> str:
    m = re.fullmatch(r"([a-z]+)_(\d+)_\d+", stem)
    if not m:
        return action_name(stem)
    i = int(m.group(2))
    both = {_XIA_CONTENT[k] for k in (i, i - 1) if 0 <= k < len(_XIA_CONTENT)}
    return both.pop() if len(both) == 1 else "unknown"


def load_xia_clip(path: str | Path) -> tuple[np.ndarray, dict]:
    """Xia style BVH (CMU skeleton, 120 fps, CMU length units) -> (joints (T, 22, 3) metres Y-up 20 fps, meta):
    read, resampled, mapped, converted and checked as ``bvh_folder.import_bvh_clip`` does any clip
    (``joint_map.map_motion``), with the CMU map, units and Y up given."""
    path = Path(path)
    motion = read_bvh(path)
    src_frames, src_fps = motion.n_frames, motion.fps
    if src_frames < 2:
        raise TrustmotionError(f"{path}: needs at least 2 frames")
    try:
        mapped = map_motion(resample_motion(motion, TARGET_FPS), RigMap("CMU/Motionbuilder", CMU_SPEC), "cmu", "y")
    except TrustmotionError as e:
        raise TrustmotionError(f"{path}: {e}") from None
    meta = {"dataset": "xia", "source": str(path), "src_fps": src_fps, "src_frames": src_frames, "src_up": "y",
            "style": path.stem.split("_")[0]}  # fmt: skip
    return _finish(mapped.joints, meta)
