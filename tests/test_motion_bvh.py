"""BVH reading (real Bandai files, rotation orders, translation channels, malformed input) and writing."""

from __future__ import annotations

import tarfile
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from trustmotion.errors import TrustmotionError
from trustmotion.motion.bvh import (
    euler_to_matrix,
    matrix_to_euler,
    parse_bvh,
    read_bvh,
    resample_motion,
    write_bvh,
    write_motion_bvh,
)
from trustmotion.motion.joint_map import bandai_joints
from trustmotion.motion.skeleton import JOINT_NAMES

BANDAI_TAR = "bandai-namco/bandai-namco-motiondataset.tar.xz"


@pytest.fixture(scope="module")
def bandai_texts(data_root: Path) -> dict[str, str]:
    """The first two BVH members of the Bandai archive (they sit at its start, so this is quick)."""
    path = data_root / BANDAI_TAR
    if not path.is_file():
        pytest.skip(f"{path} is missing")
    out: dict[str, str] = {}
    with tarfile.open(path, "r|xz") as tf:
        for member in tf:
            if member.name.endswith(".bvh"):
                out[member.name] = tf.extractfile(member).read().decode("utf-8")
                if len(out) == 2:
                    break
    return out


def bvhio_pose(path: Path, frames: list[int]) -> tuple[list[str], np.ndarray]:
    """What bvhio reads from a BVH: its joint names and their world positions at ``frames``."""
    import bvhio

    root = bvhio.readAsHierarchy(str(path))
    joints = [j for j, _, _ in root.layout()]
    out = []
    for f in frames:
        root.loadPose(f)
        out.append([[*j.PositionWorld] for j in joints])
    return [j.Name for j in joints], np.array(out)


def _bvhio_positions(path: Path, frames: list[int]) -> np.ndarray:
    return bvhio_pose(path, frames)[1]


def test_reads_real_bandai_with_translation_channels(bandai_texts, tmp_path):
    name, text = next(iter(bandai_texts.items()))
    m = parse_bvh(text, source=name)
    assert m.n_joints == 22 and m.joint_names[:2] == ["joint_Root", "Hips"]
    assert all(len(c) == 6 for c in m.channels) and set(m.rotation_orders) == {"ZXY"}
    assert abs(m.fps - 30.0) < 1e-3 and m.positions.shape == (m.n_frames, 22, 3)
    # Every non-root translation channel holds the joint's offset, so bone lengths equal the offsets.
    for k, p in enumerate(m.parents):
        if p > 0:
            bone = np.linalg.norm(m.positions[:, k] - m.positions[:, p], axis=-1)
            assert np.allclose(bone, np.linalg.norm(m.translations[:, k], axis=-1), atol=1e-6)
    # The hips' translation channels are absolute (about 90 cm up), not added to OFFSET (which would give ~184).
    assert 70 < m.positions[:, 1, 1].mean() < 110
    # An independent reader agrees on global positions.
    path = tmp_path / "clip.bvh"
    path.write_text(text)
    frames = [0, m.n_frames // 2, m.n_frames - 1]
    assert np.abs(_bvhio_positions(path, frames) - m.positions[frames]).max() < 1e-3  # cm
    assert np.array_equal(read_bvh(path).positions, m.positions)
    with path.open("rb") as fh:
        assert np.array_equal(read_bvh(fh, name="x").positions, m.positions)


def test_any_skeleton_is_written_back_as_read(bandai_texts, tmp_path):
    from trustmotion.errors import OutputExistsError

    for name, text in bandai_texts.items():
        m = parse_bvh(text, source=name)
        path = write_motion_bvh(m, tmp_path / "again.bvh", overwrite=True)
        again = read_bvh(path)
        assert again.joint_names == m.joint_names and again.parents == m.parents
        assert again.channels == m.channels and again.end_sites.keys() == m.end_sites.keys()
        assert abs(again.fps - m.fps) < 1e-6 and np.abs(again.positions - m.positions).max() < 1e-4  # cm
        frames = [0, m.n_frames - 1]
        assert np.abs(_bvhio_positions(path, frames) - m.positions[frames]).max() < 1e-3
    with pytest.raises(OutputExistsError):
        write_motion_bvh(m, path)


def test_resample_motion_keeps_bones_and_shared_frames(bandai_texts):
    name, text = next(iter(bandai_texts.items()))
    m = parse_bvh(text, source=name)
    r = resample_motion(m, 20.0)
    span = (m.n_frames - 1) / m.fps
    assert r.fps == 20.0 and r.n_frames == int(np.floor(span * 20 + 1e-6)) + 1
    for k, p in enumerate(m.parents):
        if p >= 0:
            bone = np.linalg.norm(r.positions[:, k] - r.positions[:, p], axis=-1)
            assert np.allclose(bone, np.linalg.norm(r.translations[:, k], axis=-1), atol=1e-6)
    # 20 fps frame 2k falls on 30 fps frame 3k (to the file's 0.0333333 s frame time).
    n = min(len(r.positions[::2]), len(m.positions[::3]))
    assert np.abs(r.positions[::2][:n] - m.positions[::3][:n]).max() < 0.01  # cm
    # 20 fps frame 1 sits half-way between 30 fps frames 1 and 2: close to their mean pose.
    assert np.abs(r.positions[1] - (m.positions[1] + m.positions[2]) / 2).max() < 1.0  # cm


def _chain_bvh(order: str, angles: tuple[float, float, float], extra: str = "") -> str:
    chans = " ".join(f"{a}rotation" for a in order)
    return f"""HIERARCHY
ROOT a
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition {chans}
  JOINT b
  {{
    OFFSET 0 1 0
    CHANNELS 3 {chans}
    End Site
    {{
      OFFSET 0 0 1
    }}
  }}
}}
MOTION
Frames: 1
Frame Time: 0.05
1 2 3 {angles[0]} {angles[1]} {angles[2]} 0 0 0{extra}
"""


@pytest.mark.parametrize("order", ["ZXY", "XYZ", "YXZ", "ZYX"])
def test_rotation_order_is_honoured(order):
    angles = (30.0, -50.0, 70.0)
    m = parse_bvh(_chain_bvh(order, angles), "chain.bvh")
    expect = np.array([1, 2, 3]) + Rotation.from_euler(order, angles, degrees=True).apply([0, 1, 0])
    assert np.allclose(m.positions[0, 1], expect, atol=1e-9)
    assert m.rotation_orders == [order, order]


def test_orders_differ_and_euler_round_trip():
    a = parse_bvh(_chain_bvh("ZXY", (30, -50, 70)), "a").positions[0, 1]
    b = parse_bvh(_chain_bvh("XYZ", (30, -50, 70)), "b").positions[0, 1]
    assert np.linalg.norm(a - b) > 0.1
    rng = np.random.default_rng(0)
    ang = rng.uniform(-80, 80, size=(50, 3))
    for order in ("ZXY", "XZY", "YZX"):
        mats = euler_to_matrix(ang, order)
        assert np.allclose(euler_to_matrix(matrix_to_euler(mats, order), order), mats, atol=1e-9)


def test_translation_channels_replace_offset_on_child_joints():
    six = "CHANNELS 6 Xposition Yposition Zposition Zrotation"
    text = _chain_bvh("ZXY", (0, 0, 0)).replace("CHANNELS 3 Zrotation", six)
    text = text.replace("1 2 3 0 0 0 0 0 0", "1 2 3 0 0 0 0.5 0 0 0 0 0")
    m = parse_bvh(text, "t.bvh")
    assert np.allclose(m.positions[0, 1], [1.5, 2, 3])
    m_add = parse_bvh(text, "t.bvh", translation_mode="add")
    assert np.allclose(m_add.positions[0, 1], [1.5, 3, 3])


GOOD = _chain_bvh("ZXY", (1, 2, 3))
GOOD_LINES = GOOD.splitlines()
FRAME_LINE = len(GOOD_LINES)  # 1-based line of the only frame


def _with_line(n: int, new: str | None) -> str:
    lines = list(GOOD_LINES)
    if new is None:
        del lines[n - 1]
    else:
        lines[n - 1] = new
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "text, line, words",
    [
        (GOOD.replace("HIERARCHY", "HIERARCHX"), 1, "missing HIERARCHY"),
        (GOOD.split("MOTION")[0], None, "missing MOTION"),
        (_with_line(FRAME_LINE, "1 2 3 1 2 3 0 0"), FRAME_LINE, "8 values, expected 9"),
        (_with_line(FRAME_LINE, "1 2 3 1 2 3 0 0 0 5"), FRAME_LINE, "10 values, expected 9"),
        (_with_line(FRAME_LINE, "1 2 3 nan 2 3 0 0 0"), FRAME_LINE, "NaN"),
        (_with_line(FRAME_LINE, "1 2 3 x 2 3 0 0 0"), FRAME_LINE, "not a number"),
        (_with_line(FRAME_LINE - 2, "Frames: 0"), FRAME_LINE - 2, "zero frames"),
        (_with_line(FRAME_LINE - 2, "Frames: 2"), FRAME_LINE, "truncated"),
        (_with_line(FRAME_LINE - 1, "Frame Time: 0"), FRAME_LINE - 1, "bad Frame Time"),
        (_with_line(FRAME_LINE - 1, "Frame Time: fast"), FRAME_LINE - 1, "bad Frame Time"),
        (_with_line(5, "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation W"), 5, "unknown channel"),
        (_with_line(4, "  OFFSET 0 0"), 5, "bad number 'CHANNELS'"),
        ("\n".join(GOOD_LINES[:12] + GOOD_LINES[-4:]) + "\n", 12, "HIERARCHY ends early"),
    ],
)
def test_malformed_files_name_file_and_line(text, line, words):
    with pytest.raises(TrustmotionError) as info:
        parse_bvh(text, "bad.bvh")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("bad.bvh")
    assert words in msg
    if line is not None:
        assert f"line {line}:" in msg


def test_blank_lines_crlf_and_tabs_are_tolerated():
    text = GOOD.replace("Frames: 1", "Frames: 2").rstrip("\n") + "\n\n\t4 5 6 0 0 0 0 0 0  \n\n"
    m = parse_bvh(text.replace("\n", "\r\n"), "crlf.bvh")
    assert m.n_frames == 2 and np.allclose(m.positions[1, 1], [4, 6, 6])
    assert np.allclose(m.positions[0], parse_bvh(GOOD, "good.bvh").positions[0])


def test_read_missing_file_is_one_line(tmp_path):
    with pytest.raises(TrustmotionError, match="cannot read BVH"):
        read_bvh(tmp_path / "none.bvh")


def _round_trip(joints: np.ndarray, path: Path, **kw) -> np.ndarray:
    write_bvh(joints, path, **kw)
    m = read_bvh(path)
    assert m.joint_names[0] == "pelvis" and sorted(m.joint_names) == sorted(JOINT_NAMES)
    return m.positions[:, [m.joint_names.index(n) for n in JOINT_NAMES]]


def _check_bvhio(path: Path, n_frames: int) -> None:
    import bvhio

    container = bvhio.readAsBvh(str(path))
    assert container.FrameCount == n_frames and len(container.Root.layout()) == 22
    ours = read_bvh(path).positions
    frames = [0, n_frames - 1]
    assert np.abs(_bvhio_positions(path, frames) - ours[frames]).max() < 1e-4


def test_write_round_trip_humanml3d_sample(h3d_ref, tmp_path):
    joints = np.load(h3d_ref / "new_joints" / "012314.npy")
    back = _round_trip(joints, tmp_path / "h.bvh")
    assert back.shape == joints.shape
    assert np.linalg.norm(back - joints, axis=-1).max() < 0.01
    _check_bvhio(tmp_path / "h.bvh", joints.shape[0])
    text = (tmp_path / "h.bvh").read_text()
    assert "CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation" in text
    assert text.count("CHANNELS 3 Zrotation Yrotation Xrotation") == 21 and "Frame Time: 0.05\n" in text


def test_written_euler_curves_avoid_gimbal_flips(h3d_ref, tmp_path):
    from trustmotion.motion.bvh import euler_to_matrix

    joints = np.load(h3d_ref / "new_joints" / "012314.npy")
    m = read_bvh(write_bvh(joints, tmp_path / "g.bvh"))
    for k, order in enumerate(m.rotation_orders):
        rot = Rotation.from_matrix(euler_to_matrix(m.rotations[:, k], order))
        speed = np.degrees((rot[1:] * rot[:-1].inv()).magnitude())  # true angle turned per frame
        jump = np.abs(np.diff(m.rotations[:, k], axis=0)).max(axis=1)
        assert (jump <= 1.5 * speed + 2.0).all(), m.joint_names[k]  # no Euler flips beyond the real motion


def test_noisy_joints_do_not_pile_up_errors(h3d_ref, tmp_path):
    joints = np.load(h3d_ref / "new_joints" / "012314.npy")
    noisy = joints + np.random.default_rng(0).normal(0.0, 0.005, joints.shape)  # generated motions are not rigid
    back = _round_trip(noisy, tmp_path / "n.bvh")
    err = np.linalg.norm(back - noisy, axis=-1)
    assert err.mean() < 0.01 and np.median(err[:, [20, 21]]) < 0.012  # wrists, ends of the longest chains


def test_write_round_trip_real_bandai_clip(bandai_texts, tmp_path):
    for name, text in bandai_texts.items():
        joints = bandai_joints(parse_bvh(text, name))
        back = _round_trip(joints, tmp_path / "b.bvh", overwrite=True)
        assert np.linalg.norm(back - joints, axis=-1).max() < 0.01, name
    _check_bvhio(tmp_path / "b.bvh", joints.shape[0])


def test_write_features_and_units(h3d_ref, tmp_path):
    from trustmotion.motion.features import features_to_joints

    feats = np.load(h3d_ref / "new_joint_vecs" / "012314.npy")
    joints = np.asarray(features_to_joints(feats))
    back = _round_trip(feats, tmp_path / "f.bvh")
    assert np.linalg.norm(back - joints, axis=-1).max() < 0.01
    cm = _round_trip(joints, tmp_path / "cm.bvh", units="cm", rotation_order="YXZ")
    assert np.linalg.norm(cm / 100.0 - joints, axis=-1).max() < 0.01


def test_write_refuses_overwrite_and_bad_input(tmp_path):
    joints = np.zeros((3, 22, 3))
    joints[:, :, 1] = np.linspace(0, 1, 22)  # degenerate but finite
    path = tmp_path / "x.bvh"
    path.write_text("keep me")
    with pytest.raises(TrustmotionError, match="x.bvh exists; not replaced"):
        write_bvh(joints, path)
    assert path.read_text() == "keep me"
    with pytest.raises(TrustmotionError, match=r"\(T, 22, 3\)"):
        write_bvh(np.zeros((4, 21, 3)), tmp_path / "y.bvh")
    bad = joints.copy()
    bad[1, 3, 0] = np.nan
    with pytest.raises(TrustmotionError, match="NaN"):
        write_bvh(bad, tmp_path / "z.bvh")
    with pytest.raises(TrustmotionError, match="units"):
        write_bvh(joints, tmp_path / "w.bvh", units="inch")
