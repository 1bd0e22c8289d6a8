"""Stick-figure renderings of (T, 22, 3) joint motions: MP4/GIF animations and PNG contact sheets.

The figure is drawn once; each frame only moves the existing artists (limb lines, floor grid, root
trace) and redraws the canvas, which keeps a 196-frame clip to a few seconds on a CPU.
Data are metres, Y up, facing +Z. Matplotlib's 3D axes are Z-up, so the data are shown through the
proper rotation (x, y, z) = (X, -Z, Y): the person stands upright and is not mirrored.
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from trustmotion.errors import OutputExistsError, TrustmotionError
from trustmotion.motion.features import FEATURE_DIM, features_to_joints
from trustmotion.motion.skeleton import KINEMATIC_CHAINS, NUM_JOINTS

# One colour per KINEMATIC_CHAINS entry (right leg, left leg, spine, right arm, left arm).
# Right limbs warm, left limbs cool, spine dark: left and right are told apart at a glance.
_CHAIN_COLOURS = ("#d62728", "#1f77b4", "#303030", "#ff7f0e", "#17becf")
_CHAIN_LABELS = ("right leg", "left leg", "spine", "right arm", "left arm")
_FOOT_JOINTS = (7, 8, 10, 11)
_PANEL_INCHES = 4.8  # layout is fixed in inches; `size` only changes the pixel density
_GRID_STEP = 0.5  # metres between floor grid lines
_VIDEO_SUFFIXES = (".mp4", ".gif")


# ----------------------------------------------------------------------------------------- inputs
def as_joints(motion: object, name: str = "joints") -> np.ndarray:
    """A checked float64 (T, 22, 3) joint array; (T, 263) HumanML3D features are converted first."""
    if hasattr(motion, "detach"):  # a torch tensor, possibly on a GPU or requiring grad
        motion = motion.detach().cpu().numpy()
    try:
        arr = np.asarray(motion, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TrustmotionError(f"{name}: cannot be read as a numeric array ({exc})") from exc
    if arr.ndim == 2 and arr.shape[1] == FEATURE_DIM:
        if not np.isfinite(arr).all():
            raise TrustmotionError(f"{name}: contains NaN or infinite values")
        arr = np.asarray(features_to_joints(arr), dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (NUM_JOINTS, 3):
        raise TrustmotionError(
            f"{name}: expected joints of shape (T, 22, 3) or HumanML3D features (T, 263), got {arr.shape}"
        )
    if arr.shape[0] < 1:
        raise TrustmotionError(f"{name}: the motion has no frames")
    if not np.isfinite(arr).all():
        raise TrustmotionError(f"{name}: contains NaN or infinite values")
    return arr


def _output_path(path: str | os.PathLike, suffixes: Sequence[str], overwrite: bool) -> Path:
    out = Path(path)
    if out.suffix.lower() not in suffixes:
        allowed = ", ".join(suffixes)
        raise TrustmotionError(f"{out}: unsupported file type {out.suffix!r}; use one of {allowed}")
    if out.exists() and not overwrite:
        raise OutputExistsError(out)
    if out.is_dir():
        raise TrustmotionError(f"{out}: is a directory")
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def _pixels(size: int, name: str = "size") -> int:
    """Panel side in pixels, rounded up to a multiple of 16 so H.264 needs no rescaling."""
    if int(size) < 32:
        raise TrustmotionError(f"{name}: must be at least 32 pixels, got {size}")
    return int(math.ceil(int(size) / 16) * 16)


# ------------------------------------------------------------------------------------------ scene
class _Scene:
    """One stick figure on one 3D axes; `show(t)` moves its artists to frame t."""

    def __init__(self, ax, joints: np.ndarray, camera: str, elev: float, azim: float, show_frame: bool):
        # plot coordinates (x, y, z) = (X, -Z, Y - floor), floor at the lowest foot height
        floor = joints[:, _FOOT_JOINTS, 1].min()
        self.p = np.stack([joints[..., 0], -joints[..., 2], joints[..., 1] - floor], axis=-1)
        self.root = self.p[:, 0, :2]
        self.n_frames = len(self.p)
        rel = self.p[..., :2] - self.root[:, None, :]
        height = float(self.p[..., 2].max())
        body = max(float(np.abs(rel).max()), height / 2.0, 0.5) * 1.1
        lo, hi = self.root.min(0), self.root.max(0)
        if camera == "auto":
            camera = "follow" if float((hi - lo).max()) > 2.0 * body else "fixed"
        if camera not in ("fixed", "follow"):
            raise TrustmotionError(f"camera: expected 'auto', 'fixed' or 'follow', got {camera!r}")
        self.follow = camera == "follow"
        # fixed: one cube covering the whole trajectory; follow: a cube of body size centred on the root
        self.radius = body if self.follow else max(body, float((hi - lo).max()) / 2.0 + body * 0.6)
        self.fixed_centre = (lo + hi) / 2.0
        self.ax = ax
        z_top = height * 1.1
        ax.set_zlim(0.0, z_top)
        # mplot3d leaves wide margins around its box; zoom in so the body fills the panel
        ax.set_box_aspect((1.0, 1.0, z_top / (2.0 * self.radius)), zoom=1.2)
        ax.view_init(elev=elev, azim=azim)
        e, a = math.radians(elev), math.radians(azim)
        self.eye = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        ax.set_axis_off()
        ax.computed_zorder = False  # the camera is above the floor: floor, then trace, then body
        self._init_floor()
        self.trace_all = ax.plot([], [], [], color="#9a9a9a", lw=0.8, ls=":", zorder=2)[0]
        self.trace = ax.plot([], [], [], color="#6a3d9a", lw=1.5, zorder=3)[0]
        # at least 2 pixels wide, so small previews still show solid limb colours
        lw = max(2.5, 2.0 * 72.0 / ax.figure.dpi)
        self.limbs = [
            ax.plot([], [], [], color=c, lw=lw, solid_capstyle="round", zorder=5 + i)[0]
            for i, c in enumerate(_CHAIN_COLOURS)
        ]
        self.head = ax.plot([], [], [], "o", color=_CHAIN_COLOURS[2], ms=2 * lw, zorder=10)[0]
        self.label = ax.text2D(0.02, 0.02, "", transform=ax.transAxes, fontsize=8) if show_frame else None
        self._centre = None

    def _init_floor(self) -> None:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        self.plane = Poly3DCollection([np.zeros((4, 3))], facecolor="#dcdcdc", edgecolor="none",
                                      alpha=0.6, zorder=0)
        self.ax.add_collection3d(self.plane)
        # all grid lines are one artist, separated by NaN breaks: one draw call instead of a dozen
        self.grid = self.ax.plot([], [], [], color="#b0b0b0", lw=0.6, zorder=1)[0]

    def _place_floor(self, centre: np.ndarray) -> None:
        r = self.radius
        (x0, y0), (x1, y1) = centre - r, centre + r
        self.plane.set_verts([[(x0, y0, 0), (x1, y0, 0), (x1, y1, 0), (x0, y1, 0)]])
        # grid lines sit at world multiples of the step, so they scroll as the camera follows the root
        xs, ys = [], []
        for a in np.arange(math.ceil(x0 / _GRID_STEP), math.floor(x1 / _GRID_STEP) + 1) * _GRID_STEP:
            xs += [a, a, np.nan]
            ys += [y0, y1, np.nan]
        for b in np.arange(math.ceil(y0 / _GRID_STEP), math.floor(y1 / _GRID_STEP) + 1) * _GRID_STEP:
            xs += [x0, x1, np.nan]
            ys += [b, b, np.nan]
        self.grid.set_data_3d(np.array(xs), np.array(ys), np.zeros(len(xs)))
        self.ax.set_xlim(x0, x1)
        self.ax.set_ylim(y0, y1)

    def _clip(self, pts: np.ndarray, centre: np.ndarray) -> np.ndarray:
        """Trace points outside the visible floor become NaN (mplot3d does not clip lines itself)."""
        out = np.abs(pts - centre).max(axis=1) > self.radius
        pts = pts.copy()
        pts[out] = np.nan
        return pts

    def show(self, t: int) -> None:
        t = min(int(t), self.n_frames - 1)
        centre = self.root[t] if self.follow else self.fixed_centre
        if self._centre is None or self.follow:
            self._place_floor(centre)
            self._centre = centre
            path = self._clip(self.root, centre)
            self.trace_all.set_data_3d(path[:, 0], path[:, 1], np.zeros(len(path)))
        done = self._clip(self.root[: t + 1], centre)
        self.trace.set_data_3d(done[:, 0], done[:, 1], np.zeros(len(done)))
        frame = self.p[t]
        # nearer limbs are drawn over farther ones (mplot3d has no depth buffer)
        depth = [float(frame[list(chain)].mean(0) @ self.eye) for chain in KINEMATIC_CHAINS]
        for rank, k in enumerate(np.argsort(depth)):
            pts = frame[list(KINEMATIC_CHAINS[k])]
            self.limbs[k].set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
            self.limbs[k].set_zorder(5 + rank)
        self.head.set_data_3d(frame[15:16, 0], frame[15:16, 1], frame[15:16, 2])
        if self.label is not None:
            self.label.set_text(f"frame {t + 1}/{self.n_frames}")


def _wrap(title: str | None, width: int = 48, max_lines: int = 4) -> str:
    if not title:
        return ""
    lines = textwrap.wrap(" ".join(str(title).split()), width=width)
    if len(lines) > max_lines:
        lines = lines[:max_lines]
        lines[-1] = lines[-1][: width - 1].rstrip() + "…"
    return "\n".join(lines)


def _legend(fig, top: float, fontsize: float = 6):
    """Limb colour key at the top right, just below `top` (figure fraction), away from the body."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, lw=2.5) for c in _CHAIN_COLOURS]
    return fig.legend(handles, _CHAIN_LABELS, loc="upper right", bbox_to_anchor=(1.0, top), fontsize=fontsize,
                      frameon=False, ncol=1, handlelength=1.5, borderaxespad=0.3)


def _figure(n_cols: int, n_rows: int, px: int, header: float = 0.0):
    """An Agg figure of n_cols x n_rows square panels of `px` pixels, plus a header band (inches)."""
    from matplotlib.figure import Figure

    dpi = px / _PANEL_INCHES
    width, height = n_cols * _PANEL_INCHES, n_rows * _PANEL_INCHES + header
    # a quarter pixel more so Agg's truncation to whole pixels lands exactly on n*px
    fig = Figure(figsize=(width + 0.25 / dpi, height + 0.25 / dpi), dpi=dpi, facecolor="white")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    return fig


def _panel_axes(fig, col: int, row: int, n_cols: int, n_rows: int, header: float, top: float):
    """A 3D axes filling panel (col, row), leaving `top` of the panel (fraction) for its title."""
    h_total = n_rows * _PANEL_INCHES + header
    w, h = 1.0 / n_cols, _PANEL_INCHES / h_total
    left = col * w
    bottom = 1.0 - (header + (row + 1) * _PANEL_INCHES) / h_total
    return fig.add_axes((left, bottom, w, h * (1.0 - top)), projection="3d")


def _grab(fig, width: int, height: int, rgba: bool = False) -> np.ndarray:
    fig.canvas.draw()
    buf = np.asarray(fig.canvas.buffer_rgba())
    if buf.shape[0] < height or buf.shape[1] < width:
        got = f"{buf.shape[1]}x{buf.shape[0]}"
        raise TrustmotionError(f"internal: canvas {got} smaller than {width}x{height}")
    return np.ascontiguousarray(buf[:height, :width, : 4 if rgba else 3])


class _Frames:
    """Grabs animation frames with the static decorations (titles, legend) drawn only once.

    Text and legend layout cost about half of every canvas draw, so they are rendered once onto a
    transparent layer, hidden, and alpha-composited onto each frame in numpy.
    """

    def __init__(self, fig, static: Sequence, width: int, height: int):
        self.fig, self.width, self.height = fig, width, height
        axes = list(fig.axes)
        for ax in axes:
            ax.set_visible(False)
        fig.patch.set_alpha(0.0)
        layer = _grab(fig, width, height, rgba=True).astype(np.float32)
        for ax in axes:
            ax.set_visible(True)
        fig.patch.set_alpha(1.0)
        for artist in static:
            artist.set_visible(False)
        alpha = layer[..., 3:] / 255.0
        rows, cols = np.nonzero(alpha[..., 0] > 0)
        if len(rows):  # only the covered box is blended
            self.box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
            self.alpha = alpha[self.box]
            self.colour = layer[..., :3][self.box] * self.alpha  # Agg's buffer is straight alpha
        else:
            self.box = None

    def grab(self) -> np.ndarray:
        frame = _grab(self.fig, self.width, self.height)
        if self.box is not None:
            region = frame[self.box].astype(np.float32)
            frame[self.box] = np.rint(region * (1.0 - self.alpha) + self.colour).astype(np.uint8)
        return frame


# ----------------------------------------------------------------------------------------- writers
def _write_video(frames, out: Path, n_frames: int, width: int, height: int, fps: float) -> None:
    """Stream frames into a temporary sibling file, then move it into place (no half-written outputs)."""
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    try:
        if out.suffix.lower() == ".mp4":
            import imageio_ffmpeg

            writer = imageio_ffmpeg.write_frames(
                str(tmp), (width, height), fps=fps, codec="libx264", pix_fmt_in="rgb24",
                pix_fmt_out="yuv420p", quality=7, macro_block_size=16, ffmpeg_log_level="error",
            )
            writer.send(None)
            for frame in frames:
                writer.send(frame.tobytes())
            writer.close()
        else:
            from PIL import Image

            images = [Image.fromarray(f).quantize(colors=64, method=Image.Quantize.FASTOCTREE) for f in frames]
            images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                           duration=round(1000.0 / fps), loop=0, optimize=False, disposal=1)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()


def _check_fps(fps: float) -> float:
    if not (isinstance(fps, int | float) and math.isfinite(fps) and fps > 0):
        raise TrustmotionError(f"fps: must be a positive number, got {fps!r}")
    return float(fps)


# ------------------------------------------------------------------------------------------ public
def render(
    joints: object,
    path: str | os.PathLike,
    title: str | None = None,
    fps: float = 20,
    *,
    size: int = 480,
    camera: str = "auto",
    elev: float = 20.0,
    azim: float = -60.0,
    overwrite: bool = False,
    show_frame: bool = True,
) -> Path:
    """Animate one motion ((T, 22, 3) joints or (T, 263) features) to `.mp4` or `.gif`.

    camera: 'fixed' (bounds cover the whole trajectory), 'follow' (centred on the root, the floor
    grid scrolls) or 'auto' (follow when the root travels far compared with the body size).
    size: frame side in pixels (rounded up to a multiple of 16).
    """
    return render_many([joints], path, [title], fps, size=size, camera=camera, elev=elev, azim=azim,
                       overwrite=overwrite, show_frame=show_frame)


def render_to(joints: object, path: str | os.PathLike, title: str | None = None, fps: float = 20, *,
              overwrite: bool = False) -> Path:
    """``render`` for ``.mp4``/``.gif`` paths, ``contact_sheet`` for ``.png``: the file type picks."""
    if Path(path).suffix.lower() == ".png":
        return contact_sheet(joints, path, title=title, fps=fps, overwrite=overwrite)
    return render(joints, path, title=title, fps=fps, overwrite=overwrite)


def render_many(
    motions: Sequence[object],
    path: str | os.PathLike,
    titles: Sequence[str | None] | None = None,
    fps: float = 20,
    *,
    size: int = 480,
    camera: str = "auto",
    elev: float = 20.0,
    azim: float = -60.0,
    overwrite: bool = False,
    show_frame: bool = True,
) -> Path:
    """Animate several motions side by side (one panel each); shorter ones hold their last frame."""
    if isinstance(motions, np.ndarray) and motions.ndim in (2, 3):
        raise TrustmotionError("motions: expected a list of motions; use render() for a single one")
    arrays = [as_joints(m, f"motions[{i}]") for i, m in enumerate(motions)]
    if not arrays:
        raise TrustmotionError("motions: the list is empty")
    titles = list(titles) if titles is not None else [None] * len(arrays)
    if len(titles) != len(arrays):
        raise TrustmotionError(f"titles: {len(titles)} titles for {len(arrays)} motions")
    fps = _check_fps(fps)
    out = _output_path(path, _VIDEO_SUFFIXES, overwrite)
    px = _pixels(size)
    fig = _figure(len(arrays), 1, px)
    scenes, static = [], []
    for col, (arr, title) in enumerate(zip(arrays, titles, strict=True)):
        ax = _panel_axes(fig, col, 0, len(arrays), 1, 0.0, top=0.14)
        scenes.append(_Scene(ax, arr, camera, elev, azim, show_frame))
        static.append(fig.text((col + 0.5) / len(arrays), 0.985, _wrap(title), ha="center", va="top",
                               fontsize=9))
    static.append(_legend(fig, top=0.86))
    n_frames = max(s.n_frames for s in scenes)
    width, height = px * len(arrays), px
    grabber = _Frames(fig, static, width, height)

    def frames():
        for t in range(n_frames):
            for scene in scenes:
                scene.show(t)
            yield grabber.grab()

    _write_video(frames(), out, n_frames, width, height, fps)
    return out


def contact_sheet(
    joints: object,
    path: str | os.PathLike,
    n_frames: int = 8,
    cols: int = 4,
    title: str | None = None,
    *,
    fps: float = 20,
    panel_size: int = 240,
    camera: str = "auto",
    elev: float = 20.0,
    azim: float = -60.0,
    overwrite: bool = False,
) -> Path:
    """A PNG grid of `n_frames` evenly spaced frames (first and last included), each labelled with its time.

    The image is cols*panel_size wide and rows*panel_size plus a title band high (panel_size rounded up
    to a multiple of 16).
    """
    arr = as_joints(joints)
    if int(n_frames) < 1 or int(cols) < 1:
        raise TrustmotionError(f"n_frames and cols must be positive, got n_frames={n_frames}, cols={cols}")
    fps = _check_fps(fps)
    out = _output_path(path, (".png",), overwrite)
    px = _pixels(panel_size, "panel_size")
    n = int(n_frames)
    cols = min(int(cols), n)
    rows = int(math.ceil(n / cols))
    header = 0.5 + 0.25 * _wrap(title, width=int(48 * cols)).count("\n") if title else 0.0
    header = math.ceil(header * px / _PANEL_INCHES) / (px / _PANEL_INCHES)  # whole pixels
    fig = _figure(cols, rows, px, header)
    idx = np.linspace(0, len(arr) - 1, n).round().astype(int)
    for k, t in enumerate(idx):
        row, col = divmod(k, cols)
        ax = _panel_axes(fig, col, row, cols, rows, header, top=0.0)
        _Scene(ax, arr, camera, elev, azim, show_frame=False).show(t)
        ax.text2D(0.03, 0.95, f"t = {t / fps:.2f} s (frame {t + 1})", transform=ax.transAxes, fontsize=11)
    if title:
        fig.text(0.5, 1.0 - 0.1 / fig.get_figheight(), _wrap(title, width=int(48 * cols)),
                 ha="center", va="top", fontsize=13)
    _legend(fig, top=1.0 - header / fig.get_figheight(), fontsize=10)
    width = cols * px
    height = rows * px + round(header * px / _PANEL_INCHES)
    image = _grab(fig, width, height)
    from PIL import Image

    tmp = out.with_name(f".{out.stem}.partial.png")
    try:
        Image.fromarray(image).save(tmp, format="PNG")
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out
