"""Stick-figure rendering of a real HumanML3D motion: decodable videos, sane frames, upright figure."""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from trustmotion.errors import TrustmotionError
from trustmotion.motion.render import contact_sheet, render, render_many

RIGHT = [(214, 39, 40), (255, 127, 14)]  # right leg, right arm
LEFT = [(31, 119, 180), (23, 190, 207)]  # left leg, left arm
LEGS = [(214, 39, 40), (31, 119, 180)]
ARMS = [(255, 127, 14), (23, 190, 207)]


@pytest.fixture(scope="module")
def ref(h3d_ref: Path) -> np.ndarray:
    return np.load(h3d_ref / "new_joints" / "012314.npy")


def _mask(img: np.ndarray, colours, tol: int = 40) -> np.ndarray:
    rgb = img[..., :3].astype(int)
    return np.any([np.abs(rgb - np.array(c)).max(-1) < tol for c in colours], axis=0)


def _read_mp4(path: Path) -> tuple[dict, np.ndarray]:
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    frames = np.stack([np.frombuffer(b, np.uint8).reshape(h, w, 3) for b in reader])
    return meta, frames


def _check_frames(frames: np.ndarray) -> None:
    first, last = frames[0].astype(int), frames[-1].astype(int)
    assert np.abs(first - last).mean() > 1.0, "the animation does not move"
    for f in (frames[0], frames[len(frames) // 2], frames[-1]):
        body = f[:, : int(f.shape[1] * 0.75)]  # leave out the colour key at the top right
        limbs = _mask(body, RIGHT + LEFT).mean()
        assert limbs > 0.0015, f"figure looks blank ({limbs:.4f} of pixels are limb-coloured)"
        assert (f[..., :3] > 245).all(-1).mean() > 0.3, "expected mostly white background"


def test_mp4_decodes_with_frame_count_and_size(ref, tmp_path):
    out = render(ref[:40], tmp_path / "a.mp4", title="a person walks forward " * 6, size=160)
    assert out == tmp_path / "a.mp4" and out.stat().st_size > 1000
    meta, frames = _read_mp4(out)
    assert meta["fps"] == pytest.approx(20.0)
    assert frames.shape == (40, 160, 160, 3)
    _check_frames(frames)
    assert not list(tmp_path.glob(".*partial*")), "temporary file left behind"


def test_gif_decodes_with_frame_count_and_size(ref, tmp_path):
    out = render(ref[:24], tmp_path / "a.gif", fps=10, size=128, camera="fixed")
    frames = iio.imread(out, index=None)
    assert frames.shape[:3] == (24, 128, 128)
    _check_frames(frames)
    assert Image.open(out).info["duration"] == 100  # ms per frame at 10 fps


def test_size_is_rounded_to_macroblocks(ref, tmp_path):
    _, frames = _read_mp4(render(ref[:5], tmp_path / "b.mp4", size=100))
    assert frames.shape[1:3] == (112, 112)


def _standing_pose_arms_forward() -> np.ndarray:
    """One frame, facing +Z, left side at +X, both arms reaching forward (+Z) at shoulder height."""
    j = np.zeros((22, 3))
    j[0] = (0, 0.95, 0)
    j[[3, 6, 9, 12, 15]] = [(0, y, 0) for y in (1.05, 1.2, 1.3, 1.45, 1.6)]
    for side, s in (("left", 1.0), ("right", -1.0)):
        hip, knee, ankle, foot, collar, shoulder, elbow, wrist = (
            (1, 4, 7, 10, 13, 16, 18, 20) if side == "left" else (2, 5, 8, 11, 14, 17, 19, 21))
        j[hip], j[knee], j[ankle], j[foot] = (s * 0.1, 0.9, 0), (s * 0.1, 0.5, 0), (s * 0.1, 0.08, 0), (
            s * 0.1, 0.02, 0.12)
        j[collar], j[shoulder] = (s * 0.08, 1.38, 0), (s * 0.18, 1.38, 0)
        j[elbow], j[wrist] = (s * 0.18, 1.38, 0.3), (s * 0.18, 1.38, 0.55)
    return j[None]


def _centroid(mask: np.ndarray) -> tuple[float, float]:
    rows, cols = np.nonzero(mask)
    assert len(rows) > 30, "colour not found in the image"
    return float(rows.mean()), float(cols.mean())


def _sheet(joints, path, **view) -> np.ndarray:
    out = contact_sheet(joints, path, n_frames=1, cols=1, panel_size=320, camera="fixed", **view)
    return np.asarray(Image.open(out))[:, : int(320 * 0.75)]  # leave out the colour key at the right


def test_real_figure_is_upright_with_floor_under_feet(ref, tmp_path):
    img = _sheet(ref[:1], tmp_path / "front.png", azim=-90, elev=5)
    legs_row, _ = _centroid(_mask(img, LEGS))
    arms_row, _ = _centroid(_mask(img, ARMS))
    assert legs_row > arms_row + 30  # image rows grow downward
    floor_row, _ = _centroid(np.abs(img[..., :3].astype(int) - 220).max(-1) < 12)  # the light-grey plane
    assert floor_row > legs_row


def test_figure_is_not_mirrored(tmp_path):
    pose = _standing_pose_arms_forward()
    # from the front (camera on +Z): the person's right limbs are on the viewer's left
    front = _sheet(pose, tmp_path / "front.png", azim=-90, elev=5)
    assert _centroid(_mask(front, RIGHT))[1] < _centroid(_mask(front, LEFT))[1] - 20
    # from the person's left (+X): they face the viewer's left, so the forward arms point left of the legs
    side = _sheet(pose, tmp_path / "side.png", azim=0, elev=5)
    assert _centroid(_mask(side, ARMS))[1] < _centroid(_mask(side, LEGS))[1] - 20


def test_contact_sheet_size_and_content(ref, tmp_path):
    out = contact_sheet(ref, tmp_path / "sheet.png", n_frames=6, cols=3, panel_size=96)
    img = np.asarray(Image.open(out))
    assert img.shape[:2] == (2 * 96, 3 * 96)
    assert _mask(img, RIGHT + LEFT).mean() > 0.003
    panels = [img[r * 96:(r + 1) * 96, c * 96:(c + 1) * 96] for r in range(2) for c in range(3)]
    assert np.abs(panels[0].astype(int) - panels[-1].astype(int)).mean() > 1.0
    titled = contact_sheet(ref, tmp_path / "titled.png", n_frames=6, cols=3, panel_size=96, title="a walk")
    timg = np.asarray(Image.open(titled))
    assert timg.shape[1] == 3 * 96 and timg.shape[0] > 2 * 96


def test_render_many_side_by_side(ref, tmp_path):
    out = render_many([ref[:12], ref[50:58]], tmp_path / "m.mp4", ["first", "second"], size=96)
    _, frames = _read_mp4(out)
    assert frames.shape == (12, 96, 192, 3)
    # the shorter motion holds its last frame: its panel stops changing after frame 8
    right = frames[:, 16:, 96:].astype(int)
    assert np.abs(right[8] - right[11]).max() < 40 < np.abs(right[0] - right[7]).max()


def test_bad_inputs_are_clear_errors(ref, tmp_path):
    with pytest.raises(TrustmotionError, match="unsupported file type"):
        render(ref[:3], tmp_path / "a.avi")
    with pytest.raises(TrustmotionError, match=r"\(T, 22, 3\)"):
        render(ref[:3, :21], tmp_path / "a.mp4")
    with pytest.raises(TrustmotionError, match=r"\(T, 22, 3\)"):
        render(ref[0], tmp_path / "a.mp4")
    bad = ref[:3].copy()
    bad[1, 4, 2] = np.nan
    with pytest.raises(TrustmotionError, match="NaN"):
        render(bad, tmp_path / "a.gif")
    with pytest.raises(TrustmotionError, match="camera"):
        render(ref[:3], tmp_path / "a.gif", camera="orbit")
    with pytest.raises(TrustmotionError, match="unsupported file type"):
        contact_sheet(ref, tmp_path / "a.jpg")
    assert not list(tmp_path.iterdir())


def test_refuses_to_overwrite(ref, tmp_path):
    path = tmp_path / "a.gif"
    path.write_bytes(b"keep")
    with pytest.raises(TrustmotionError, match="exists"):
        render(ref[:3], path, size=64)
    assert path.read_bytes() == b"keep"
    render(ref[:3], path, size=64, overwrite=True)
    assert iio.imread(path, index=None).shape[0] == 3


def test_humanml3d_features_render_like_their_joints(ref, h3d_ref, tmp_path):
    vecs = np.load(h3d_ref / "new_joint_vecs" / "012314.npy")
    assert vecs.shape == (len(ref), 263)
    a = contact_sheet(vecs, tmp_path / "feats.png", n_frames=4, cols=4, panel_size=96)
    b = contact_sheet(ref, tmp_path / "joints.png", n_frames=4, cols=4, panel_size=96)
    ia, ib = (np.asarray(Image.open(p)).astype(int) for p in (a, b))
    assert ia.shape == ib.shape and np.abs(ia - ib).mean() < 0.5
