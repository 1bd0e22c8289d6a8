"""Motion editing as a sampler hook: in-betweening, completion, body-part editing and root-path control.

MDM (Tevet et al. 2023, §4.3) edits a motion by inpainting in feature space: some values of the motion are known
(frames, joints, the root's path) and the diffusion model fills in the rest under a prompt. Here, at every step,
the known values are put back at the noise level the sample has after that step,

    x <- m * (sqrt(a) x_known + sqrt(1 - a) eps) + (1 - m) * x,    a = alpha_bar of the next step (1 after the last),

so the last step returns them exactly and the network, which sees them at every step, shapes the unknown part
to fit. ``InpaintHook`` is that step hook: it composes with classifier-free guidance (a denoiser wrapper), with
ReAlign (whose gradient step runs first, ``diffusion.samplers.chain_hooks``) and with any sampler.

A ``Constraint`` holds the known values: un-normalised HumanML3D features (T, 263) and a mask of the same shape.
Joint groups map to feature columns as HumanML3D lays them out (``motion.features.FEATURE_GROUPS``): joint j > 0
owns its root-relative position, its 6D rotation and its velocity; the root owns the four root channels and its
velocity; the feet own their contact flags. Positions in the features are relative to the root and its heading,
so known frames are reproduced in the body's own frame; where they sit in the world follows the root's path,
which is known only where the constraint says so (``root_path``, body parts that keep the root).

DiP generates 40-frame chunks after a 20-frame prefix: when a constraint's first frames are all known (a
completion, the start of an in-betweening) they become the prefix and only the frames after them are sampled;
the hook follows the chunks (the step index restarts at the top of each sampler call) and constrains each chunk
by its slice of the rest.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from trustmotion.errors import TrustmotionError
from trustmotion.motion.features import FEATURE_DIM, FEATURE_GROUPS, recover_root, validate_features
from trustmotion.motion.skeleton import FOOT_JOINTS, JOINT_NAMES, NUM_JOINTS, rotate_xz

# MDM's lower-body mask (its humanml_utils): pelvis, hips, knees, ankles, feet; the rest is the upper body.
LOWER_BODY = (0, 1, 2, 4, 5, 7, 8, 10, 11)
UPPER_BODY = tuple(j for j in range(NUM_JOINTS) if j not in LOWER_BODY)
JOINT_GROUPS: dict[str, tuple[int, ...]] = {
    "lower": LOWER_BODY,
    "upper": UPPER_BODY,
    "left_arm": (13, 16, 18, 20),
    "right_arm": (14, 17, 19, 21),
    "arms": (13, 14, 16, 17, 18, 19, 20, 21),
    "legs": (1, 2, 4, 5, 7, 8, 10, 11),
}
ROOT_PATH_SMOOTH_SIGMA = 4.0  # frames: the heading turns through a corner of the path over about half a second
MAX_PATH_METRES = 1000.0
MAX_PATH_SPEED = 12.0  # m/s: about a sprinter's; a faster path is a unit mistake (centimetres given as metres)


def parse_joints(spec: str | int | Sequence[int | str]) -> tuple[int, ...]:
    """Joint indices from a group name (``JOINT_GROUPS``), joint names or indices (a comma-separated string, one
    index or a list); unknown names are one clear error."""
    if isinstance(spec, int | np.integer) and not isinstance(spec, bool):
        spec = [int(spec)]
    if not isinstance(spec, str | list | tuple):
        raise TrustmotionError(f"joints to keep: expected a group, names or indices, got {type(spec).__name__}",
                               param="keep")
    items = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else list(spec)
    out: list[int] = []
    for item in items:
        if isinstance(item, int | np.integer):
            j = int(item)
            if not 0 <= j < NUM_JOINTS:
                raise TrustmotionError(f"joint index {j} is out of range (0-{NUM_JOINTS - 1})", param="keep")
            out.append(j)
        elif item in JOINT_GROUPS:
            out.extend(JOINT_GROUPS[item])
        elif item in JOINT_NAMES:
            out.append(JOINT_NAMES.index(item))
        elif isinstance(item, str) and item.isdecimal() and item.isascii():
            out.extend(parse_joints([int(item)]))
        else:
            raise TrustmotionError(f"unknown joint or group {item!r} (groups: {', '.join(JOINT_GROUPS)}; joints: "
                                   f"{', '.join(JOINT_NAMES)})", param="keep")
    if not out:
        raise TrustmotionError("no joints given to keep", param="keep")
    return tuple(sorted(set(out)))


def joint_columns(joints: Sequence[int]) -> np.ndarray:
    """The feature columns (263,) bool that belong to ``joints`` (see the module docstring)."""
    cols = np.zeros(FEATURE_DIM, dtype=bool)
    ric, rot, vel, contact = (FEATURE_GROUPS[k].start for k in ("ric", "rot6d", "local_vel", "foot_contact"))
    for j in joints:
        if j == 0:
            cols[: FEATURE_GROUPS["ric"].start] = True
        else:
            cols[ric + 3 * (j - 1): ric + 3 * j] = True
            cols[rot + 6 * (j - 1): rot + 6 * j] = True
        cols[vel + 3 * j: vel + 3 * (j + 1)] = True
        if j in FOOT_JOINTS:
            cols[contact + FOOT_JOINTS.index(j)] = True
    return cols


@dataclass
class Constraint:
    """Known values of a motion to generate: un-normalised features ``known`` (T, 263) where ``mask`` (T, 263)
    is True (values elsewhere are ignored)."""

    known: np.ndarray
    mask: np.ndarray

    def __post_init__(self) -> None:
        self.mask = np.asarray(self.mask, dtype=bool)
        known = np.asarray(self.known, dtype=np.float32)
        if known.ndim != 2 or known.shape[1] != FEATURE_DIM or self.mask.shape != known.shape:
            raise TrustmotionError(f"constraint: known values and mask must both be (frames, {FEATURE_DIM}), got "
                                   f"{known.shape} and {self.mask.shape}")
        if not self.mask.any():
            raise TrustmotionError("constraint: nothing is known; use generate instead")
        validate_features(np.where(self.mask, known, 0.0), "constraint")  # NaN or inf where known
        self.known = np.where(self.mask, known, 0.0).astype(np.float32)

    @property
    def frames(self) -> int:
        return int(self.known.shape[0])

    @property
    def leading_frames(self) -> int:
        """How many first frames are known entirely (DiP's prefix)."""
        full = self.mask.all(axis=1)
        return int(np.argmin(full)) if not full.all() else self.frames


def _motion(features: Any, name: str, min_frames: int = 1) -> np.ndarray:
    f = np.asarray(validate_features(features, name), dtype=np.float32)
    if f.ndim != 2:
        raise TrustmotionError(f"{name}: expected one motion (frames, {FEATURE_DIM}), got {f.shape}")
    if f.shape[0] < min_frames:
        raise TrustmotionError(f"{name}: needs at least {min_frames} frames, got {f.shape[0]}")
    return f


def _frames(n: int, name: str) -> int:
    if not isinstance(n, int | np.integer) or n < 1:
        raise TrustmotionError(f"{name} must be a positive number of frames, got {n}", param="seconds")
    return int(n)


def keyframes(motion: Any, frames: Sequence[int], n_frames: int | None = None) -> Constraint:
    """The frames ``frames`` of ``motion`` (T, 263) known at the same indices, in a motion of ``n_frames``
    (default T); everything else generated."""
    f = _motion(motion, "motion")
    n = f.shape[0] if n_frames is None else _frames(n_frames, "n_frames")
    try:
        given = np.asarray(list(frames))
    except TypeError:
        raise TrustmotionError("keyframes: expected a list of frame indices", param="frames") from None
    if given.size and not np.issubdtype(given.dtype, np.integer):
        raise TrustmotionError(f"keyframes: frame indices must be whole numbers, got {given.dtype}", param="frames")
    idx = given.astype(np.int64)
    if idx.size == 0:
        raise TrustmotionError("keyframes: no frames given")
    if idx.min() < 0 or idx.max() >= min(n, f.shape[0]):
        raise TrustmotionError(f"keyframes: frame indices must lie in 0-{min(n, f.shape[0]) - 1}")
    known, mask = np.zeros((n, FEATURE_DIM), np.float32), np.zeros((n, FEATURE_DIM), bool)
    known[idx], mask[idx] = f[idx], True
    return Constraint(known, mask)


def inbetween(start: Any, end: Any, between: int) -> Constraint:
    """``start`` (S, 263), then ``between`` frames to generate, then ``end`` (E, 263)."""
    a, b = _motion(start, "start"), _motion(end, "end")
    n = _frames(between, "between")
    known = np.concatenate([a, np.zeros((n, FEATURE_DIM), np.float32), b])
    mask = np.zeros(known.shape, bool)
    mask[: len(a)], mask[len(a) + n:] = True, True
    return Constraint(known, mask)


def completion(motion: Any, new_frames: int, *, before: bool = False) -> Constraint:
    """``motion`` continued by ``new_frames`` generated frames (``before``: preceded by them, what led up to it)."""
    f = _motion(motion, "motion")
    n = _frames(new_frames, "new_frames")
    pad = np.zeros((n, FEATURE_DIM), np.float32)
    known = np.concatenate([pad, f] if before else [f, pad])
    mask = np.zeros(known.shape, bool)
    if before:
        mask[n:] = True
    else:
        mask[: len(f)] = True
    return Constraint(known, mask)


def body_part(motion: Any, keep: str | Sequence[int | str] = "lower") -> Constraint:
    """``motion``'s ``keep`` joints (a group, names or indices, ``parse_joints``) kept over all its frames; the
    other joints generated. Keeping the root (in "lower") keeps the motion's path too."""
    f = _motion(motion, "motion")
    cols = joint_columns(parse_joints(keep))
    return Constraint(f, np.broadcast_to(cols, f.shape).copy())


def parse_path(spec: str | Path | Sequence[Sequence[float]]) -> np.ndarray:
    """Floor points (K, 2) in metres (x, z) from a list, an SVG-like points string ("0,0 1,0 1,1.5"), or a file
    holding such a string or a JSON list of [x, z] pairs."""
    import json

    if isinstance(spec, Path) or (isinstance(spec, str) and Path(spec).suffix in (".json", ".txt", ".svg")):
        path = Path(spec)
        if not path.is_file():
            raise TrustmotionError(f"{path}: no such path file", param="path")
        text = path.read_text(errors="replace").strip()
        try:
            spec = json.loads(text) if text.startswith("[") else text
        except json.JSONDecodeError as exc:
            raise TrustmotionError(f"{path}: not a JSON list of [x, z] points ({exc.msg})", param="path") from None
    if isinstance(spec, str):
        try:
            nums = [float(v) for v in spec.replace(",", " ").split()]
        except ValueError:
            raise TrustmotionError(f"path: expected points as 'x,z x,z ...' in metres, got {spec[:60]!r}",
                                   param="path") from None
        if len(nums) % 2:
            raise TrustmotionError("path: an odd count of numbers; give x,z pairs", param="path")
        spec = [nums[k: k + 2] for k in range(0, len(nums), 2)]
    try:
        pts = np.asarray(spec, dtype=np.float64)
    except (TypeError, ValueError):
        raise TrustmotionError("path: expected a list of [x, z] points", param="path") from None
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise TrustmotionError(f"path: expected at least two [x, z] points, got shape {pts.shape}", param="path")
    if not np.isfinite(pts).all():
        raise TrustmotionError("path: contains NaN or infinite coordinates", param="path")
    if np.abs(pts).max() > MAX_PATH_METRES:
        raise TrustmotionError(f"path: coordinates are in metres and must lie within ±{MAX_PATH_METRES:g}",
                               param="path")
    return pts


def resample_path(points: np.ndarray, n_frames: int) -> np.ndarray:
    """(n_frames, 2) positions at constant speed along the polyline ``points``."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0:
        raise TrustmotionError("path: all its points are the same; give a path with some length", param="path")
    s = np.linspace(0.0, arc[-1], n_frames)
    return np.stack([np.interp(s, arc, points[:, 0]), np.interp(s, arc, points[:, 1])], -1)


def root_path(points: Any, n_frames: int, *, smooth_sigma: float = ROOT_PATH_SMOOTH_SIGMA) -> tuple[
        Constraint, np.ndarray, tuple[float, float, float]]:  # fmt: skip
    """The pelvis walks the floor polyline ``points`` (metres, ``parse_path``) at constant speed over
    ``n_frames``, facing along it (the heading smoothed over ``smooth_sigma`` frames; its height is left free).
    Features carry the path relative to the motion's start, so the path is placed there: its first point at
    the origin, turned so that the body starts facing +Z along its first stretch. Returns the constraint, the
    placed path (n_frames, 2) the root's features follow, and the placement (yaw, x, z) that puts the motion
    back on the given path (``MotionBatch.placement``)."""
    from scipy.ndimage import gaussian_filter1d

    from trustmotion.motion.quaternion import qrot

    pts = parse_path(points)
    n = _frames(n_frames, "n_frames")
    if n < 2:
        raise TrustmotionError("path: needs at least two frames", param="seconds")
    p = resample_path(pts - pts[0], n)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    if length / ((n - 1) / 20) > MAX_PATH_SPEED:
        raise TrustmotionError(f"path: {length:.1f} m in {(n - 1) / 20:.1f} s is faster than {MAX_PATH_SPEED:g} m/s; "
                               "give the points in metres or more seconds", param="path")
    step = np.diff(p, axis=0)
    step = np.concatenate([step, step[-1:]])
    moving = np.linalg.norm(step, axis=1) > 1e-9
    step[~moving] = step[moving][0] if moving.any() else (0.0, 1.0)
    yaw = np.unwrap(np.arctan2(step[:, 0], step[:, 1]))  # facing (sin yaw, cos yaw) in (x, z)
    if smooth_sigma > 0:
        yaw = gaussian_filter1d(yaw, smooth_sigma, mode="nearest")
    placement = (float(yaw[0]), float(pts[0, 0]), float(pts[0, 1]))
    p, yaw = rotate_xz(p, -yaw[0]), yaw - yaw[0]  # start facing +Z, as every motion's features do
    ang = -yaw / 2  # the root quaternion (cos ang, 0, sin ang, 0) (world -> body) turns the facing to +Z
    quat = np.stack([np.cos(ang), 0 * ang, np.sin(ang), 0 * ang], -1)
    world = np.stack([p[:, 0], 0 * p[:, 0], p[:, 1]], -1)
    vel = qrot(quat[1:], world[1:] - world[:-1])
    known = np.zeros((n, FEATURE_DIM), np.float32)
    known[:-1, 0] = np.diff(ang)
    known[:-1, 1], known[:-1, 2] = vel[:, 0], vel[:, 2]
    mask = np.zeros(known.shape, bool)
    mask[:-1, :3] = True  # the last frame's velocities lead nowhere (recover_root reads frames 0..T-2)
    return Constraint(known, mask), p.astype(np.float32), placement


# ------------------------------------------------------------------------------------------------ the hook
class InpaintHook:
    """A sampler ``step_hook(x, t, i, x0_hat) -> x`` that puts a constraint's known values back after every
    step, at the noise level the sample then has (exactly after the last step).

    ``known`` and ``mask`` (B, T, 263) are in the generator's normalised space. ``chunk_len``: DiP, whose
    sampler runs once per chunk; chunk k is frames [kC, (k+1)C) of ``known`` (past its end: unconstrained).
    ``generator`` draws the noise of the put-back values (one per hook: a seed gives the same edit).
    """

    def __init__(self, known: Tensor, mask: Tensor, schedule: Any, *, chunk_len: int | None = None,
                 generator: torch.Generator | None = None) -> None:  # fmt: skip
        if known.shape != mask.shape or known.ndim != 3:
            raise TrustmotionError(f"InpaintHook: known and mask must both be (B, T, D), got {tuple(known.shape)} "
                                   f"and {tuple(mask.shape)}")
        self.known, self.mask = known.float(), mask.bool()
        self.schedule, self.chunk_len, self.generator = schedule, chunk_len, generator
        self._chunk, self._last_i = -1, None

    def _slice(self, x: Tensor) -> tuple[Tensor, Tensor]:
        known, mask = self.known.to(x.device), self.mask.to(x.device)
        if self.chunk_len is None:
            if x.shape[1] != known.shape[1]:
                raise TrustmotionError(f"InpaintHook: the sample has {x.shape[1]} frames, the constraint "
                                       f"{known.shape[1]}")
            return known, mask
        a = self._chunk * self.chunk_len
        known, mask = known[:, a: a + x.shape[1]], mask[:, a: a + x.shape[1]]
        short = x.shape[1] - known.shape[1]
        if short > 0:  # the last chunk runs past the motion's end
            known = torch.cat([known, known.new_zeros(known.shape[0], short, known.shape[2])], 1)
            mask = torch.cat([mask, mask.new_zeros(mask.shape[0], short, mask.shape[2])], 1)
        return known, mask

    def __call__(self, x: Tensor, t: Tensor, i: int, x0_hat: Tensor) -> Tensor:
        if self._last_i is None or self._last_i == 0:
            self._chunk += 1  # a new sampler run: DiP's next chunk
        self._last_i = i
        known, mask = self._slice(x)
        if not bool(mask.any()):
            return x
        a = float(self.schedule.alphas_cumprod_prev[i])  # the level after this step
        if a >= 1.0:
            put = known
        else:
            src = self.generator.device if self.generator is not None else x.device
            eps = torch.randn(tuple(x.shape), generator=self.generator, device=src).to(x.device)
            put = a**0.5 * known + (1 - a) ** 0.5 * eps
        return torch.where(mask, put.to(x.dtype), x)


# Seam smoothing (``smooth_seams``): the data weight rises from SEAM_NEAR_WEIGHT at a known frame to
# SEAM_FAR_WEIGHT over SEAM_SMOOTH_FRAMES frames; weights and frames chosen on val (RESULTS.md, "Motion editing").
SEAM_SMOOTH_FRAMES = 20  # 0 turns smoothing off
SEAM_NEAR_WEIGHT = 0.01
SEAM_FAR_WEIGHT = 10.0


def check_smoothing(frames: Any, near: Any = SEAM_NEAR_WEIGHT, far: Any = SEAM_FAR_WEIGHT) -> int:
    """``frames`` as a whole number of at least 0 and ``near``/``far`` as positive finite weights, or an error."""
    if not isinstance(frames, int | np.integer) or isinstance(frames, bool) or frames < 0:
        raise TrustmotionError(f"smooth must be a whole number of frames, at least 0 (0: none), got {frames!r}",
                               param="smooth")
    for name, value in (("near", near), ("far", far)):
        if not isinstance(value, int | float) or isinstance(value, bool) or not np.isfinite(value) or value <= 0:
            raise TrustmotionError(f"seam smoothing weight {name} must be a positive finite number, got {value!r}",
                                   param="smooth")
    return int(frames)


def seam_weights(free: np.ndarray, frames: int, near: float = SEAM_NEAR_WEIGHT,
                 far: float = SEAM_FAR_WEIGHT) -> np.ndarray:  # fmt: skip
    """``smooth_seams``' data weight of each free frame of a channel whose free frames are ``free`` (T,) bool:
    ``near`` beside a known frame, rising to ``far`` ``frames`` frames away (a quintic step in log-weight);
    ``far`` everywhere when no frame of the channel is known."""
    f, k = np.nonzero(free)[0], np.nonzero(~free)[0]
    if not len(k):
        return np.full(len(f), float(far))
    at = np.searchsorted(k, f)  # the known frames on either side of each free one
    before = np.where(at > 0, f - k[np.maximum(at - 1, 0)], np.inf)
    after = np.where(at < len(k), k[np.minimum(at, len(k) - 1)] - f, np.inf)
    u = np.clip((np.minimum(before, after) - 1.0) / frames, 0.0, 1.0)
    u = u**3 * (10 - 15 * u + 6 * u**2)
    return np.exp(np.log(near) + (np.log(far) - np.log(near)) * u)


def smooth_seams(features: np.ndarray, constraint: Constraint, frames: int = SEAM_SMOOTH_FRAMES, *,
                 near: float = SEAM_NEAR_WEIGHT, far: float = SEAM_FAR_WEIGHT) -> np.ndarray:
    """The generated values moved, least jerk first, so that the motion runs through its seams as real motion does.

    The first frames a diffusion model generates beside known ones land near, not on, their continuation: a step
    of a centimetre or two and a kink in speed, small to the eye and large in jerk. Per channel, with the known
    values fixed, the generated values ``g`` are replaced by the ``z`` that minimises

        sum_t (z[t+3] - 3 z[t+2] + 3 z[t+1] - z[t])^2  +  sum_free w[t] (z[t] - g[t])^2,

    the squared jerk of the whole channel plus a pull back to what was generated. The weight ``w`` is ``near``
    at a known value of the channel (the seam may move freely to join it smoothly) and rises to ``far`` over
    ``frames`` frames (a quintic step in log-weight); far from known values the pull dominates, and the motion
    keeps its own movement with the sampler's frame-to-frame jitter taken out. A channel with no known value
    (the upper body of a body-part edit; all but the root in a path edit) is pulled at ``far`` throughout: a
    gentle low-pass of the whole of it. One sparse solve per group of channels that share a mask; known values
    and the foot contacts (flags, not positions) are never changed."""
    frames = check_smoothing(frames, near, far)
    x = np.array(features, dtype=np.float64, copy=True)
    if frames == 0 or len(x) < 4:
        return x.astype(np.float32)
    from scipy import sparse
    from scipy.sparse.linalg import splu

    n = len(x)
    mask = constraint.mask[:n]
    free = ~mask
    free[:, FEATURE_GROUPS["foot_contact"]] = False
    cols = np.nonzero(free.any(axis=0))[0]
    third = sparse.diags([-1.0, 3.0, -3.0, 1.0], [0, 1, 2, 3], shape=(n - 3, n), format="csc")
    patterns, group = np.unique(free[:, cols].T, axis=0, return_inverse=True)
    for g, pattern in enumerate(patterns):  # channels free on the same frames share one factorisation
        c = cols[group.ravel() == g]
        f, k = np.nonzero(pattern)[0], np.nonzero(~pattern)[0]
        w = seam_weights(pattern, frames, near, far)
        d_free, d_known = third[:, f], third[:, k]
        system = (d_free.T @ d_free + sparse.diags(w)).tocsc()
        rhs = w[:, None] * x[np.ix_(f, c)] - d_free.T @ (d_known @ x[np.ix_(k, c)])
        x[np.ix_(f, c)] = splu(system).solve(np.ascontiguousarray(rhs))
    return np.where(free, x, features).astype(np.float32)


# ------------------------------------------------------------------------------------------- with a Generator
def edit_generate(gen: Any, prompts: Sequence[str | Sequence[str]], constraints: Sequence[Constraint], *,
                  seed: int = 0, guidance: float | None = None, steps: int | None = None, sampler: str = "ddpm",
                  realign: Any = None, smooth: int = SEAM_SMOOTH_FRAMES,
                  progress: Callable[[int, int], None] | None = None) -> Any:  # fmt: skip
    """One motion per prompt (DiP: per-chunk prompts allowed) keeping its constraint, of the constraint's
    length, in one batch (a ``MotionBatch``; the prompt gate is the caller's). ``realign``: a
    ``methods.realign.ReAlign`` to guide the sampling too. ``smooth``: frames of seam smoothing
    (``smooth_seams``; 0: none). ``progress``: as in ``Generator.generate``."""

    if len(prompts) != len(constraints) or not prompts:
        raise TrustmotionError(f"need one constraint per prompt, got {len(prompts)} prompts and {len(constraints)} "
                               "constraints")
    frames = [c.frames for c in constraints]
    full = next((k for k, c in enumerate(constraints) if c.mask.all()), None)
    if full is not None:
        raise TrustmotionError(f"constraint {full}: every value is known; nothing is left to generate")
    # DiP continues from known first frames as its prefix; fewer than a prefix would be padded with a frozen pose
    # whose velocities say it moves, so those stay with the hook (after the rest pose)
    lead = min(c.leading_frames for c in constraints) if gen.arch == "dip" else 0
    if lead < int(getattr(gen.model, "prefix_len", 0)):
        lead = 0
    longest = max(frames) - lead
    known = torch.zeros(len(constraints), longest, FEATURE_DIM)
    mask = torch.zeros(len(constraints), longest, FEATURE_DIM, dtype=torch.bool)
    for k, c in enumerate(constraints):  # DiP's shared prefix; every later known value goes to the hook
        known[k, : c.frames - lead] = (torch.from_numpy(c.known[lead:]) - gen.mean) / gen.std
        mask[k, : c.frames - lead] = torch.from_numpy(c.mask[lead:])
    schedule = gen.sampling_schedule(steps)
    noise = torch.Generator(device=gen.device).manual_seed((int(seed) + 7919) % 2**64)  # not the sampler's noise
    hook = InpaintHook(known, mask, schedule, chunk_len=int(gen.model.chunk_len) if gen.arch == "dip" else None,
                       generator=noise)
    kwargs: dict[str, Any] = {"seed": seed, "guidance": guidance, "steps": steps, "sampler": sampler,
                              "step_hook": hook, "progress": progress}
    if lead:
        kwargs["prefix"] = np.stack([c.known[:lead] for c in constraints])
    run = gen.generate if realign is None else (lambda *a, **k: realign.generate(gen, *a, **k))
    batch = run(list(prompts), [n - lead for n in frames], **kwargs)
    if lead:
        batch.features = [np.concatenate([c.known[:lead], f]).astype(np.float32)
                          for c, f in zip(constraints, batch.features, strict=True)]
    batch.features = [smooth_seams(f, c, smooth) for c, f in zip(constraints, batch.features, strict=True)]
    return batch


MODES = ("inbetween", "complete", "body", "path")
# the inputs of build_constraint each mode needs, and the ones it may take (they have a default)
MODE_NEEDS = {"inbetween": ("motion", "end", "seconds"), "complete": ("motion", "seconds"), "body": ("motion",),
              "path": ("path", "seconds")}
MODE_OPTIONS = {"inbetween": (), "complete": ("before",), "body": ("keep",), "path": ()}


def motion_features(source: Any, gen: Any, *, sample: int = 0, name: str = "motion") -> np.ndarray:
    """A given motion as features (T, 263): an array of features (T, 263) or joints (T, 22, 3) at 20 fps, or a
    file ``motion.saved.load_motion`` reads (MDM's results.npy with ``sample``, a joints or features .npy, a BVH
    this project wrote; another frame rate is resampled). Joints are put on the skeleton of ``gen``'s rest pose."""
    from trustmotion.motion.features import features_to_joints, joints_to_features, validate_joints
    from trustmotion.motion.resample import resample
    from trustmotion.motion.saved import load_motion
    from trustmotion.motion.skeleton import Skeleton

    fps = None
    if isinstance(source, str | Path):
        source, _, fps = load_motion(source, sample)
    try:
        arr = source.detach().cpu().numpy() if isinstance(source, Tensor) else np.asarray(source, dtype=np.float64)
    except (TypeError, ValueError):
        raise TrustmotionError(f"{name}: not a numeric array of features or joints", param=name) from None
    if arr.ndim == 2 and arr.shape[-1] == FEATURE_DIM:
        if fps not in (None, 20):
            raise TrustmotionError(f"{name}: features are at 20 fps, the file says {fps}")
        return _motion(arr, name)
    if arr.ndim != 3 or arr.shape[1:] != (NUM_JOINTS, 3):
        raise TrustmotionError(f"{name}: expected features (frames, 263) or joints (frames, 22, 3), got "
                               f"{arr.shape}", param=name)
    joints = np.asarray(validate_joints(arr, name, min_frames=2), dtype=np.float64)
    if fps not in (None, 20):
        joints = resample(joints, float(fps), 20.0)
    rest = features_to_joints((gen.rest_pose * gen.std + gen.mean).double().numpy()[None])[0]
    try:
        return joints_to_features(joints, target_offsets=Skeleton().get_offsets_from_joints(rest))
    except TrustmotionError as exc:  # e.g. a skeleton with no leg length: say which motion it was
        raise TrustmotionError(f"{name}: {exc}", param=name) from None


def build_constraint(mode: str, gen: Any, *, motion: Any = None, end: Any = None, seconds: float | None = None,
                     keep: str | Sequence[int | str] = "lower", path: Any = None, before: bool = False,
                     sample: int = 0) -> tuple[Constraint, tuple[float, float, float] | None]:  # fmt: skip
    """The constraint of an editing ``mode`` (``MODES``) and, for "path", its placement: "inbetween" keeps
    ``motion`` then ``seconds`` generated then ``end``; "complete" adds ``seconds`` after ``motion`` (before it
    with ``before``); "body" keeps ``motion``'s ``keep`` joints; "path" walks ``path`` for ``seconds``."""
    from trustmotion.generation.pipeline import seconds_to_frames

    if mode not in MODES:
        raise TrustmotionError(f"edit mode must be one of {', '.join(MODES)}, got {mode!r}", param="mode")
    given = {"motion": motion, "end": end, "seconds": seconds, "path": path}
    for k in MODE_NEEDS[mode]:
        if given[k] is None:
            raise TrustmotionError(f"edit mode {mode!r} needs {k}", param=k)
    n = seconds_to_frames(seconds) if seconds is not None else 0
    if mode == "path":
        constraint, _, placement = root_path(path, n)
        return constraint, placement
    f = motion_features(motion, gen, sample=sample)
    if mode == "inbetween":
        return inbetween(f, motion_features(end, gen, sample=sample, name="end"), n), None
    if mode == "complete":
        return completion(f, n, before=before), None
    return body_part(f, keep), None


def edit(mode: str, prompt: str | Sequence[str], *, model: str = "dip", device: str = "cpu",
         precision: str = "fp32", **kwargs: Any) -> Any:  # fmt: skip
    """Python API: ``trustmotion.edit("body", "a person waves with the right hand", motion="walk.bvh")``.

    Modes (``build_constraint``): "inbetween" (``motion`` and ``end``, ``seconds`` between them), "complete"
    (``seconds`` after ``motion``, or ``before`` it), "body" (keep ``motion``'s ``keep`` joints, "lower" by
    default) and "path" (the pelvis follows the floor polyline ``path`` for ``seconds``). Motions: an array or a
    file (``motion_features``). Other keywords: ``edit_with``'s. ``model``, ``device``, ``precision``: as in
    ``trustmotion.generate``.
    """
    from trustmotion.generation.pipeline import load_generator

    return edit_with(load_generator(model, precision=precision, device=device), mode, prompt, **kwargs)


def edit_with(gen: Any, mode: str, prompt: str | Sequence[str], *, motion: Any = None, end: Any = None,
              seconds: float | None = None, keep: str | Sequence[int | str] = "lower", path: Any = None,
              before: bool = False, sample: int = 0, seed: int = 0, num_samples: int = 1,
              guidance: float | None = None, steps: int | None = None, sampler: str = "ddpm", realign: Any = None,
              smooth: int = SEAM_SMOOTH_FRAMES, prompt_gate: bool = True, rewrite_unsafe: bool = False,
              refusal_hint: str = "; rewrite_unsafe=True generates its safe rewrite instead") -> Any:  # fmt: skip
    """``edit`` on a loaded generator ``gen``. Every input is checked before the prompt gate runs; the prompt
    passes the gate as in ``trustmotion.generate`` (a refused one raises ``PromptRefused``); ``realign`` (a
    ``methods.realign.ReAlign``) guides the sampling too; ``smooth``: frames of seam smoothing (``smooth_seams``;
    0: none). Returns a ``MotionBatch`` whose ``edit`` says the mode,
    the constraint errors per motion (``constraint_error``) and, for "path", the path the pelvis follows (the given
    one, resampled per frame; ``joints()`` and the files put the motion on it)."""
    import sys

    from trustmotion.generation.gate import UNGATED_NOTE, gated_prompts
    from trustmotion.generation.pipeline import check_prompt

    constraint, placement = build_constraint(mode, gen, motion=motion, end=end, seconds=seconds, keep=keep,
                                             path=path, before=before, sample=sample)
    gen.check_lengths([constraint.frames])
    check_smoothing(smooth)
    if not isinstance(num_samples, int | np.integer) or isinstance(num_samples, bool) or num_samples < 1:
        raise TrustmotionError(f"num_samples must be a whole number of at least 1, got {num_samples!r}",
                               param="num_samples")
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
        raise TrustmotionError(f"seed must be a whole number of at least 0, got {seed!r}", param="seed")
    tok = getattr(gen.encoder, "count_tokens", None)
    if isinstance(prompt, str):
        given: str | list[str] = check_prompt(prompt, tok)
    elif isinstance(prompt, list | tuple) and prompt and all(isinstance(q, str) for q in prompt):
        if gen.arch != "dip":
            raise TrustmotionError("per-chunk prompts need the DiP model (model \"dip\")", param="prompt")
        given = [check_prompt(q, tok) for q in prompt]
    else:
        raise TrustmotionError(f"prompt: expected a text (or, for DiP, a list of texts), got {prompt!r:.60}",
                               param="prompt")
    if not prompt_gate:
        print(UNGATED_NOTE, file=sys.stderr)
    (used,), verdicts = gated_prompts([given], gate=prompt_gate, rewrite_unsafe=rewrite_unsafe, hint=refusal_hint)
    batch = edit_from_constraint(gen, mode, used, constraint, placement, path=path, seed=seed,
                                 num_samples=num_samples, guidance=guidance, steps=steps, sampler=sampler,
                                 realign=realign, smooth=smooth)
    batch.safety = [v.to_json() for v in verdicts]
    return batch


def edit_from_constraint(gen: Any, mode: str, prompt: str | list[str], constraint: Constraint,
                         placement: tuple[float, float, float] | None, *, path: Any = None, seed: int = 0,
                         num_samples: int = 1, guidance: float | None = None, steps: int | None = None,
                         sampler: str = "ddpm", realign: Any = None, smooth: int = SEAM_SMOOTH_FRAMES,
                         progress: Callable[[int, int], None] | None = None) -> Any:  # fmt: skip
    """``edit_with`` after its checks and the prompt gate: ``num_samples`` motions of an already gated ``prompt``
    keeping ``constraint`` (and ``placement``, from ``build_constraint``), with ``edit`` and ``placement`` set on
    the ``MotionBatch``. ``path``: the path given to ``build_constraint`` ("path" mode). The service calls it
    from its worker, the gate having run when the request came in."""
    batch = edit_generate(gen, [prompt] * num_samples, [constraint] * num_samples, seed=seed, guidance=guidance,
                          steps=steps, sampler=sampler, realign=realign, smooth=smooth, progress=progress)
    batch.edit = {"mode": mode, "errors": [constraint_error(constraint, f) for f in batch.features]}
    if placement is not None:  # on the floor where the path was given (joints(), the files)
        batch.placement = [placement] * len(batch.features)
        batch.edit["path"] = resample_path(parse_path(path), constraint.frames).round(4).tolist()
    return batch


# ------------------------------------------------------------------------------------------------ measures
def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """Maximal [a, b) runs of True."""
    edges = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    return list(zip(np.nonzero(edges == 1)[0].tolist(), np.nonzero(edges == -1)[0].tolist(), strict=True))


def constraint_error(constraint: Constraint, features: Any) -> dict[str, float | None]:
    """How far ``features`` (T, 263) are from what ``constraint`` keeps, in centimetres: ``joints_cm``, the
    largest distance of a kept joint's root-relative position (and the root's height) on a kept frame;
    ``root_cm``, the largest distance of the root's floor path over each stretch of frames whose root motion is
    kept, both started at the stretch's first frame (None where nothing of that kind is kept)."""
    f = _motion(features, "features")
    if f.shape[0] != constraint.frames:
        raise TrustmotionError(f"features: {f.shape[0]} frames, the constraint {constraint.frames}")
    k, m = constraint.known, constraint.mask
    ric = FEATURE_GROUPS["ric"]

    def positions(x: np.ndarray) -> np.ndarray:  # the root at (0, height, 0), then joints 1..21
        return np.concatenate([0 * x[:, 3:4], x[:, 3:4], 0 * x[:, 3:4], x[:, ric]], 1).reshape(-1, NUM_JOINTS, 3)

    pos_f, pos_k, kept = positions(f), positions(k), positions(m).astype(bool)
    diff = np.where(kept, pos_f - pos_k, 0.0)
    dist = np.linalg.norm(diff, axis=-1)[kept.any(-1)]
    joints_cm = float(dist.max() * 100) if dist.size else None
    root_cm: float | None = None
    for a, b in _runs(m[:, :3].all(axis=1)):
        if b - a < 1:
            continue
        seg_f, seg_k = f[a: b + 1].copy(), k[a: b + 1].copy()  # frame b's position follows from b-1's velocity
        seg_k[-1] = seg_f[-1]
        seg_f[:, 3], seg_k[:, 3] = 0.0, 0.0
        _, root_f = recover_root(seg_f.astype(np.float64))
        _, root_k = recover_root(seg_k.astype(np.float64))
        err = float(np.linalg.norm(root_f[:, [0, 2]] - root_k[:, [0, 2]], axis=-1).max() * 100)
        root_cm = err if root_cm is None else max(root_cm, err)
    return {"joints_cm": joints_cm, "root_cm": root_cm}


def seam_frames(constraint: Constraint) -> list[int]:
    """Frames where the constraint's known frames meet generated ones (the first frame of each side)."""
    known = constraint.mask.any(axis=1)
    return (np.nonzero(np.diff(known.astype(np.int8)))[0] + 1).tolist()


def jerk(joints: np.ndarray, fps: int = 20) -> np.ndarray:
    """Per-frame mean joint jerk (m/s^3), (T - 3,): the third difference of positions."""
    j = np.asarray(joints, dtype=np.float64)
    return np.linalg.norm(np.diff(j, n=3, axis=0), axis=-1).mean(-1) * fps**3


__all__ = ["edit", "edit_with", "edit_from_constraint", "build_constraint", "motion_features", "edit_generate",
           "MODES", "MODE_NEEDS", "MODE_OPTIONS", "Constraint", "InpaintHook", "keyframes", "inbetween", "completion",
           "body_part", "root_path", "parse_path", "parse_joints", "joint_columns", "constraint_error", "seam_frames",
           "smooth_seams", "seam_weights", "check_smoothing", "jerk", "JOINT_GROUPS", "LOWER_BODY", "UPPER_BODY"]
