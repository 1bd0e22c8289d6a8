"""Motion on a user's own rig: round trips on real CMU and Bandai-derived Mixamo and odd rigs (import a clip,
write it back onto the same rig, compare), generated-proportion motion on another rig, bvhio reading every file
written, and the export and generate commands."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tests.test_data_bvh_import import ODD_MAP, bandai_file, mixamo_rig, odd_rig, write, xia_dir  # noqa: F401
from trustmotion.data.bvh_folder import ImportOptions, import_bvh_clip
from trustmotion.errors import TrustmotionError
from trustmotion.motion.bvh import read_bvh, resample_motion
from trustmotion.motion.joint_map import H3D_JOINT_NAMES
from trustmotion.motion.retarget import read_rig, retarget, write_on_rig


def _bvhio(path: Path, frames: list[int]) -> tuple[list[str], np.ndarray]:
    import bvhio

    root = bvhio.readAsHierarchy(str(path))
    joints = [j for j, _, _ in root.layout()]
    out = []
    for f in frames:
        root.loadPose(f)
        out.append([[*j.PositionWorld] for j in joints])
    return [j.Name for j in joints], np.array(out)


def _round_trip(path: Path, tmp_path: Path, joint_map: Path | None = None) -> dict:
    """Import a clip, write it onto the rig it came from, and measure against the original (cm)."""
    clip = import_bvh_clip(path, ImportOptions(joint_map=joint_map))
    rig = read_rig(path, joint_map)
    out = tmp_path / f"{path.stem}_back.bvh"
    result = write_on_rig(clip.joints, out, rig)
    original = resample_motion(read_bvh(path), 20.0)  # the rig's own joints at the import's 20 fps
    written = read_bvh(out)
    mapped = [k for k, n in enumerate(original.joint_names) if n in rig.map.spec]
    frames = list(range(0, written.n_frames, 7))
    names, seen = _bvhio(out, frames)
    cm = rig.metres_per_unit * 100
    back = import_bvh_clip(out, ImportOptions(joint_map=joint_map))
    return {
        "rig": rig, "result": result, "written": written, "original": original, "bvhio_names": names,
        "rig_cm": np.linalg.norm(written.positions[:, mapped] - original.positions[:, mapped], axis=-1) * cm,
        "bvhio_cm": np.linalg.norm(seen[:, mapped] - original.positions[frames][:, mapped], axis=-1) * cm,
        "reimport_cm": np.linalg.norm(back.joints - clip.joints, axis=-1) * 100,
    }


def _same_skeleton(a, b) -> None:
    assert a.joint_names == b.joint_names and a.parents == b.parents and a.channels == b.channels
    assert np.allclose(a.offsets, b.offsets, atol=1e-6) and a.end_sites.keys() == b.end_sites.keys()


@pytest.mark.parametrize("name", ["neutral_01_000", "strutting_01_000"])
def test_cmu_round_trip_is_within_a_centimetre(xia_dir, tmp_path, name):  # noqa: F811
    r = _round_trip(xia_dir / f"{name}.bvh", tmp_path)
    assert (r["rig"].units, r["rig"].up, r["rig"].map.convention) == ("cmu", "y", "CMU/Motionbuilder")
    _same_skeleton(r["written"], read_bvh(xia_dir / f"{name}.bvh"))
    assert abs(r["result"].scale - 1) < 1e-6 and r["result"].max_error_cm < 0.01
    assert r["rig_cm"].max() < 0.01 and r["bvhio_cm"].max() < 0.01 and r["reimport_cm"].max() < 0.01
    assert r["bvhio_names"] == r["written"].joint_names  # bvhio opens it, with the rig's joint names


def test_mixamo_and_odd_round_trips_are_within_a_centimetre(bandai_file, xia_dir, tmp_path):  # noqa: F811
    mixamo = write(mixamo_rig(read_bvh(bandai_file)), tmp_path / "mixamo.bvh")
    r = _round_trip(mixamo, tmp_path)
    assert (r["rig"].units, r["rig"].map.convention) == ("cm", "Mixamo")
    _same_skeleton(r["written"], read_bvh(mixamo))
    assert r["rig_cm"].max() < 0.01 and r["bvhio_cm"].max() < 0.01 and r["reimport_cm"].max() < 0.01
    assert r["bvhio_names"] == r["written"].joint_names
    odd = write(odd_rig(read_bvh(xia_dir / "neutral_01_000.bvh")), tmp_path / "odd.bvh")
    (tmp_path / "odd.yaml").write_text(ODD_MAP)
    r = _round_trip(odd, tmp_path, tmp_path / "odd.yaml")
    assert (r["rig"].units, r["rig"].up) == ("cm", "z")
    _same_skeleton(r["written"], read_bvh(odd))
    assert r["rig_cm"].max() < 0.01 and r["bvhio_cm"].max() < 0.01 and r["reimport_cm"].max() < 0.01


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


def test_export_command(xia_dir, h3d_ref, tmp_path, capsys):  # noqa: F811
    from trustmotion.cli import main

    motion = tmp_path / "joints.npy"
    np.save(motion, np.load(h3d_ref / "new_joints" / "012314.npy"))
    rig = xia_dir / "neutral_01_000.bvh"
    assert main(["export", str(motion), "--rig", str(rig), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    out = tmp_path / "joints_00_neutral_01_000.bvh"
    assert report["path"] == str(out) and report["convention"] == "CMU/Motionbuilder"
    assert set(report["errors_cm"]) == set(H3D_JOINT_NAMES) and report["units"] == "cmu"
    written = read_bvh(out)
    assert written.joint_names == read_bvh(rig).joint_names and written.n_frames == 170
    assert main(["export", str(motion), "--rig", str(rig)]) == 2
    assert "exists; not replaced" in capsys.readouterr().err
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
