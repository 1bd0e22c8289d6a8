"""Joint maps: synthesis rules, the Bandai table, unit conversion, on synthetic and real skeletons."""

from __future__ import annotations

import tarfile
from pathlib import Path

import numpy as np
import pytest

from trustmotion.errors import TrustmotionError
from trustmotion.motion.bvh import parse_bvh
from trustmotion.motion.joint_map import (
    BANDAI_SPEC,
    H3D_JOINT_NAMES,
    H3D_PARENTS,
    AlongBone,
    Blend,
    LocalPoint,
    Midpoint,
    Offset,
    apply_joint_map,
    bandai_joints,
    bandai_to_metres,
    missing_joints,
)
from trustmotion.motion.skeleton import JOINT_NAMES, PARENTS

# shared/data/README.md, "Mapping to the 22 HumanML3D (SMPL) joints".
README_TABLE = {
    "pelvis": "Hips", "left_hip": "UpperLeg_L", "right_hip": "UpperLeg_R", "spine1": "Spine",
    "left_knee": "LowerLeg_L", "right_knee": "LowerLeg_R", "left_ankle": "Foot_L", "right_ankle": "Foot_R",
    "spine3": "Chest", "left_foot": "Toes_L", "right_foot": "Toes_R", "neck": "Neck",
    "left_collar": "Shoulder_L", "right_collar": "Shoulder_R", "head": "Head", "left_shoulder": "UpperArm_L",
    "right_shoulder": "UpperArm_R", "left_elbow": "LowerArm_L", "right_elbow": "LowerArm_R",
    "left_wrist": "Hand_L", "right_wrist": "Hand_R",
}  # fmt: skip


def test_names_and_parents_match_the_skeleton_module():
    assert H3D_JOINT_NAMES == JOINT_NAMES and H3D_PARENTS == PARENTS


def test_bandai_spec_is_the_readme_table():
    for name, entry in zip(H3D_JOINT_NAMES, BANDAI_SPEC, strict=True):
        if name == "spine2":
            assert entry == Midpoint("Spine", "Chest")
        else:
            assert entry == README_TABLE[name], name


def _toy():
    names = ["a", "b", "c"]
    pos = np.array([[[0.0, 0, 0], [2, 0, 0], [0, 4, 0]], [[1.0, 1, 1], [1, 3, 1], [1, 1, 5]]])
    quarter_turn = np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]])  # -90 degrees about z
    rot = np.stack([np.broadcast_to(np.eye(3), (3, 3, 3)), np.broadcast_to(quarter_turn, (3, 3, 3))])
    return names, pos, rot


def test_rules_compute_what_they_say():
    names, pos, rot = _toy()
    ctx_spec = [Midpoint("a", "b"), Blend((("a", 0.25), ("c", 0.75))), AlongBone("a", "c", 1.5),
                Offset("a", "a", "b", 0.5), LocalPoint("b", (0.0, 1.0, 0.0)), Midpoint(Midpoint("a", "b"), "c")]
    spec = ctx_spec + ["a"] * (22 - len(ctx_spec))
    out = apply_joint_map(pos, names, spec, rotations=rot)
    assert out.shape == (2, 22, 3)
    assert np.allclose(out[:, 0], (pos[:, 0] + pos[:, 1]) / 2)
    assert np.allclose(out[:, 1], 0.25 * pos[:, 0] + 0.75 * pos[:, 2])
    assert np.allclose(out[:, 2], pos[:, 0] + 1.5 * (pos[:, 2] - pos[:, 0]))
    assert np.allclose(out[0, 3], [0.5, 0, 0]) and np.allclose(out[1, 3], [1, 1.5, 1])
    assert np.allclose(out[0, 4], [2, 1, 0])  # identity rotation
    assert np.allclose(out[1, 4], pos[1, 1] + rot[1, 1] @ [0, 1, 0])
    assert np.allclose(out[:, 5], ((pos[:, 0] + pos[:, 1]) / 2 + pos[:, 2]) / 2)
    assert np.allclose(out[:, 6:], pos[:, :1])


def test_missing_joints_are_listed():
    names, pos, _ = _toy()
    spec = ["a", Midpoint("b", "Spine"), AlongBone("Chest", "c", 0.5)] + ["a"] * 19
    assert missing_joints(names, spec) == ["Chest", "Spine"]
    with pytest.raises(TrustmotionError, match="toy: joint map needs joints the skeleton lacks: Chest, Spine"):
        apply_joint_map(pos, names, spec, source="toy")
    with pytest.raises(TrustmotionError, match="22 entries"):
        apply_joint_map(pos, names, ["a"] * 21)
    with pytest.raises(TrustmotionError, match="rotations"):
        apply_joint_map(pos, names, [LocalPoint("a", (0, 0, 1))] + ["a"] * 21)
    with pytest.raises(TrustmotionError, match=r"\(T, 3, 3\)"):
        apply_joint_map(pos[:, :2], names, ["a"] * 22)


WANTED = ("dataset-1_walk-left_tired_001.bvh", "dataset-1_walk_normal_001.bvh")  # both near the archive's start


@pytest.fixture(scope="module")
def bandai_motions(data_root: Path) -> dict:
    path = data_root / "bandai-namco/bandai-namco-motiondataset.tar.xz"
    if not path.is_file():
        pytest.skip(f"{path} is missing")
    out = {}
    with tarfile.open(path, "r|xz") as tf:
        for member in tf:
            stem = member.name.rsplit("/", 1)[-1]
            if stem in WANTED:
                out[stem] = parse_bvh(tf.extractfile(member).read().decode(), member.name)
                if len(out) == len(WANTED):
                    return out
    pytest.skip(f"{WANTED} not found in {path}")


def test_bandai_to_metres(bandai_motions):
    cm = bandai_motions[WANTED[0]]
    m = bandai_to_metres(cm)
    assert np.allclose(m.positions, cm.positions / 100) and np.allclose(m.offsets, cm.offsets / 100)
    assert 0.7 < m.positions[:, m.index("Hips"), 1].mean() < 1.1  # hips about 90 cm up


def _bone(x: np.ndarray, k: int) -> float:
    return float(np.linalg.norm(x[:, k] - x[:, H3D_PARENTS[k]], axis=-1).mean())


def test_bandai_joints_are_human_and_match_humanml3d_limbs(bandai_motions, h3d_ref):
    ref = np.load(h3d_ref / "new_joints" / "012314.npy")
    for name, motion in bandai_motions.items():
        j = bandai_joints(motion)
        assert j.shape == (int(np.floor((motion.n_frames - 1) * 20 / 30 + 1e-6)) + 1, 22, 3), name
        src = motion.positions / 100
        assert np.allclose(j[0, 0], src[0, motion.index("Hips")])  # 30 -> 20 fps keeps frame 0
        assert np.allclose(j[0, 6], (src[0, motion.index("Spine")] + src[0, motion.index("Chest")]) / 2)
        for k in (4, 5, 7, 8, 18, 19, 20, 21):  # thighs, shins, upper arms, forearms
            assert abs(_bone(j, k) / _bone(ref, k) - 1) < 0.2, (name, H3D_JOINT_NAMES[k])
        assert (j[:, 15, 1] > j[:, 0, 1] + 0.3).all()  # Y up: head well above the pelvis
        assert (j[:, 1, 0] > j[:, 2, 0]).all()  # left hip at +X: the subjects face +Z
        assert j[:, [10, 11], 1].min() < 0.1  # toes reach the floor
    walk = bandai_joints(bandai_motions[WANTED[1]])
    travel = walk[-1, 0] - walk[0, 0]
    assert travel[2] > 3.0 and abs(travel[0]) < 0.5  # walks along +Z
    side = bandai_joints(bandai_motions[WANTED[0]])
    assert side[-1, 0, 0] - side[0, 0, 0] > 2.0  # walk-left goes to +X, the subject's left


# ----------------------------------------------------------------------------------------- rig detection
def test_joint_names_split_into_side_and_word():
    from trustmotion.motion.joint_map import split_joint_name

    cases = {
        "mixamorig:LeftUpLeg": ("left", "upleg"), "mixamorig1:RightHand": ("right", "hand"),
        "thigh_l": ("left", "thigh"), "UpperArm_R": ("right", "upperarm"), "L_Hip": ("left", "hip"),
        "left_foot": ("left", "foot"), "hand.L": ("left", "hand"), "HandLeft": ("left", "hand"),
        "LHipJoint": ("left", "hipjoint"), "RThumb": ("right", "thumb"), "LowerBack": (None, "lowerback"),
        "LeftToe_End": ("left", "toeend"), "neck_01": (None, "neck01"), "Bip01 L Thigh": ("left", "thigh"),
        "Hips": (None, "hips"), "upperarm_twist_01_l": ("left", "upperarmtwist01"),
    }  # fmt: skip
    assert {n: split_joint_name(n) for n in cases} == cases


def _toy_rig(edges: list[tuple[str, str | None]]):
    """A skeleton of unit-length bones from (joint, parent) pairs in order."""
    from types import SimpleNamespace

    names = [n for n, _ in edges]
    parents = [-1 if p is None else names.index(p) for _, p in edges]
    return SimpleNamespace(joint_names=names, parents=parents, translations=np.ones((2, len(names), 3)),
                           end_sites={})  # fmt: skip


def _cmu_like(spine: tuple[str, ...] = ("Spine", "Spine1")) -> list[tuple[str, str | None]]:
    edges: list[tuple[str, str | None]] = [("Hips", None)]
    for s in ("Left", "Right"):
        edges += [(f"{s}UpLeg", "Hips"), (f"{s}Leg", f"{s}UpLeg"), (f"{s}Foot", f"{s}Leg"), (f"{s}ToeBase", f"{s}Foot")]
    prev = "Hips"
    for name in spine:
        edges.append((name, prev))
        prev = name
    edges += [("Neck", prev), ("Head", "Neck")]
    for s in ("Left", "Right"):
        edges += [(f"{s}Shoulder", prev), (f"{s}Arm", f"{s}Shoulder"), (f"{s}ForeArm", f"{s}Arm"),
                  (f"{s}Hand", f"{s}ForeArm")]
    return edges


def test_detect_rig_spine_rules_and_refusals():
    from trustmotion.motion.joint_map import detect_rig

    spec = detect_rig(_toy_rig(_cmu_like())).spec
    assert spec[3] == "Spine" and spec[6] == Midpoint("Spine", "Spine1") and spec[9] == "Spine1"
    assert spec[13] == "LeftShoulder"  # a collar with a length of its own is used as it is
    spec = detect_rig(_toy_rig(_cmu_like(("S1", "S2", "S3", "S4", "S5")))).spec
    assert (spec[3], spec[6], spec[9]) == ("S1", "S3", "S5")
    spec = detect_rig(_toy_rig(_cmu_like(("Chest",)))).spec
    assert (spec[3], spec[6], spec[9]) == (AlongBone("Hips", "Chest", 0.47), "Chest", AlongBone("Chest", "Neck", 0.2))
    edges = _cmu_like()
    edges[edges.index(("LeftLeg", "LeftUpLeg"))] = ("LeftLeg", "Hips")
    with pytest.raises(TrustmotionError, match=r"the left knee \(LeftLeg\) is not below the left thigh"):
        detect_rig(_toy_rig(edges))
    with pytest.raises(TrustmotionError, match=r"2 joints could be the left wrist \(LeftHand, Hand_L\)"):
        detect_rig(_toy_rig(_cmu_like() + [("Hand_L", "LeftForeArm")]))
    # an upper arm or thigh named with a word no rig list knows: "shoulder" and "hip" would take the joint above
    # it (the collar, the hip joint), so the rig is refused rather than mapped with the collar as the upper arm
    odd_arm = [(n.replace("LeftArm", "LeftUpArm"), p and p.replace("LeftArm", "LeftUpArm")) for n, p in _cmu_like()]
    with pytest.raises(TrustmotionError, match=r"LeftUpArm lies between the left upper arm by name \(LeftShoulder\) "
                       r"and the left elbow \(LeftForeArm\).*give a joint map"):
        detect_rig(_toy_rig(odd_arm))
    odd_leg = [("LeftHip", "Hips") if n == "LeftUpLeg" else (n, p) for n, p in _cmu_like()]
    odd_leg.insert(odd_leg.index(("LeftLeg", "LeftUpLeg")), ("LeftUpperThigh", "LeftHip"))
    odd_leg[odd_leg.index(("LeftLeg", "LeftUpLeg"))] = ("LeftLeg", "LeftUpperThigh")
    with pytest.raises(TrustmotionError, match=r"LeftUpperThigh lies between the left thigh by name \(LeftHip\)"):
        detect_rig(_toy_rig(odd_leg))
    # a joint at the upper arm's own place between it and the elbow (a roll bone) is no reason to refuse
    roll = _cmu_like() + [("LeftArmRoll", "LeftArm")]
    roll[roll.index(("LeftForeArm", "LeftArm"))] = ("LeftForeArm", "LeftArmRoll")
    rig = _toy_rig(roll)
    rig.translations[:, rig.joint_names.index("LeftArmRoll")] = 0.0
    assert detect_rig(rig).spec[16] == "LeftArm"
    no_neck = [(n, "Spine1" if n == "Head" else p) for n, p in _cmu_like() if n != "Neck"]
    with pytest.raises(TrustmotionError, match="no joint named Neck between Hips and Head"):
        detect_rig(_toy_rig(no_neck))
    with pytest.raises(TrustmotionError, match="no joint named as the head"):
        detect_rig(_toy_rig([(n if n != "Head" else "Skull", p) for n, p in _cmu_like()]))
