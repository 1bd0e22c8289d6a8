"""Motion on a user's own rig: round trips (import a clip, write it back onto the same rig, compare) on the real
CMU and Bandai rigs and on rigs written from them (Mixamo-, SMPL- and Unreal-named, the odd rig with a joint map,
toes as End Sites, bone lengths in position channels only, hinge knees and elbows), generated-proportion motion
on another rig, a rig that cannot bend a joint, bvhio reading every file written, and the export and generate
commands."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tests.test_data_bvh_import import (  # noqa: F401
    ODD_MAP,
    bandai_file,
    leaf_to_end_site,
    mixamo_rig,
    odd_rig,
    smpl_rig,
    swap_sides,
    unreal_rig,
    write,
    xia_dir,
)
from tests.test_motion_bvh import bvhio_pose
from trustmotion.cli.export import rig_summary
from trustmotion.data.bvh_folder import ImportOptions, import_bvh_clip
from trustmotion.errors import TrustmotionError
from trustmotion.motion.bvh import (
    Motion,
    forward_kinematics,
    global_rotations,
    local_rotations,
    read_bvh,
    resample_motion,
)
from trustmotion.motion.joint_map import H3D_JOINT_NAMES
from trustmotion.motion.retarget import _mapped, read_rig, retarget, write_on_rig


def _round_trip(path: Path, tmp_path: Path, joint_map: Path | None = None) -> dict:
    """Import a clip, write it onto the rig it came from, and measure against the original (cm)."""
    clip = import_bvh_clip(path, ImportOptions(joint_map=joint_map))
    rig = read_rig(path, joint_map)
    out = tmp_path / f"{path.stem}_back.bvh"
    result = write_on_rig(clip.joints, out, rig)
    original = resample_motion(read_bvh(path), 20.0)  # the rig's own joints at the import's 20 fps
    written = read_bvh(out)
    named = [k for k, n in enumerate(original.joint_names) if n in rig.map.spec]
    frames = list(range(0, written.n_frames, 7))
    names, seen = bvhio_pose(out, frames)
    cm = rig.metres_per_unit * 100
    back = import_bvh_clip(out, ImportOptions(joint_map=joint_map))
    return {
        "rig": rig, "result": result, "written": written, "original": original, "bvhio_names": names,
        # all 22 points, the rule-built ones (midpoints, End Sites) too, on the rig in its own units
        "rig_cm": np.linalg.norm(_mapped(written, rig.map, written.positions, global_rotations(written))
                                 - _mapped(original, rig.map, original.positions, global_rotations(original)),
                                 axis=-1) * cm,  # fmt: skip
        "bvhio_cm": np.linalg.norm(seen[:, named] - original.positions[frames][:, named], axis=-1) * cm,
        "reimport_cm": np.linalg.norm(back.joints - clip.joints, axis=-1) * 100,
    }


def _same_skeleton(a, b) -> None:
    assert a.joint_names == b.joint_names and a.parents == b.parents and a.channels == b.channels
    assert np.allclose(a.offsets, b.offsets, atol=1e-6) and a.end_sites.keys() == b.end_sites.keys()


def _hinged(m: Motion, name: str, axes: str) -> Motion:
    """The rig with ``name`` turning about ``axes`` only (those of its rotation channels kept, the other angles
    dropped), and the clip's positions moved accordingly."""
    k = m.index(name)
    rotations = m.rotations.copy()
    rotations[:, k] = 0.0
    rotations[:, k, : len(axes)] = m.rotations[:, k, [m.rotation_orders[k].index(a) for a in axes]]
    channels = [list(c) for c in m.channels]
    channels[k] = [c for c in channels[k] if c.endswith("position")] + [f"{a}rotation" for a in axes]
    orders = [axes if j == k else o for j, o in enumerate(m.rotation_orders)]
    m = replace(m, rotations=rotations, channels=channels, rotation_orders=orders)
    return replace(m, positions=forward_kinematics(m.parents, m.translations, local_rotations(m))[0])


def _zero_offsets(m: Motion) -> Motion:
    """Every joint below the root's child with OFFSET zero: the bone lengths are in its position channels only."""
    keep = [p < 0 or m.parents[p] < 0 for p in m.parents]
    assert all(len(c) == 6 for c in m.channels)
    return replace(m, offsets=np.where(np.array(keep)[:, None], m.offsets, 0.0))


def _rig(name: str, xia: Path, bandai_path: Path, tmp_path: Path) -> tuple[Path, Path | None]:
    """A rig file (and its joint map) of the round trips: real CMU and Bandai clips and rigs written from them."""
    if name.startswith("cmu"):
        return xia / f"{name.removeprefix('cmu ')}.bvh", None
    if name == "odd":  # German names, fingers, Z up, centimetres: needs a joint map
        (tmp_path / "odd.yaml").write_text(ODD_MAP)
        return write(odd_rig(read_bvh(xia / "neutral_01_000.bvh")), tmp_path / "odd.bvh"), tmp_path / "odd.yaml"
    bandai = read_bvh(bandai_path)
    made = {
        "bandai": lambda: bandai,
        "mixamo": lambda: mixamo_rig(bandai),
        "smpl": lambda: smpl_rig(bandai),
        "unreal": lambda: unreal_rig(bandai),
        "no toes": lambda: leaf_to_end_site(leaf_to_end_site(bandai, "Toes_L"), "Toes_R"),  # End Sites as toes
        "position channels": lambda: _zero_offsets(bandai),
        # knees with one rotation channel, elbows with two
        "hinges": lambda: _hinged(_hinged(_hinged(_hinged(bandai, "LowerLeg_L", "Y"), "LowerLeg_R", "Y"),
                                          "LowerArm_L", "XY"), "LowerArm_R", "XY"),  # fmt: skip
    }[name]()
    return write(made, tmp_path / f"{name.replace(' ', '_')}.bvh"), None


ROUND_TRIP_RIGS = ["cmu neutral_01_000", "cmu strutting_01_000", "bandai", "mixamo", "smpl", "unreal", "odd",
                   "no toes", "position channels", "hinges"]  # fmt: skip


@pytest.mark.parametrize("name", ROUND_TRIP_RIGS)
def test_round_trip_onto_the_same_rig_is_within_a_centimetre(name, xia_dir, bandai_file, tmp_path):  # noqa: F811
    """Import a clip, write it back onto its own rig: the 22 points (named joints and rule-built ones: midpoints,
    End Sites) come back where they were, and so does everything the rig file said."""
    path, joint_map = _rig(name, xia_dir, bandai_file, tmp_path)
    r = _round_trip(path, tmp_path, joint_map)
    result = r["result"]
    assert abs(result.scale - 1) < 1e-6 and not result.limited
    assert result.max_error_cm < 1 and r["rig_cm"].max() < 1 and r["reimport_cm"].max() < 1  # the bar
    assert result.max_error_cm < 0.01 and r["rig_cm"].max() < 0.01 and r["reimport_cm"].max() < 0.01  # in fact
    assert r["bvhio_cm"].max() < 0.01 and r["bvhio_names"] == r["written"].joint_names  # bvhio reads it too
    rig_file = read_bvh(path)
    _same_skeleton(r["written"], rig_file)
    # bone lengths kept as the rig keeps them, in position channels too (not the moving ones: Bandai's Hips)
    bones = [k for k, p in enumerate(rig_file.parents)
             if p >= 0 and np.ptp(rig_file.translations[:, k], axis=0).max() < 1e-4]  # fmt: skip
    assert len(bones) >= rig_file.n_joints - 2
    assert np.allclose(r["written"].translations[:, bones], rig_file.translations[:1, bones], atol=1e-5)
    assert "as the motion's" in rig_summary(Path("x.bvh"), result)


def test_round_trip_rigs_are_what_they_say(xia_dir, bandai_file, tmp_path):  # noqa: F811
    rigs = {name: read_rig(*_rig(name, xia_dir, bandai_file, tmp_path)) for name in ROUND_TRIP_RIGS}
    assert [(rigs[n].units, rigs[n].up) for n in ("cmu neutral_01_000", "bandai", "odd")] == [
        ("cmu", "y"), ("cm", "y"), ("cm", "z")]
    assert {n: rigs[n].map.convention for n in ("cmu strutting_01_000", "mixamo", "smpl", "unreal")} == {
        "cmu strutting_01_000": "CMU/Motionbuilder", "mixamo": "Mixamo", "smpl": "SMPL", "unreal": "Unreal"}
    assert rigs["no toes"].map.report()["synthesised"]["left_foot"] == "End Site below Foot_L"
    zero = rigs["position channels"].skeleton
    assert np.abs(zero.offsets[zero.index("LowerLeg_L")]).max() == 0  # the lengths are in the channels only
    hinges = rigs["hinges"].skeleton
    assert [hinges.rotation_orders[hinges.index(n)] for n in ("LowerLeg_L", "LowerArm_R")] == ["Y", "XY"]


def test_a_joint_that_cannot_turn_is_reported(bandai_file, tmp_path):  # noqa: F811
    """A rig whose elbow has no rotation channel cannot bend it: the arm's error is reported as the rig's, not as
    a difference of proportion."""
    path = write(_hinged(read_bvh(bandai_file), "LowerArm_L", ""), tmp_path / "stiff.bvh")
    result = retarget(import_bvh_clip(bandai_file).joints, read_rig(path))
    assert set(result.limited) == {"LowerArm_L"} and result.limited["LowerArm_L"] > 10
    assert result.errors_cm["left_wrist"]["max"] > 5 and result.errors_cm["right_wrist"]["max"] < 0.01
    line = rig_summary(Path("stiff_walk.bvh"), result)
    assert "too few rotation channels to follow the motion at LowerArm_L (up to" in line
    assert "proportion" not in line and result.report()["limited_joints_deg"] == result.limited


def test_a_motion_of_other_proportions_keeps_its_pose(xia_dir, h3d_ref, tmp_path):  # noqa: F811
    joints = np.load(h3d_ref / "new_joints" / "012314.npy")  # real HumanML3D joints, another body
    rig = read_rig(xia_dir / "neutral_01_000.bvh")
    result = retarget(joints, rig)
    leg = np.linalg.norm(joints[:, 1] - joints[:, 4], axis=-1) + np.linalg.norm(joints[:, 4] - joints[:, 7], axis=-1)
    assert abs(result.scale - rig.leg / np.median(leg)) < 1e-9
    # every bone of a chain points as the motion's; only the shapes of the fans (hips, chest, collars) differ
    chains = ["left_knee", "right_knee", "left_ankle", "right_ankle", "left_foot", "right_foot", "neck", "head",
              "left_elbow", "right_elbow", "left_wrist", "right_wrist"]
    assert max(result.bone_errors_deg[h]["max"] for h in chains) < 0.1
    assert result.errors_cm["pelvis"]["max"] < 1e-6  # the root follows the pelvis
    assert set(result.errors_cm) == set(H3D_JOINT_NAMES)
    back = import_bvh_clip(write(result.motion, tmp_path / "on_cmu.bvh"))
    feet = back.joints[:, [10, 11], 1].min() - joints[:, [10, 11], 1].min() * result.scale
    assert abs(feet) < 0.05  # toes reach the floor within 5 cm
    with pytest.raises(TrustmotionError, match="expected finite"):
        retarget(joints[:, :21], rig)


def test_rigs_that_cannot_take_a_motion_say_why(xia_dir, tmp_path):  # noqa: F811
    odd = write(odd_rig(read_bvh(xia_dir / "neutral_01_000.bvh")), tmp_path / "odd.bvh")
    with pytest.raises(TrustmotionError, match="odd.bvh: cannot map automatically"):
        read_rig(odd)
    xia = read_bvh(xia_dir / "neutral_01_000.bvh")
    fixed = replace(xia, channels=[["Zrotation", "Yrotation", "Xrotation"]] + xia.channels[1:])
    with pytest.raises(TrustmotionError, match="root has no X, Y and Z position channels"):
        read_rig(write(fixed, tmp_path / "fixed_root.bvh"))
    with pytest.raises(TrustmotionError, match="units must be auto or one of"):
        read_rig(xia_dir / "neutral_01_000.bvh", units="parsec")
    # read as an import reads a clip: a rig with its sides swapped is refused as the import refuses it
    swapped = write(swap_sides(read_bvh(xia_dir / "neutral_01_000.bvh")), tmp_path / "swapped.bvh")
    with pytest.raises(TrustmotionError, match="swapped.bvh: the toes point backwards .* left and right look swapped"):
        read_rig(swapped)


def test_export_command(xia_dir, h3d_ref, tmp_path, capsys):  # noqa: F811
    from trustmotion.cli import main

    motion = tmp_path / "joints.npy"
    np.save(motion, np.load(h3d_ref / "new_joints" / "012314.npy"))
    rig = xia_dir / "neutral_01_000.bvh"
    assert main(["export", str(motion), "--rig", str(rig), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    out = tmp_path / "joints_neutral_01_000.bvh"  # one motion: no sample number, as generate's motion.bvh
    assert report["path"] == str(out) and report["convention"] == "CMU/Motionbuilder"
    assert set(report["errors_cm"]) == set(H3D_JOINT_NAMES) and report["units"] == "cmu"
    written = read_bvh(out)
    assert written.joint_names == read_bvh(rig).joint_names and written.n_frames == 170
    assert main(["export", str(motion), "--rig", str(rig)]) == 2
    assert "exists; not replaced" in capsys.readouterr().err
    # a file of several motions: the sample's number in the name, as generate's motion_01.bvh
    from trustmotion.motion.results import save_results

    joints = np.load(h3d_ref / "new_joints" / "012314.npy")
    results = save_results(tmp_path / "results.npy", [joints[:40], joints[40:100]], ["a", "b"])
    assert main(["export", str(results), "--sample", "1", "--rig", str(rig)]) == 0
    assert "results_01_neutral_01_000.bvh: on the rig" in capsys.readouterr().out
    assert read_bvh(tmp_path / "results_01_neutral_01_000.bvh").n_frames == 60
    assert main(["export", str(motion), "--rig", str(tmp_path / "none.bvh"), "--out", str(tmp_path / "x.bvh")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such file" in err and not (tmp_path / "x.bvh").exists()
    (tmp_path / "latin1.yaml").write_bytes("pelvis: H\u00fcfte\n".encode("latin-1"))
    assert main(["export", str(motion), "--rig", str(rig), "--rig-joint-map", str(tmp_path / "latin1.yaml"),
                 "--out", str(tmp_path / "x.bvh")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "latin1.yaml: the joint map is not UTF-8" in err


def test_generate_writes_each_motion_onto_the_rig(xia_dir, tmp_path, capsys):  # noqa: F811
    from trustmotion.cli import main

    rig = xia_dir / "neutral_01_000.bvh"
    out = tmp_path / "gen"
    argv = ["generate", "a person walks forward", "--seconds", "2", "--num-samples", "2", "--video", "none",
            "--out", str(out), "--rig", str(rig), "--json"]
    assert main(argv) == 0
    paths = json.loads(capsys.readouterr().out)["paths"]
    assert paths["rig_bvh"] == [str(out / "motion_00_neutral_01_000.bvh"), str(out / "motion_01_neutral_01_000.bvh")]
    for path, errors in zip(paths["rig_bvh"], paths["rig_errors"], strict=True):
        written = read_bvh(path)
        assert written.joint_names == read_bvh(rig).joint_names and written.n_frames == 40
        assert errors["errors_cm"]["pelvis"]["max"] < 1e-6 and errors["bone_errors_deg"]["left_elbow"]["max"] < 0.1
    assert main(argv) == 2  # the same folder again: refused before generating
    assert "exists" in capsys.readouterr().err
    assert main(["generate", "a person walks", "--rig-up", "z", "--out", str(tmp_path / "g2")]) == 2
    assert "need --rig" in capsys.readouterr().err and not (tmp_path / "g2").exists()
