"""Change the frame rate of motion arrays, keeping the clip's duration.

A clip of T frames at f fps spans (T − 1)/f seconds; the output samples that span at k/dst_fps,
k = 0 … floor(span·dst_fps), so the first frame is kept and no time is invented past the last one.
"""

from __future__ import annotations

import numpy as np

from trustmotion.errors import TrustmotionError


def _check_fps(src_fps: float, dst_fps: float) -> None:
    for name, v in (("src_fps", src_fps), ("dst_fps", dst_fps)):
        if not np.isfinite(v) or v <= 0:
            raise TrustmotionError(f"resample: {name} must be a positive number, got {v!r}")


def output_times(n_frames: int, src_fps: float, dst_fps: float) -> np.ndarray:
    """Sample times (seconds) of the resampled clip."""
    _check_fps(src_fps, dst_fps)
    span = (n_frames - 1) / src_fps
    n_out = int(np.floor(span * dst_fps + 1e-6)) + 1
    return np.arange(n_out) / dst_fps


def _interp_indices(src_times: np.ndarray, dst_times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    hi = np.clip(np.searchsorted(src_times, dst_times, side="right"), 1, len(src_times) - 1)
    lo = hi - 1
    w = (dst_times - src_times[lo]) / (src_times[hi] - src_times[lo])
    return lo, np.clip(w, 0.0, 1.0)


def resample_at_times(values: np.ndarray, src_times: np.ndarray, dst_fps: float = 20.0) -> np.ndarray:
    """Linear resampling of frames taken at increasing `src_times` (seconds, e.g. variable frame
    durations) onto a regular grid at `dst_fps` starting at src_times[0]."""
    values = np.asarray(values)
    src_times = np.asarray(src_times, dtype=np.float64)
    if values.shape[0] != src_times.shape[0] or values.shape[0] == 0:
        raise TrustmotionError(f"resample: {values.shape[0]} frames but {src_times.shape[0]} times")
    if values.shape[0] == 1:
        return values.copy()
    _, lo, w = _grid(src_times, dst_fps)
    w = w.reshape((-1,) + (1,) * (values.ndim - 1))
    out = (1.0 - w) * values[lo] + w * values[lo + 1]
    return out.astype(values.dtype if np.issubdtype(values.dtype, np.floating) else np.float64)


def resample(positions: np.ndarray, src_fps: float, dst_fps: float = 20.0) -> np.ndarray:
    """(T, ...) -> (T', ...) by linear interpolation in time; duration kept (see module doc)."""
    positions = np.asarray(positions)
    if positions.ndim == 0 or positions.shape[0] == 0:
        raise TrustmotionError("resample: need at least one frame")
    _check_fps(src_fps, dst_fps)
    if src_fps == dst_fps:
        return positions.copy()
    return resample_at_times(positions, np.arange(positions.shape[0]) / src_fps, dst_fps)


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions (any component order, shared by both), shortest path."""
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-6  # nearly equal: linear interpolation is exact enough and avoids 0/0
    safe = np.where(near, 1.0, sin)
    a = np.where(near, 1.0 - w, np.sin((1.0 - w) * theta) / safe)
    b = np.where(near, w, np.sin(w * theta) / safe)
    out = a * q0 + b * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def _grid(src_times: np.ndarray, dst_fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Regular output times from src_times[0] to at most src_times[-1], with interpolation indices/weights."""
    _check_fps(1.0, dst_fps)
    if np.any(np.diff(src_times) <= 0):
        raise TrustmotionError("resample: frame times must increase strictly")
    span = src_times[-1] - src_times[0]
    dst = src_times[0] + np.arange(int(np.floor(span * dst_fps + 1e-6)) + 1) / dst_fps
    lo, w = _interp_indices(src_times, dst)
    return dst, lo, w


def resample_quaternions_at_times(quats: np.ndarray, src_times: np.ndarray, dst_fps: float = 20.0) -> np.ndarray:
    """(T, ..., 4) unit quaternions taken at increasing `src_times` -> regular grid at `dst_fps`, by slerp."""
    quats = np.asarray(quats, dtype=np.float64)
    src_times = np.asarray(src_times, dtype=np.float64)
    if quats.ndim < 2 or quats.shape[-1] != 4 or quats.shape[0] == 0 or quats.shape[0] != src_times.shape[0]:
        raise TrustmotionError(f"resample_quaternions: expected (T, ..., 4) with T times, got {quats.shape}")
    if quats.shape[0] == 1:
        return quats.copy()
    _, lo, w = _grid(src_times, dst_fps)
    w = w.reshape((-1,) + (1,) * (quats.ndim - 1))
    return slerp(quats[lo], quats[lo + 1], w)


def resample_quaternions(quats: np.ndarray, src_fps: float, dst_fps: float = 20.0) -> np.ndarray:
    """(T, ..., 4) unit quaternions -> (T', ..., 4) by slerp on the same time grid as `resample`."""
    _check_fps(src_fps, dst_fps)
    quats = np.asarray(quats, dtype=np.float64)
    return resample_quaternions_at_times(quats, np.arange(quats.shape[0] if quats.ndim else 0) / src_fps, dst_fps)
