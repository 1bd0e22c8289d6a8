"""Your own BVH folder as a corpus: rig detection, units, up axis, frame rate, captions files, the import report.

The Bandai and Xia (CMU) clips are real rigs. Mixamo-, SMPL- and Unreal-named rigs and a deliberately odd rig
(renamed joints, extra finger joints, Z up, centimetres) are written here from a real clip's motion with
renamed and extended hierarchies; inserting a joint, dropping the root or turning the rig to Z up keeps every
original joint where it was, so the imports must agree with the original rig's."""

from __future__ import annotations

import json
import shutil
import tarfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from trustmotion.data.bvh_folder import (
    ImportOptions,
    import_bvh_clip,
    read_bvh_folder,
    read_caption_file,
)
from trustmotion.data.extras import canonicalize, load_xia_clip
from trustmotion.errors import TrustmotionError
from trustmotion.motion.bvh import (
    Motion,
    euler_to_matrix,
    forward_kinematics,
    local_rotations,
    matrix_to_euler,
    read_bvh,
)
from trustmotion.motion.bvh import write_motion_bvh as write
from trustmotion.motion.joint_map import (
    BANDAI_SPEC,
    CMU_SPEC,
    CMU_UNIT_TO_METRES,
    H3D_JOINT_NAMES,
    REFERENCE_BODY_SIZE_M,
    Z_UP_TO_Y_UP,
    Midpoint,
    bandai_joints,
    body_size,
    detect_rig,
    detect_units,
    detect_up,
    read_joint_map,
    scale_motion,
)

XIA = "extras/xia-style/style_transfer/data/xia_test"
BANDAI_TAR = "bandai-namco/bandai-namco-motiondataset.tar.xz"
BANDAI_WALK = "dataset-1_walk_normal_001.bvh"  # near the archive's start


@pytest.fixture(scope="module")
def xia_dir(data_root: Path) -> Path:
    path = data_root / XIA
    if not path.is_dir():
        pytest.skip(f"{path} is missing")
    return path


@pytest.fixture(scope="module")
def bandai_file(data_root: Path, tmp_path_factory) -> Path:
    """One real Bandai clip (cm, 30 fps, joint_Root above Hips), copied out of the archive."""
    tar = data_root / BANDAI_TAR
    if not tar.is_file():
        pytest.skip(f"{tar} is missing")
    out = tmp_path_factory.mktemp("bandai") / BANDAI_WALK
    with tarfile.open(tar, "r|xz") as tf:
        for member in tf:
            if member.name.endswith("/" + BANDAI_WALK):
                out.write_bytes(tf.extractfile(member).read())
                return out
    pytest.skip(f"{BANDAI_WALK} not in {tar}")


# ----------------------------------------------------------------------------------------- rig editing
def _set_local(m: Motion, local: np.ndarray) -> Motion:
    """The clip with new local rotation matrices (Euler angles in each joint's own order) and fresh positions."""
    rotations = np.zeros_like(m.rotations)
    for k, order in enumerate(m.rotation_orders):
        rotations[:, k] = matrix_to_euler(local[:, k], order).reshape(-1, 3)
    positions, _ = forward_kinematics(m.parents, m.translations, local)
    return replace(m, rotations=rotations, positions=positions)


def rename(m: Motion, names: dict[str, str]) -> Motion:
    return replace(m, joint_names=[names.get(n, n) for n in m.joint_names])


def drop_root(m: Motion) -> Motion:
    """The root's only child becomes the root: its global position and rotation go into its own channels."""
    (child,) = [k for k, p in enumerate(m.parents) if p == 0]
    local = local_rotations(m)
    pos, glob = forward_kinematics(m.parents, m.translations, local)
    keep = list(range(1, m.n_joints))
    translations = m.translations[:, keep].copy()
    translations[:, child - 1] = pos[:, child]
    local = local[:, keep]
    local[:, child - 1] = glob[:, child]
    offsets = m.offsets[keep].copy()
    offsets[child - 1] = 0.0
    channels = [list(c) for c in m.channels[1:]]
    order = m.rotation_orders[child]
    channels[child - 1] = ["Xposition", "Yposition", "Zposition"] + [f"{a}rotation" for a in order]
    out = replace(m, joint_names=m.joint_names[1:], parents=[p - 1 for p in m.parents[1:]], offsets=offsets,
                  channels=channels, rotations=m.rotations[:, keep], rotation_orders=m.rotation_orders[1:],
                  translations=translations, end_sites={k - 1: v for k, v in m.end_sites.items() if k})  # fmt: skip
    return _set_local(out, local)


def insert_joint(m: Motion, child: str, name: str, fraction: float = 0.5) -> Motion:
    """A joint ``fraction`` of the way along the bone to ``child``, not rotating, so every joint stays put."""
    c = m.index(child)
    p = m.parents[c]
    n = m.n_joints
    parents = list(m.parents) + [p]
    parents[c] = n
    translations = np.concatenate([m.translations, fraction * m.translations[:, c : c + 1]], axis=1)
    translations[:, c] *= 1 - fraction
    offsets = np.concatenate([m.offsets, fraction * m.offsets[c : c + 1]])
    offsets[c] *= 1 - fraction
    local = np.concatenate([local_rotations(m), np.broadcast_to(np.eye(3), (m.n_frames, 1, 3, 3))], axis=1)
    out = replace(m, joint_names=m.joint_names + [name], parents=parents, offsets=offsets,
                  channels=m.channels + [list(m.channels[c])], rotations=np.zeros((m.n_frames, n + 1, 3)),
                  rotation_orders=m.rotation_orders + [m.rotation_orders[c]], translations=translations)  # fmt: skip
    return _reorder(_set_local(out, local))


def add_leaves(m: Motion, parent: str, names: list[str], bone: float, seed: int = 0) -> Motion:
    """A chain of joints below ``parent`` (fingers, twist bones, end joints) with rotations of their own."""
    rng = np.random.default_rng(seed)
    local = local_rotations(m)
    for name in names:
        k = m.index(parent)
        off = np.array([bone, 0.0, 0.0])
        angles = rng.normal(scale=20.0, size=(m.n_frames, 1, 3))
        m = replace(m, joint_names=m.joint_names + [name], parents=m.parents + [k],
                    offsets=np.concatenate([m.offsets, off[None]]), channels=m.channels + [
                        ["Zrotation", "Xrotation", "Yrotation"]],
                    rotations=np.concatenate([m.rotations, angles], axis=1),
                    rotation_orders=m.rotation_orders + ["ZXY"],
                    translations=np.concatenate([m.translations, np.broadcast_to(off, (m.n_frames, 1, 3))], axis=1),
                    positions=m.positions)  # fmt: skip
        local = np.concatenate([local, euler_to_matrix(angles, "ZXY")], axis=1)
        parent = name
    return _reorder(_set_local(m, local))


def _reorder(m: Motion) -> Motion:
    """Joints in depth-first order (as a reader sees the written file), so indices match a re-read."""
    children = [[c for c in range(m.n_joints) if m.parents[c] == k] for k in range(m.n_joints)]
    order: list[int] = []

    def visit(k: int) -> None:
        order.append(k)
        for c in children[k]:
            visit(c)

    visit(m.parents.index(-1))
    new = {k: i for i, k in enumerate(order)}
    return replace(m, joint_names=[m.joint_names[k] for k in order],
                   parents=[-1 if m.parents[k] < 0 else new[m.parents[k]] for k in order],
                   offsets=m.offsets[order], channels=[m.channels[k] for k in order], rotations=m.rotations[:, order],
                   rotation_orders=[m.rotation_orders[k] for k in order], translations=m.translations[:, order],
                   positions=m.positions[:, order],
                   end_sites={new[k]: v for k, v in m.end_sites.items()})  # fmt: skip


def z_up(m: Motion) -> Motion:
    """The same rig authored Z up: rest offsets and translations turned by R, local rotations R·L·Rᵀ."""
    r = Z_UP_TO_Y_UP.T  # (x, y, z) Y-up -> (x, -z, y) Z-up
    local = r @ local_rotations(m) @ r.T
    out = replace(m, offsets=m.offsets @ r.T, translations=m.translations @ r.T,
                  end_sites={k: r @ v for k, v in m.end_sites.items()})  # fmt: skip
    return _set_local(out, local)


def leaf_to_end_site(m: Motion, name: str) -> Motion:
    """A leaf joint replaced by an End Site at its place (rigs without toe joints)."""
    k = m.index(name)
    assert k not in m.parents and np.ptp(m.translations[:, k], axis=0).max() < 1e-3
    keep = [j for j in range(m.n_joints) if j != k]
    new = {j: i for i, j in enumerate(keep)}
    sites = {new[j]: v for j, v in m.end_sites.items() if j != k} | {new[m.parents[k]]: m.translations[0, k]}
    return replace(m, joint_names=[m.joint_names[j] for j in keep],
                   parents=[-1 if m.parents[j] < 0 else new[m.parents[j]] for j in keep], offsets=m.offsets[keep],
                   channels=[m.channels[j] for j in keep], rotations=m.rotations[:, keep],
                   rotation_orders=[m.rotation_orders[j] for j in keep], translations=m.translations[:, keep],
                   positions=m.positions[:, keep], end_sites=sites)  # fmt: skip


def swap_sides(m: Motion) -> Motion:
    def swap(n: str) -> str:
        return n.replace("Left", "\0").replace("Right", "Left").replace("\0", "Right")

    return replace(m, joint_names=[swap(n) for n in m.joint_names])


# ----------------------------------------------------------------------------------------- rigs
MIXAMO = {
    "Hips": "mixamorig:Hips", "Spine": "mixamorig:Spine", "Chest": "mixamorig:Spine1", "Neck": "mixamorig:Neck",
    "Head": "mixamorig:Head", "Shoulder_L": "mixamorig:LeftShoulder", "UpperArm_L": "mixamorig:LeftArm",
    "LowerArm_L": "mixamorig:LeftForeArm", "Hand_L": "mixamorig:LeftHand", "Shoulder_R": "mixamorig:RightShoulder",
    "UpperArm_R": "mixamorig:RightArm", "LowerArm_R": "mixamorig:RightForeArm", "Hand_R": "mixamorig:RightHand",
    "UpperLeg_L": "mixamorig:LeftUpLeg", "LowerLeg_L": "mixamorig:LeftLeg", "Foot_L": "mixamorig:LeftFoot",
    "Toes_L": "mixamorig:LeftToeBase", "UpperLeg_R": "mixamorig:RightUpLeg", "LowerLeg_R": "mixamorig:RightLeg",
    "Foot_R": "mixamorig:RightFoot", "Toes_R": "mixamorig:RightToeBase",
}  # fmt: skip
UNREAL = {
    "joint_Root": "root", "Hips": "pelvis", "Spine": "spine_01", "Chest": "spine_02", "Neck": "neck_01",
    "Head": "head", "Shoulder_L": "clavicle_l", "UpperArm_L": "upperarm_l", "LowerArm_L": "lowerarm_l",
    "Hand_L": "hand_l", "Shoulder_R": "clavicle_r", "UpperArm_R": "upperarm_r", "LowerArm_R": "lowerarm_r",
    "Hand_R": "hand_r", "UpperLeg_L": "thigh_l", "LowerLeg_L": "calf_l", "Foot_L": "foot_l", "Toes_L": "ball_l",
    "UpperLeg_R": "thigh_r", "LowerLeg_R": "calf_r", "Foot_R": "foot_r", "Toes_R": "ball_r",
}  # fmt: skip
SMPL = {
    "Hips": "Pelvis", "UpperLeg_L": "L_Hip", "UpperLeg_R": "R_Hip", "Spine": "Spine1", "LowerLeg_L": "L_Knee",
    "LowerLeg_R": "R_Knee", "Foot_L": "L_Ankle", "Foot_R": "R_Ankle", "Chest": "Spine3", "Toes_L": "L_Foot",
    "Toes_R": "R_Foot", "Neck": "Neck", "Shoulder_L": "L_Collar", "Shoulder_R": "R_Collar", "Head": "Head",
    "UpperArm_L": "L_Shoulder", "UpperArm_R": "R_Shoulder", "LowerArm_L": "L_Elbow", "LowerArm_R": "R_Elbow",
    "Hand_L": "L_Wrist", "Hand_R": "R_Wrist",
}  # fmt: skip
FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")


def mixamo_rig(bandai: Motion) -> Motion:
    m = rename(drop_root(bandai), MIXAMO)
    m = insert_joint(m, "mixamorig:Neck", "mixamorig:Spine2")  # Mixamo's third spine joint
    for side in ("Left", "Right"):
        for finger in FINGERS:
            m = add_leaves(m, f"mixamorig:{side}Hand", [f"mixamorig:{side}Hand{finger}{i}" for i in range(1, 5)], 3.0)
        m = add_leaves(m, f"mixamorig:{side}ToeBase", [f"mixamorig:{side}Toe_End"], 5.0)
    return add_leaves(m, "mixamorig:Head", ["mixamorig:HeadTop_End"], 18.0)


def unreal_rig(bandai: Motion) -> Motion:
    m = rename(bandai, UNREAL)
    for s in ("l", "r"):
        m = add_leaves(m, f"upperarm_{s}", [f"upperarm_twist_01_{s}"], 10.0)
        m = add_leaves(m, f"lowerarm_{s}", [f"lowerarm_twist_01_{s}"], 10.0)
        m = add_leaves(m, f"thigh_{s}", [f"thigh_twist_01_{s}"], 10.0)
        m = add_leaves(m, f"calf_{s}", [f"calf_twist_01_{s}"], 10.0)
        for finger in ("thumb", "index", "middle", "ring", "pinky"):
            m = add_leaves(m, f"hand_{s}", [f"{finger}_0{i}_{s}" for i in (1, 2, 3)], 3.0)
    return add_leaves(m, "root", ["ik_foot_root", "ik_foot_l"], 1.0)


def smpl_rig(bandai: Motion) -> Motion:
    m = insert_joint(rename(drop_root(bandai), SMPL), "Spine3", "Spine2")  # at the Spine-Chest midpoint
    for s in ("L", "R"):
        m = add_leaves(m, f"{s}_Wrist", [f"{s}_Hand"], 8.0)  # SMPL's 24-joint hands
    return m


# The odd rig: German joint names nobody's detector knows, five three-joint fingers per hand.
ODD = {
    "Hips": "Becken", "LHipJoint": "HuefteLi", "LeftUpLeg": "OberschenkelLi", "LeftLeg": "UnterschenkelLi",
    "LeftFoot": "FussLi", "LeftToeBase": "ZehenLi", "RHipJoint": "HuefteRe", "RightUpLeg": "OberschenkelRe",
    "RightLeg": "UnterschenkelRe", "RightFoot": "FussRe", "RightToeBase": "ZehenRe", "LowerBack": "Kreuz",
    "Spine": "Ruecken", "Spine1": "Brust", "Neck": "HalsAnsatz", "Neck1": "Hals", "Head": "Kopf",
    "LeftShoulder": "SchulterLi", "LeftArm": "OberarmLi", "LeftForeArm": "UnterarmLi", "LeftHand": "HandLi",
    "LeftFingerBase": "FingerLi", "LeftHandIndex1": "ZeigefingerLi", "LThumb": "DaumenLi",
    "RightShoulder": "SchulterRe", "RightArm": "OberarmRe", "RightForeArm": "UnterarmRe", "RightHand": "HandRe",
    "RightFingerBase": "FingerRe", "RightHandIndex1": "ZeigefingerRe", "RThumb": "DaumenRe",
}  # fmt: skip
ODD_MAP = """# the odd rig's joints for the 22 HumanML3D joints (CMU's rules: see joint_map.CMU_SPEC)
pelvis: Becken
left_hip: OberschenkelLi
right_hip: OberschenkelRe
spine1: Ruecken
left_knee: UnterschenkelLi
right_knee: UnterschenkelRe
spine2: {midpoint: [Ruecken, Brust]}
left_ankle: FussLi
right_ankle: FussRe
spine3: Brust
left_foot: ZehenLi
right_foot: ZehenRe
neck: Hals
left_collar: {midpoint: [Brust, OberarmLi]}
right_collar: {midpoint: [Brust, OberarmRe]}
head: Kopf
left_shoulder: OberarmLi
right_shoulder: OberarmRe
left_elbow: UnterarmLi
right_elbow: UnterarmRe
left_wrist: HandLi
right_wrist: HandRe
"""


def odd_rig(xia: Motion) -> Motion:
    m = rename(xia, ODD)
    for s in ("Li", "Re"):
        for finger in ("Daumen2", "Zeige2", "Mittel", "Ring", "Klein"):
            m = add_leaves(m, f"Hand{s}", [f"{finger}{i}{s}" for i in (1, 2, 3)], 0.5)
    return z_up(scale_motion(m, CMU_UNIT_TO_METRES * 100))  # centimetres, Z up


def _xia_motion(xia_dir: Path, name: str = "neutral_01_000") -> tuple[Path, Motion]:
    path = xia_dir / f"{name}.bvh"
    return path, read_bvh(path)


def _import(motion: Motion, tmp_path: Path, name: str, **options) -> tuple:
    path = write(motion, tmp_path / f"{name}.bvh")
    clip = import_bvh_clip(path, ImportOptions(**options))
    return clip.joints, clip


# ----------------------------------------------------------------------------------------- real rigs
def test_detected_specs_are_the_hand_written_ones(xia_dir, bandai_file):
    cmu = detect_rig(read_bvh(xia_dir / "neutral_01_000.bvh"))
    assert cmu.spec == CMU_SPEC and cmu.convention == "CMU/Motionbuilder"
    report = cmu.report()
    assert report["mapped"]["neck"] == "Neck1" and report["mapped"]["left_foot"] == "LeftToeBase"
    assert report["synthesised"] == {"spine2": "midpoint of Spine and Spine1",
                                     "left_collar": "midpoint of Spine1 and LeftArm",
                                     "right_collar": "midpoint of Spine1 and RightArm"}  # fmt: skip
    bandai = detect_rig(read_bvh(bandai_file))
    assert bandai.spec == BANDAI_SPEC and bandai.convention == "Bandai/Unity"


def test_real_clips_import_as_their_own_loaders_read_them(xia_dir, bandai_file):
    for path in sorted(xia_dir.glob("*.bvh"))[:3]:
        clip = import_bvh_clip(path)
        ref, _ = load_xia_clip(path)
        assert np.abs(canonicalize(clip.joints) - ref).max() < 1e-5, path.name
        assert clip.info["units"] == "cmu" and clip.info["up"] == "y" and abs(clip.info["fps"] - 120) < 0.01
    clip = import_bvh_clip(bandai_file)
    assert np.abs(clip.joints - bandai_joints(read_bvh(bandai_file))).max() < 1e-9
    assert (clip.info["units"], clip.info["up"], round(clip.info["fps"])) == ("cm", "y", 30)
    assert 0.5 < clip.info["body_size_m"] / REFERENCE_BODY_SIZE_M < 1.2


def test_reference_body_size_is_the_example_skeleton(h3d_ref):
    example = np.load(h3d_ref / "extra" / "skeleton_example_h3d.npy")[None, :22]
    assert abs(body_size(example) - REFERENCE_BODY_SIZE_M) < 1e-3


# ----------------------------------------------------------------------------------------- renamed rigs
def test_mixamo_rig_maps_onto_the_same_joints(bandai_file, tmp_path):
    bandai = read_bvh(bandai_file)
    ref = import_bvh_clip(bandai_file).joints
    joints, clip = _import(mixamo_rig(bandai), tmp_path, "mixamo")
    assert clip.rig.convention == "Mixamo"
    mapped = clip.rig.report()["mapped"]
    assert (mapped["spine1"], mapped["spine2"], mapped["spine3"]) == (
        "mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2")
    assert mapped["left_foot"] == "mixamorig:LeftToeBase" and mapped["left_wrist"] == "mixamorig:LeftHand"
    assert clip.rig.report()["synthesised"] == {}
    same = [k for k in range(22) if k not in (6, 9)]
    assert np.abs(joints[:, same] - ref[:, same]).max() < 1e-5
    # three spine joints: spine2 is the middle one (Bandai's Chest), spine3 the inserted one half-way to the neck
    assert np.abs(joints[:, 6] - ref[:, 9]).max() < 1e-5
    assert np.abs(joints[:, 9] - (ref[:, 9] + ref[:, 12]) / 2).max() < 1e-5


def test_unreal_and_smpl_rigs_map_onto_the_same_joints(bandai_file, tmp_path):
    ref = import_bvh_clip(bandai_file).joints
    bandai = read_bvh(bandai_file)
    joints, clip = _import(unreal_rig(bandai), tmp_path, "unreal")
    assert clip.rig.convention == "Unreal" and clip.rig.report()["mapped"]["left_collar"] == "clavicle_l"
    assert clip.rig.report()["mapped"]["left_shoulder"] == "upperarm_l"  # not the twist bone below it
    assert np.abs(joints - ref).max() < 1e-5
    joints, clip = _import(smpl_rig(bandai), tmp_path, "smpl")
    mapped = clip.rig.report()["mapped"]
    assert clip.rig.convention == "SMPL"
    # SMPL's words: "foot" is the toe, "shoulder" the upper arm, the wrist is not the hand below it
    assert (mapped["left_ankle"], mapped["left_foot"]) == ("L_Ankle", "L_Foot")
    assert (mapped["left_collar"], mapped["left_shoulder"], mapped["left_wrist"]) == ("L_Collar", "L_Shoulder",
                                                                                       "L_Wrist")
    assert mapped["spine2"] == "Spine2"
    assert np.abs(joints - ref).max() < 1e-5


def test_a_rig_without_toes_uses_the_end_site_below_the_ankle(bandai_file, tmp_path):
    ref = import_bvh_clip(bandai_file).joints
    m = leaf_to_end_site(leaf_to_end_site(read_bvh(bandai_file), "Toes_L"), "Toes_R")
    joints, clip = _import(m, tmp_path, "no_toes")
    assert clip.rig.report()["synthesised"] == {"spine2": "midpoint of Spine and Chest",
                                                "left_foot": "End Site below Foot_L",
                                                "right_foot": "End Site below Foot_R"}  # fmt: skip
    assert np.abs(joints - ref).max() < 1e-5
    del m.end_sites[m.index("Foot_L")]
    with pytest.raises(TrustmotionError, match="no toe joint below the left ankle \\(Foot_L\\) and no End Site"):
        _import(m, tmp_path, "no_toes_no_site")


def test_units_and_up_axis_are_detected_and_change_nothing(xia_dir, tmp_path):
    path, xia = _xia_motion(xia_dir)
    ref = import_bvh_clip(path).joints
    variants = {
        "m, Y up": (scale_motion(xia, CMU_UNIT_TO_METRES), "m", "y"),
        "cm, Z up": (z_up(scale_motion(xia, CMU_UNIT_TO_METRES * 100)), "cm", "z"),
        "mm, Z up": (z_up(scale_motion(xia, CMU_UNIT_TO_METRES * 1000)), "mm", "z"),
        "inch, Y up": (scale_motion(xia, CMU_UNIT_TO_METRES / 0.0254), "inch", "y"),
    }
    for k, (motion, units, up) in enumerate(variants.values()):
        joints, clip = _import(motion, tmp_path, f"v{k}")
        assert (clip.info["units"], clip.info["up"]) == (units, up)
        assert np.abs(joints - ref).max() < 1e-5, (units, up)
    # given instead of detected: the same joints
    joints, clip = _import(variants["cm, Z up"][0], tmp_path, "given", units="cm", up="z")
    assert not clip.info["units_detected"] and np.abs(joints - ref).max() < 1e-5


def test_odd_rig_needs_a_joint_map_and_then_matches(xia_dir, tmp_path):
    path, xia = _xia_motion(xia_dir)
    ref = import_bvh_clip(path).joints
    odd = write(odd_rig(xia), tmp_path / "odd.bvh")
    with pytest.raises(TrustmotionError, match="cannot map automatically: no joint named as the left thigh, "
                       "left knee, left ankle, left upper arm, left elbow, left wrist, right thigh"):
        import_bvh_clip(odd)
    (tmp_path / "odd.yaml").write_text(ODD_MAP)
    clip = import_bvh_clip(odd, ImportOptions(joint_map=tmp_path / "odd.yaml"))
    assert (clip.info["units"], clip.info["up"]) == ("cm", "z")
    assert clip.rig.report()["synthesised"]["left_collar"] == "midpoint of Brust and OberarmLi"
    assert np.abs(clip.joints - ref).max() < 1e-5


def test_swapped_sides_are_refused(xia_dir, tmp_path):
    _, xia = _xia_motion(xia_dir)
    path = write(swap_sides(xia), tmp_path / "swapped.bvh")
    with pytest.raises(TrustmotionError, match="left and right look swapped"):
        import_bvh_clip(path)


def test_fps_option_overrides_the_frame_time(xia_dir, tmp_path):
    path, xia = _xia_motion(xia_dir)
    given = import_bvh_clip(path, ImportOptions(fps=60.0))
    rewritten = import_bvh_clip(write(replace(xia, fps=60.0), tmp_path / "at60.bvh"))
    assert given.info["fps"] == 60.0 and not given.info["fps_detected"]
    assert len(given.joints) == (xia.n_frames - 1) // 3 + 1  # twice as long at 20 fps
    assert np.abs(given.joints - rewritten.joints).max() < 1e-5


def test_unit_and_up_detection_refuse_what_they_cannot_tell(xia_dir):
    joints = import_bvh_clip(xia_dir / "neutral_01_000.bvh").joints  # metres, Y up
    assert detect_units(joints)[0] == "m" and detect_units(joints / 0.01)[0] == "cm"
    assert detect_units(joints / CMU_UNIT_TO_METRES)[0] == "cmu" and detect_units(joints / 0.0254)[0] == "inch"
    with pytest.raises(TrustmotionError, match="cannot tell the length unit"):
        detect_units(joints * 1e5)
    assert detect_up(joints) == "y" and detect_up(joints @ Z_UP_TO_Y_UP) == "z"
    with pytest.raises(TrustmotionError, match="points along -Y"):
        detect_up(joints * np.array([1.0, -1.0, -1.0]))
    with pytest.raises(TrustmotionError, match=r"points along \+X"):
        detect_up(joints[..., [1, 0, 2]])


# ----------------------------------------------------------------------------------------- joint map files
def test_joint_map_file_errors(tmp_path, xia_dir):
    def bad(text: str, match: str) -> None:
        (tmp_path / "m.yaml").write_text(text)
        with pytest.raises(TrustmotionError, match=match):
            read_joint_map(tmp_path / "m.yaml")

    bad(ODD_MAP.replace("pelvis:", "hips:"), r"unknown HumanML3D joint\(s\) hips")
    bad(ODD_MAP.replace("head: Kopf\n", ""), "no entry for head")
    bad(ODD_MAP.replace("{midpoint: [Ruecken, Brust]}", "{middle: [Ruecken, Brust]}"), "unknown rule 'middle'")
    bad(ODD_MAP.replace("{midpoint: [Ruecken, Brust]}", "{midpoint: [Ruecken]}"), "midpoint takes a list of 2")
    bad(ODD_MAP.replace("{midpoint: [Ruecken, Brust]}", "{along: [Ruecken, Brust, x]}"), "'x' is not a number")
    bad("pelvis: [unclosed", "not valid YAML")
    bad("- a\n- b\n", "expected a mapping")
    with pytest.raises(TrustmotionError, match="cannot read the joint map"):
        read_joint_map(tmp_path / "none.yaml")
    (tmp_path / "latin1.yaml").write_bytes("pelvis: H\u00fcfte\n".encode("latin-1"))
    with pytest.raises(TrustmotionError, match="latin1.yaml: the joint map is not UTF-8 text"):
        read_joint_map(tmp_path / "latin1.yaml")
    (tmp_path / "bom.yaml").write_bytes(b"\xef\xbb\xbf" + ODD_MAP.encode())
    assert read_joint_map(tmp_path / "bom.yaml")[0] == "Becken"
    rules = ODD_MAP.replace("left_foot: ZehenLi", "left_foot: {end_site: ZehenLi}").replace(
        "spine2: {midpoint: [Ruecken, Brust]}", "spine2: {blend: [[Ruecken, 0.5], [Brust, 0.5]]}")
    (tmp_path / "m.yaml").write_text(rules)
    spec = read_joint_map(tmp_path / "m.yaml")
    assert spec[6] == Midpoint("Ruecken", "Brust") and str(spec[10]) == "EndSite(joint='ZehenLi')"
    # a map naming joints the skeleton lacks: the clip is refused, saying which
    with pytest.raises(TrustmotionError, match="the joint map names joints this skeleton lacks: Becken, Brust"):
        import_bvh_clip(xia_dir / "neutral_01_000.bvh", ImportOptions(joint_map=tmp_path / "m.yaml"))


# ----------------------------------------------------------------------------------------- captions files
def test_caption_files_tsv_and_json(tmp_path):
    tsv = tmp_path / "c.tsv"
    tsv.write_text("clip\tcaption\tstart\tend\n# a comment\nwalk\ta person walks\nwalk\tsteps  forward\t0.5\t3\n"
                   "sub/run.bvh\ta person runs\t\t\n")
    spans = read_caption_file(tsv)
    assert [(s.clip, s.text, s.start, s.end) for s in spans] == [
        ("walk", "a person walks", None, None), ("walk", "steps forward", 0.5, 3.0),
        ("sub/run.bvh", "a person runs", None, None)]  # fmt: skip
    assert spans[1].where == f"{tsv}:4"
    as_dict = tmp_path / "d.json"
    as_dict.write_text(json.dumps({"walk": ["a person walks", {"caption": "steps forward", "start": 0.5, "end": 3}],
                                   "sub/run.bvh": ["a person runs"]}))
    as_list = tmp_path / "l.json"
    as_list.write_text(json.dumps([{"clip": "walk", "caption": "a person walks"},
                                   {"clip": "walk", "caption": "steps forward", "start": 0.5, "end": 3.0},
                                   {"clip": "sub/run.bvh", "caption": "a person runs"}]))  # fmt: skip
    for path in (as_dict, as_list):
        assert [(s.clip, s.text, s.start, s.end) for s in read_caption_file(path)] == [
            (s.clip, s.text, s.start, s.end) for s in spans]
    # a byte-order mark (as Windows editors write UTF-8) is not part of the first clip's name
    for path, text in ((tmp_path / "bom.tsv", tsv.read_text()), (tmp_path / "bom.json", as_dict.read_text())):
        path.write_bytes(b"\xef\xbb\xbf" + text.encode())
        assert [(s.clip, s.text, s.start, s.end) for s in read_caption_file(path)] == [
            (s.clip, s.text, s.start, s.end) for s in spans]


@pytest.mark.parametrize(("text", "match"), [
    ("walk\ta person walks\t1.0\n", r"c.txt:1: expected 2 or 4 tab-separated columns .* found 3"),
    ("walk\ta person walks\n\tno clip\n", "c.txt:2: no clip name"),
    ("walk\t  \n", "c.txt:1: empty caption"),
    ("walk\ta person # walks\n", "may not contain '#'"),
    ("walk\ta person walks\t2\t1\n", "start 2 s and end 1 s must satisfy"),
    ("walk\ta person walks\tx\t1\n", "start/end are not numbers"),
    ('{"walk": [{"caption": "a person walks", "start": true, "end": 3}]}', "start/end are not numbers: True, 3"),
    ('{"walk": [{"caption": "a person walks", "start": 0, "end": false}]}', "start/end are not numbers: 0, False"),
    ('{"walk": [{"caption": "a person walks", "start": [1], "end": 3}]}', "start/end are not numbers"),
    ('{"walk": [{"caption": "a person walks", "start": 1e400, "end": 3}]}', "start/end are not finite numbers: inf"),
    ("walk\ta person walks\t\t1\n", "both start and end"),
    ('{"walk": "a person walks"}', "expected a list of captions"),
    ('[{"clip": "walk", "text": "a person walks"}]', r"unknown field\(s\) text"),
    ('[{"caption": "a person walks"}]', "entry 0: no clip name"),
    ('{"walk": [', "not valid JSON"),
    ("# only a comment\n", "no captions"),
])  # fmt: skip
def test_caption_file_errors_name_the_line(tmp_path, text, match):
    path = tmp_path / "c.txt"
    path.write_text(text)
    with pytest.raises(TrustmotionError, match=match):
        read_caption_file(path)


# ----------------------------------------------------------------------------------------- a folder as a corpus
@pytest.fixture(scope="module")
def mocap_folder(xia_dir, bandai_file, tmp_path_factory) -> tuple[Path, Path]:
    """A user's folder: four CMU clips long enough and one too short, a Mixamo clip with sub-clip captions, the
    odd rig (no map given), a truncated file and a clip nobody captioned."""
    root = tmp_path_factory.mktemp("mocap")
    src = root / "mocap"
    (src / "xia").mkdir(parents=True)
    for name in ("neutral_01_000", "sexy_01_000", "sexy_01_001", "strutting_01_000", "angry_13_000"):
        shutil.copy(xia_dir / f"{name}.bvh", src / "xia")
    (src / "mixamo").mkdir()
    write(mixamo_rig(read_bvh(bandai_file)), src / "mixamo" / "walk.bvh")
    write(odd_rig(read_bvh(xia_dir / "neutral_01_000.bvh")), src / "odd.bvh")
    text = (xia_dir / "old_13_000.bvh").read_text().splitlines()
    (src / "broken.bvh").write_text("\n".join(text[:-20]) + "\n")
    shutil.copy(xia_dir / "neutral_16_000.bvh", src / "nobody.bvh")
    captions = root / "captions.tsv"
    captions.write_text(
        "clip\tcaption\tstart\tend\n"
        "neutral_01_000\ta person walks forward\n"
        "neutral_01_000\tsomeone walks ahead calmly\n"
        "xia/sexy_01_000.bvh\ta person walks swaying the hips\n"
        "sexy_01_001\ta person walks with a swagger\n"
        "strutting_01_000\ta person struts forward\n"
        "angry_13_000\tan angry person runs\n"
        "mixamo/walk\ta person walks forward at a normal pace\n"
        "mixamo/walk\tthe person takes a few steps\t0.5\t3.0\n"
        "mixamo/walk\tthe person keeps walking\t3\t6\n"
        "mixamo/walk\tthey walk on\t3.0\t6.0\n"
        "odd\ta person walks\n"
        "broken\ta person runs\n"
    )
    return src, captions


def test_folder_import_report(mocap_folder):
    src, captions = mocap_folder
    clips, report = read_bvh_folder(src, captions, progress=False)
    left_out = {s["file"]: s["reason"] for s in report["left_out"]}
    assert set(left_out) == {"odd", "broken", "nobody"}
    assert left_out["odd"].startswith("cannot map automatically: no joint named as the left thigh")
    assert "truncated" in left_out["broken"] and left_out["nobody"] == "no caption in captions.tsv"
    assert [(s["file"], s["span"]) for s in report["too_short"]] == [("xia/angry_13_000", "whole clip")]
    assert {r["convention"]: r["files"] for r in report["rigs"]} == {"CMU/Motionbuilder": 5, "Mixamo": 1}
    by_file = {c["file"]: c for c in report["imported"]}
    assert by_file["mixamo/walk"]["units"] == "cm" and by_file["xia/neutral_01_000"]["units"] == "cmu"
    keys = {c.key: c for c in clips}
    assert set(keys) == {"bvh/xia/neutral_01_000", "bvh/xia/sexy_01_000", "bvh/xia/sexy_01_001",
                         "bvh/xia/strutting_01_000", "bvh/mixamo/walk", "bvh/mixamo/walk@0.5-3",
                         "bvh/mixamo/walk@3-6"}  # fmt: skip
    assert keys["bvh/xia/neutral_01_000"].captions == ("a person walks forward", "someone walks ahead calmly")
    assert keys["bvh/mixamo/walk@3-6"].captions == ("the person keeps walking", "they walk on")
    span = keys["bvh/mixamo/walk@3-6"]
    whole = keys["bvh/mixamo/walk"]
    assert span.frame_offset == 60 and len(span.joints) == 61 and {span.unit, whole.unit} == {"bvh/mixamo/walk"}
    # a sub-clip is the same motion as that part of the whole clip, canonicalized on its own
    assert np.abs(canonicalize(whole.joints[60:121]) - span.joints).max() < 1e-5


def test_folder_errors_before_anything_is_read(mocap_folder, tmp_path):
    src, captions = mocap_folder
    bad = tmp_path / "c.tsv"
    bad.write_text(captions.read_text() + "missing_clip\ta person waves\nxia/nothing\ta person\n")
    with pytest.raises(TrustmotionError, match="names clip\\(s\\) with no BVH file in the folder: missing_clip, "
                       "xia/nothing"):
        read_bvh_folder(src, bad, progress=False)
    bad.write_text("mixamo/walk\ta person walks\t5\t9.5\n")
    with pytest.raises(TrustmotionError, match="c.tsv:1: end 9.5 s is past the clip's end \\(6.47 s\\)"):
        read_bvh_folder(src, bad, progress=False)
    bad.write_text("odd\ta person walks\n")
    with pytest.raises(TrustmotionError, match="no clip of .* could be imported: odd: cannot map automatically"):
        read_bvh_folder(src, bad, progress=False)
    with pytest.raises(TrustmotionError, match="BVH folder not found"):
        read_bvh_folder(tmp_path / "none", captions, progress=False)


def test_cli_builds_a_corpus_every_command_reads(mocap_folder, tmp_path, capsys):
    from trustmotion.cli import main
    from trustmotion.data.humanml3d import load_labels, load_split

    src, captions = mocap_folder
    out = tmp_path / "corpus"
    argv = ["data", "build", "bvh", "--source", str(src), "--captions", str(captions), "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "rig Mixamo (1 file(s))" in printed and "left out odd: cannot map automatically" in printed
    assert "too short xia/angry_13_000 (whole clip)" in printed
    labels = load_labels(out)
    assert len(labels) == 14 and {lab["source"] for lab in labels.values()} == {"bvh"}
    splits = {lab["clip"]: lab["split"] for lab in labels.values()}
    assert len({splits[k] for k in splits if k.startswith("bvh/mixamo/walk")}) == 1  # a file's spans together
    samples = [s for split in ("train", "val", "test") for s in load_split(out, split)]
    texts = {c for s in samples for c in s.captions}
    assert "the person keeps walking" in texts and "a person struts forward" in texts
    assert all(s.features.shape[1] == 263 and np.isfinite(s.features).all() for s in samples)
    span = next(lab for lab in labels.values() if lab["clip"] == "bvh/mixamo/walk@3-6" and not lab["mirrored"])
    assert (span["frame_start"], span["frame_end"]) == (60, 121)
    assert json.loads((out / "import.json").read_text())["clips"] == 7
    # the same inputs again: nothing to do; other captions into the same folder: refused, nothing replaced
    before = sorted(p.name for p in (out / "texts").iterdir())
    assert main(argv) == 0 and "is up to date" in capsys.readouterr().out
    other = tmp_path / "other.tsv"
    other.write_text("neutral_01_000\ta person walks\n")
    argv[argv.index(str(captions))] = str(other)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is not empty" in err and "--overwrite" in err
    assert sorted(p.name for p in (out / "texts").iterdir()) == before
    # a captions file naming a clip that is not there: one line, no output folder
    other.write_text("nowhere\ta person walks\n")
    assert main(argv[:-1] + [str(tmp_path / "new")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nowhere" in err and not (tmp_path / "new").exists()
    assert main(["data", "build", "bandai", "--captions", str(captions), "--out", str(tmp_path / "b")]) == 2
    assert "--captions applies to 'data build bvh'" in capsys.readouterr().err


def test_this_projects_own_bvh_imports_back(bandai_file, tmp_path):
    from trustmotion.motion.bvh import write_bvh

    joints = import_bvh_clip(bandai_file).joints
    for units in ("m", "cm"):
        path = write_bvh(joints, tmp_path / f"own_{units}.bvh", units=units)
        clip = import_bvh_clip(path)
        assert clip.rig.convention == "SMPL" and clip.rig.report()["mapped"] == dict(zip(
            H3D_JOINT_NAMES, H3D_JOINT_NAMES, strict=True))  # fmt: skip
        assert clip.info["units"] == units and np.abs(clip.joints - joints).max() < 1e-4


def test_a_users_folder_trains_and_comes_back_on_the_users_rig(mocap_folder, tmp_path, capsys):
    """The README's path end to end on a tiny budget: build the corpus, train a few steps, export the bundle,
    generate onto the user's own Mixamo rig; bvhio reads the file with the rig's joint names."""
    import bvhio

    from trustmotion.cli import main

    src, captions = mocap_folder
    corpus, run, bundle, out = tmp_path / "corpus", tmp_path / "run", tmp_path / "mine.safetensors", tmp_path / "gen"
    assert main(["data", "build", "bvh", "--source", str(src), "--captions", str(captions), "--out", str(corpus)]) == 0
    assert main(["train", "generator", "--config", "dip_default", "--data", str(corpus), "--out", str(run),
                 "--threads", "1", "--set", "steps=3", "val_every=3", "ckpt_every=3", "batch_size=4"]) == 0
    assert main(["train", "export", str(run), "--data", str(corpus), "--out", str(bundle)]) == 0
    rig = src / "mixamo" / "walk.bvh"
    capsys.readouterr()
    assert main(["generate", "a person walks forward", "--model", str(bundle), "--seconds", "2", "--rig", str(rig),
                 "--out", str(out), "--video", "none", "--no-prompt-gate"]) == 0
    written = out / "motion_walk.bvh"
    assert str(written) in capsys.readouterr().out
    names = [j.Name for j, _, _ in bvhio.readAsHierarchy(str(written)).layout()]
    assert names == [j.Name for j, _, _ in bvhio.readAsHierarchy(str(rig)).layout()]
    assert len(read_bvh(written).positions) == 40
