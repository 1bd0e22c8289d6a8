"""BVH reading and writing: any skeleton, any rotation order, per-joint translation channels (``read_bvh``,
``format_motion_bvh``); a 22-joint motion is written as an SMPL-named skeleton through the same writer
(``write_bvh``).

Reading keeps the file's own units. Per-joint position channels *replace* the joint's OFFSET (the Bandai
files store the offset itself in every non-root joint's position channels, and the root's absolute position
in its own), which is also what a root with an all-zero OFFSET means under either convention.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from trustmotion.errors import OutputExistsError, TrustmotionError

_AXES = {"X": 0, "Y": 1, "Z": 2}
_VALID_CHANNELS = {f"{a}{kind}" for a in "XYZ" for kind in ("position", "rotation")}


@dataclass
class Motion:
    """A BVH clip. Arrays are float64 in the file's units; rotations are degrees."""

    joint_names: list[str]
    parents: list[int]  # -1 for the root; parents come before children
    offsets: np.ndarray  # (J, 3) rest offsets from the parent
    channels: list[list[str]]  # per joint, as written in the file
    rotations: np.ndarray  # (T, J, 3) Euler angles in each joint's rotation channel order (zero padded)
    rotation_orders: list[str]  # per joint, axes of its rotation channels in order, e.g. "ZXY"
    translations: np.ndarray  # (T, J, 3) local translations (offset unless position channels are present)
    positions: np.ndarray  # (T, J, 3) global joint positions from forward kinematics
    fps: float
    source: str
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)  # joint index -> End Site offset

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise TrustmotionError(f"{self.source}: no joint named {name!r}") from None


# ----------------------------------------------------------------------------------------- rotations
def _axis_matrices(axis: int, angles_rad: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations about one coordinate axis."""
    c, s = np.cos(angles_rad), np.sin(angles_rad)
    m = np.zeros(angles_rad.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m[..., axis, axis] = 1.0
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    return m


def euler_to_matrix(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """(N, k) angles for the axes in `order` (k = len(order)) -> (N, 3, 3), R = R_order[0] @ R_order[1] @ ..."""
    angles = np.radians(np.asarray(angles_deg, dtype=np.float64))
    out = np.broadcast_to(np.eye(3), angles.shape[:-1] + (3, 3)).copy()
    for k, axis in enumerate(order):
        out = out @ _axis_matrices(_AXES[axis], angles[..., k])
    return out


def matrix_to_euler(mats: np.ndarray, order: str = "ZXY") -> np.ndarray:
    """(N, 3, 3) -> (N, 3) degrees for a three-axis order such that euler_to_matrix gives the matrices back."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(mats).reshape(-1, 3, 3)).as_euler(order.upper(), degrees=True)


def forward_kinematics(
    parents: list[int], translations: np.ndarray, local_rot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Global positions (T, J, 3) and rotations (T, J, 3, 3) from local translations and rotation matrices."""
    t, j = translations.shape[:2]
    pos = np.empty((t, j, 3))
    glob = np.empty((t, j, 3, 3))
    for k, p in enumerate(parents):
        if p < 0:
            pos[:, k] = translations[:, k]
            glob[:, k] = local_rot[:, k]
        else:
            pos[:, k] = pos[:, p] + np.einsum("tab,tb->ta", glob[:, p], translations[:, k])
            glob[:, k] = glob[:, p] @ local_rot[:, k]
    return pos, glob


# ----------------------------------------------------------------------------------------- parsing
def _err(source: str, line: int | None, msg: str) -> TrustmotionError:
    where = f"{source}: line {line}" if line is not None else source
    return TrustmotionError(f"{where}: {msg}")


class _Tokens:
    """Whitespace tokens of the HIERARCHY block with their 1-based line numbers."""

    def __init__(self, lines: list[str], first_line: int, source: str):
        self.items: list[tuple[str, int]] = []
        for n, ln in enumerate(lines, start=first_line):
            # Braces may touch names ("Hips{"); split them out.
            for tok in ln.replace("{", " { ").replace("}", " } ").split():
                self.items.append((tok, n))
        self.pos = 0
        self.source = source
        self.last_line = first_line + len(lines) - 1

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise _err(self.source, self.last_line, f"HIERARCHY ends early, expected {what}")
        tok = self.items[self.pos]
        self.pos += 1
        return tok

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok != word:
            raise _err(self.source, line, f"expected {word!r}, found {tok!r}")
        return line

    def floats(self, n: int, what: str) -> np.ndarray:
        vals = []
        for _ in range(n):
            tok, line = self.next(what)
            try:
                v = float(tok)
            except ValueError:
                raise _err(self.source, line, f"bad number {tok!r} in {what}") from None
            if not np.isfinite(v):
                raise _err(self.source, line, f"non-finite value {tok!r} in {what}")
            vals.append(v)
        return np.array(vals)


def _parse_hierarchy(tk: _Tokens):
    names: list[str] = []
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    channels: list[list[str]] = []
    end_sites: dict[int, np.ndarray] = {}

    tok, line = tk.next("ROOT")
    if tok != "ROOT":
        raise _err(tk.source, line, f"expected ROOT, found {tok!r}")
    # Stack of (joint index or -2 for an End Site) whose '}' is pending.
    name, line = tk.next("root name")
    stack: list[int] = []

    def open_joint(jname: str, parent: int, jline: int) -> None:
        tk.expect("{")
        tk.expect("OFFSET")
        off = tk.floats(3, f"OFFSET of {jname}")
        tok, cline = tk.next(f"CHANNELS of {jname}")
        if tok != "CHANNELS":
            raise _err(tk.source, cline, f"expected CHANNELS for joint {jname!r}, found {tok!r}")
        ntok, nline = tk.next("channel count")
        if not ntok.isdigit():
            raise _err(tk.source, nline, f"bad channel count {ntok!r} for joint {jname!r}")
        chans = []
        for _ in range(int(ntok)):
            c, cl = tk.next(f"channel name of {jname}")
            if c not in _VALID_CHANNELS:
                raise _err(tk.source, cl, f"unknown channel {c!r} for joint {jname!r}")
            chans.append(c)
        names.append(jname)
        parents.append(parent)
        offsets.append(off)
        channels.append(chans)
        stack.append(len(names) - 1)

    open_joint(name, -1, line)
    while stack:
        tok, line = tk.next("'}' or JOINT")
        if tok == "}":
            stack.pop()
        elif tok == "JOINT":
            jname, jl = tk.next("joint name")
            open_joint(jname, stack[-1], jl)
        elif tok == "End":
            tk.expect("Site")
            tk.expect("{")
            tk.expect("OFFSET")
            end_sites[stack[-1]] = tk.floats(3, f"End Site OFFSET under {names[stack[-1]]}")
            tk.expect("}")
        else:
            raise _err(tk.source, line, f"unexpected {tok!r} in HIERARCHY")
    if tk.pos != len(tk.items):
        tok, line = tk.items[tk.pos]
        raise _err(tk.source, line, f"unexpected {tok!r} after the root joint closed (second ROOT?)")
    return names, parents, np.array(offsets, dtype=np.float64), channels, end_sites


def _header_value(line: str, key: str, source: str, n: int) -> str:
    s = line.strip()
    if not s.lower().startswith(key.lower()):
        raise _err(source, n, f"expected '{key}', found {s[:40]!r}")
    return s[len(key):].strip()


def _frame_block(lines: list[str], first_line: int, n_frames: int, n_channels: int, source: str) -> np.ndarray:
    """Parse the frame lines in bulk; on any problem, scan line by line to name the bad line."""
    rows = [(k, ln) for k, ln in enumerate(lines) if ln.strip()]
    if len(rows) < n_frames:
        last = first_line + (rows[-1][0] if rows else -1)
        raise _err(source, last, f"truncated: Frames says {n_frames} but only {len(rows)} frame lines follow")
    if len(rows) > n_frames:
        extra = first_line + rows[n_frames][0]
        raise _err(source, extra, f"more frame lines than the {n_frames} that Frames says")
    data = None
    if rows[-1][0] == len(rows) - 1:  # no blank lines between frames: the fast path is safe
        try:
            data = np.loadtxt(io.StringIO("\n".join(ln for _, ln in rows)), dtype=np.float64, ndmin=2)
        except ValueError:
            data = None
    if data is None or data.shape != (n_frames, n_channels) or not np.isfinite(data).all():
        parsed = []
        for k, ln in rows:
            toks = ln.split()
            if len(toks) != n_channels:
                raise _err(source, first_line + k, f"frame has {len(toks)} values, expected {n_channels} channels")
            try:
                vals = np.array(toks, dtype=np.float64)
            except ValueError:
                raise _err(source, first_line + k, "frame has a value that is not a number") from None
            if not np.isfinite(vals).all():
                raise _err(source, first_line + k, "frame has a NaN or infinite value")
            parsed.append(vals)
        data = np.array(parsed).reshape(n_frames, n_channels)
    return data


def parse_bvh(text: str, source: str = "<bvh>", translation_mode: str = "replace") -> Motion:
    """Parse BVH text. `translation_mode`: "replace" (position channels are the local translation) or
    "add" (position channels are added to OFFSET)."""
    if translation_mode not in ("replace", "add"):
        raise TrustmotionError(f"translation_mode must be 'replace' or 'add', not {translation_mode!r}")
    lines = text.splitlines()
    starts = [k for k, ln in enumerate(lines) if ln.strip()]
    if not starts or lines[starts[0]].strip() != "HIERARCHY":
        raise _err(source, starts[0] + 1 if starts else 1, "missing HIERARCHY (not a BVH file?)")
    h = starts[0]
    m = next((k for k in range(h + 1, len(lines)) if lines[k].strip() == "MOTION"), None)
    if m is None:
        raise _err(source, len(lines), "missing MOTION section")
    names, parents, offsets, channels, end_sites = _parse_hierarchy(_Tokens(lines[h + 1 : m], h + 2, source))

    body = [k for k in range(m + 1, len(lines)) if lines[k].strip()]
    if len(body) < 2:
        raise _err(source, m + 1, "MOTION section lacks 'Frames:' and 'Frame Time:' lines")
    fr, ft = body[0], body[1]
    raw = _header_value(lines[fr], "Frames:", source, fr + 1)
    if not raw.isdigit():
        raise _err(source, fr + 1, f"bad frame count {raw!r}")
    n_frames = int(raw)
    if n_frames == 0:
        raise _err(source, fr + 1, "zero frames")
    raw = _header_value(lines[ft], "Frame Time:", source, ft + 1)
    try:
        dt = float(raw)
    except ValueError:
        raise _err(source, ft + 1, f"bad Frame Time {raw!r}") from None
    if not np.isfinite(dt) or dt <= 0:
        raise _err(source, ft + 1, f"bad Frame Time {raw!r} (must be a positive number of seconds)")

    n_channels = sum(len(c) for c in channels)
    data = _frame_block(lines[ft + 1 :], ft + 2, n_frames, n_channels, source)
    return _build_motion(names, parents, offsets, channels, end_sites, data, 1.0 / dt, source, translation_mode)


def _build_motion(names, parents, offsets, channels, end_sites, data, fps, source, translation_mode) -> Motion:
    t, j = data.shape[0], len(names)
    translations = np.broadcast_to(offsets, (t, j, 3)).copy()
    rotations = np.zeros((t, j, 3))
    local_rot = np.empty((t, j, 3, 3))
    orders: list[str] = []
    col = 0
    for k, chans in enumerate(channels):
        order = ""
        for c in chans:
            axis = _AXES[c[0]]
            if c.endswith("position"):
                translations[:, k, axis] = data[:, col] + (offsets[k, axis] if translation_mode == "add" else 0.0)
            else:
                rotations[:, k, len(order)] = data[:, col]
                order += c[0]
            col += 1
        if len(order) > 3:
            raise TrustmotionError(f"{source}: joint {names[k]!r} has more than 3 rotation channels")
        orders.append(order)
        local_rot[:, k] = euler_to_matrix(rotations[:, k, : len(order)], order)
    positions, _ = forward_kinematics(parents, translations, local_rot)
    return Motion(names, parents, offsets, channels, rotations, orders, translations, positions, float(fps),
                  source, end_sites)


def read_bvh(path_or_fileobj: str | Path | IO, name: str | None = None, translation_mode: str = "replace") -> Motion:
    """Read a BVH file from a path or an open (text or binary) file object."""
    if isinstance(path_or_fileobj, (str, Path)):
        path = Path(path_or_fileobj)
        source = name or str(path)
        try:
            raw = path.read_bytes()
        except OSError as e:
            raise TrustmotionError(f"{source}: cannot read BVH file ({e.strerror or e})") from None
    else:
        source = name or str(getattr(path_or_fileobj, "name", "<bvh stream>"))
        raw = path_or_fileobj.read()
    if isinstance(raw, bytes):
        raw = decode_bvh(raw, source)
    return parse_bvh(raw, source, translation_mode)


def decode_bvh(raw: bytes, source: str = "<bvh>") -> str:
    """The text of a BVH file's bytes: UTF-8, or Latin-1 as older exporters write; binary data (NUL bytes) is a
    one-line error naming ``source``."""
    if b"\x00" in raw[:65536]:
        raise TrustmotionError(f"{source}: not a BVH file (binary data, not text)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


# ----------------------------------------------------------------------------------------- writing
def kabsch(rest: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Rotations (T, 3, 3) best taking rest vectors (K, 3) onto observed vectors (T, K, 3)."""
    h = np.einsum("ka,tkb->tab", rest, obs)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)))
    fix = np.broadcast_to(np.eye(3), h.shape).copy()
    fix[:, 2, 2] = d
    return np.swapaxes(vt, 1, 2) @ fix @ np.swapaxes(u, 1, 2)


def aim_rotation(parent: np.ndarray, rests: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Global rotations (T, 3, 3) of a joint that turn rest vectors (K, 3), in its own frame, onto the vectors
    (T, K, 3) seen in the world: for one vector the shortest arc from the rest vector, in the frame of its parent
    (``parent``, (T, 3, 3) global rotations), so the joint adds no twist to its parent's; for several the best
    rigid fit (Kabsch)."""
    from trustmotion.motion.quaternion import qbetween, quat_to_matrix

    rests = np.asarray(rests, dtype=np.float64)
    if len(rests) > 1:
        return kabsch(rests, seen)
    local = np.einsum("tba,tb->ta", parent, seen[:, 0])  # parent^T · seen
    return parent @ quat_to_matrix(qbetween(np.broadcast_to(rests[0], local.shape), local))


def solve_rotations(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rest offsets (22, 3) and hierarchical global rotations (T, 22, 3, 3) reproducing (T, 22, 3) joints.

    BVH gives each joint one rotation for all its children, so HumanML3D's chain-wise IK (one rotation
    per bone, arm chains restarting from the root) cannot be written as is. Here a joint with one child
    gets the shortest arc, in its parent's frame, from the rest bone (the Skeleton's rest direction times
    the clip's median bone length) to the bone aimed from the already reconstructed parent at the
    observed child; pelvis and spine3, which carry several children, get the best rigid fit (Kabsch) of
    their children's mean heading-free geometry. Leaves copy their parent. Joints are reproduced exactly
    up to bone-length changes and non-rigidity of those two fans, and errors do not pile up along chains.
    """
    from trustmotion.motion.quaternion import quat_to_matrix
    from trustmotion.motion.skeleton import PARENTS, REST_DIRECTIONS, Skeleton

    j = np.asarray(joints, dtype=np.float64)
    t, n = j.shape[:2]
    children = [[c for c in range(n) if PARENTS[c] == k] for k in range(n)]
    lengths = np.zeros(n)
    for c in range(1, n):
        lengths[c] = np.median(np.linalg.norm(j[:, c] - j[:, PARENTS[c]], axis=-1))
    rest_dirs = REST_DIRECTIONS.copy()
    # HumanML3D rests the collar->shoulder bones pointing down and the head forward; a BVH rest pose reads
    # better in a viewer with shoulders out to the sides and the head up (directions only; no effect on poses).
    rest_dirs[16], rest_dirs[17], rest_dirs[15] = (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    offsets = rest_dirs * lengths[:, None]
    heading = quat_to_matrix(Skeleton().root_rotation(j))  # world -> facing +Z, per frame
    for k, ch in enumerate(children):
        if len(ch) > 1:
            for c in ch:
                mean = np.einsum("tab,tb->a", heading, j[:, c] - j[:, k]) / t
                offsets[c] = mean / max(np.linalg.norm(mean), 1e-12) * lengths[c]
    glob = np.empty((t, n, 3, 3))
    rec = j.copy()  # reconstructed positions; bones aim from them so errors do not pile up along chains
    for k, ch in enumerate(children):
        parent = np.broadcast_to(np.eye(3), (t, 3, 3)) if PARENTS[k] < 0 else glob[:, PARENTS[k]]
        if not ch:
            glob[:, k] = parent
            continue
        glob[:, k] = aim_rotation(parent, offsets[ch], j[:, ch] - rec[:, k][:, None])
        for c in ch:
            rec[:, c] = rec[:, k] + np.einsum("tab,b->ta", glob[:, k], offsets[c])
    return offsets, glob


def _as_joints(data: np.ndarray) -> np.ndarray:
    arr = np.asarray(data)
    if arr.ndim == 2 and arr.shape[1] == 263:
        from trustmotion.motion.features import features_to_joints

        arr = np.asarray(features_to_joints(arr.astype(np.float64)))
    if arr.ndim != 3 or arr.shape[1:] != (22, 3):
        raise TrustmotionError(f"write_bvh: expected (T, 22, 3) joints or (T, 263) features, got {arr.shape}")
    if arr.shape[0] < 1 or not np.isfinite(arr).all():
        raise TrustmotionError("write_bvh: motion is empty or has NaN/infinite values")
    return arr.astype(np.float64)


_UNITS = {"m": 1.0, "cm": 100.0}


def write_bvh(
    joints_or_features: np.ndarray,
    path: str | Path,
    fps: float = 20.0,
    units: str = "m",
    rotation_order: str = "auto",
    overwrite: bool = False,
) -> Path:
    """Write a 22-joint motion ((T, 22, 3) metres or (T, 263) HumanML3D features) as a standard BVH.

    Y up, SMPL joint names, root with 6 channels (position then rotation), other joints 3 rotation
    channels, root OFFSET zero (so readers that add or replace agree), offsets from the motion's own
    median bone lengths in the rest pose of the HumanML3D skeleton (facing +Z, arms down). `units`: "m"
    (1 unit = 1 metre, Blender's default scale) or "cm" (game engines). `rotation_order` "auto" writes the
    root as YXZ (heading first) and the other joints as ZYX: their rotations swing bones that rest along
    ±Y, and with Y in the middle Euler angles stay far from gimbal lock (a knee bent 90° about X would
    lock ZXY). Any permutation of XYZ forces one order for every joint.
    """
    from trustmotion.motion.skeleton import JOINT_NAMES, PARENTS

    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(path)
    if units not in _UNITS:
        raise TrustmotionError(f"write_bvh: units must be one of {sorted(_UNITS)}, not {units!r}")
    if rotation_order == "auto":
        root_order, order = "YXZ", "ZYX"
    else:
        root_order = order = rotation_order.upper()
        if sorted(order) != ["X", "Y", "Z"]:
            raise TrustmotionError(
                f"write_bvh: rotation_order must be 'auto' or a permutation of XYZ, not {rotation_order!r}"
            )
    if not np.isfinite(fps) or fps <= 0:
        raise TrustmotionError(f"write_bvh: fps must be positive, got {fps!r}")
    joints = _as_joints(joints_or_features)
    scale = _UNITS[units]
    offsets, glob = solve_rotations(joints)
    n = len(PARENTS)
    local = np.empty_like(glob)
    local[:, 0] = glob[:, 0]
    for k in range(1, n):
        local[:, k] = np.swapaxes(glob[:, PARENTS[k]], 1, 2) @ glob[:, k]
    t = joints.shape[0]
    euler = np.empty((t, n, 3))
    euler[:, 0] = matrix_to_euler(local[:, 0], root_order)
    euler[:, 1:] = matrix_to_euler(local[:, 1:].reshape(-1, 3, 3), order).reshape(t, n - 1, 3)
    euler = np.degrees(np.unwrap(np.radians(euler), axis=0))  # continuous curves for interpolation

    offsets = offsets * scale
    offsets[0] = 0.0
    translations = np.broadcast_to(offsets, (t, n, 3)).copy()
    translations[:, 0] = joints[:, 0] * scale
    channels = [["Xposition", "Yposition", "Zposition", *(f"{a}rotation" for a in root_order)]] + [
        [f"{a}rotation" for a in order] for _ in range(1, n)]
    # an End Site half the joint's own bone length further along its rest direction
    end_sites = {k: offsets[k] * 0.5 for k in range(n) if k not in PARENTS}
    motion = Motion(list(JOINT_NAMES), list(PARENTS), offsets, channels, euler, [root_order] + [order] * (n - 1),
                    translations, forward_kinematics(list(PARENTS), translations, local)[0], float(fps), str(path),
                    end_sites)  # fmt: skip
    write_motion_bvh(motion, path, overwrite=overwrite)
    return path


def local_rotations(motion: Motion) -> np.ndarray:
    """(T, J, 3, 3) local rotation matrices of a clip from its Euler channels."""
    t, j = motion.rotations.shape[:2]
    out = np.empty((t, j, 3, 3))
    for k, order in enumerate(motion.rotation_orders):
        out[:, k] = euler_to_matrix(motion.rotations[:, k, : len(order)], order)
    return out


def global_rotations(motion: Motion) -> np.ndarray:
    """(T, J, 3, 3) global joint rotations of a clip (forward kinematics of its channels)."""
    return forward_kinematics(motion.parents, motion.translations, local_rotations(motion))[1]


def format_motion_bvh(motion: Motion) -> str:
    """BVH text of any clip in its own skeleton: names, OFFSETs, channels (in their order), End Sites, Euler
    angles and position channels as ``Motion`` holds them (position channels are the joint's local translation,
    which is how ``parse_bvh`` reads them back). Joints are written depth first, children in index order."""
    n = motion.n_joints
    children = [[c for c in range(n) if motion.parents[c] == k] for k in range(n)]
    roots = [k for k, p in enumerate(motion.parents) if p < 0]
    if len(roots) != 1:
        raise TrustmotionError(f"{motion.source}: a BVH has one root joint, this skeleton has {len(roots)}")
    lines = ["HIERARCHY"]
    cols: list[np.ndarray] = []

    def emit(k: int, depth: int) -> None:
        pad = "  " * depth
        off = motion.offsets[k]
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {motion.joint_names[k]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        lines.append(f"{pad}  CHANNELS {len(motion.channels[k])} {' '.join(motion.channels[k])}".rstrip())
        r = 0
        for c in motion.channels[k]:
            if c.endswith("position"):
                cols.append(motion.translations[:, k, _AXES[c[0]]])
            else:
                cols.append(motion.rotations[:, k, r])
                r += 1
        for c in children[k]:
            emit(c, depth + 1)
        if k in motion.end_sites:
            e = motion.end_sites[k]
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}",
                          f"{pad}  }}"])  # fmt: skip
        lines.append(f"{pad}}}")

    emit(roots[0], 0)
    lines += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {1.0 / motion.fps:.9g}"]
    frame = np.stack(cols, axis=1) if cols else np.zeros((motion.n_frames, 0))
    buf = io.StringIO()
    np.savetxt(buf, frame, fmt="%.6f", delimiter=" ")
    return "\n".join(lines) + "\n" + buf.getvalue()


def write_motion_bvh(motion: Motion, path: str | Path, overwrite: bool = False) -> Path:
    """Write a clip in its own skeleton (``format_motion_bvh``); an existing file is kept unless ``overwrite``."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(path)
    text = format_motion_bvh(motion)
    try:
        path.write_text(text)
    except OSError as e:
        raise TrustmotionError(f"{path}: cannot write BVH ({e.strerror or e})") from None
    return path


def resample_motion(motion: Motion, dst_fps: float = 20.0) -> Motion:
    """The clip at `dst_fps` (same duration, see motion.resample): three-axis rotations by slerp, translations
    linearly, positions by forward kinematics, so bones keep their length between source frames."""
    from scipy.spatial.transform import Rotation

    from trustmotion.motion.resample import resample, resample_quaternions

    if dst_fps == motion.fps:
        return motion
    t, j = motion.rotations.shape[:2]
    translations = resample(motion.translations, motion.fps, dst_fps)
    n = translations.shape[0]
    rotations = np.zeros((n, j, 3))
    local = np.empty((n, j, 3, 3))
    for order in set(motion.rotation_orders):  # joints sharing an order are converted in one batch
        ks = [k for k, o in enumerate(motion.rotation_orders) if o == order]
        if len(order) == 3:
            mats = euler_to_matrix(motion.rotations[:, ks].reshape(-1, 3), order)
            q = Rotation.from_matrix(mats).as_quat().reshape(t, len(ks), 4)
            mats = Rotation.from_quat(resample_quaternions(q, motion.fps, dst_fps).reshape(-1, 4)).as_matrix()
            rotations[:, ks] = matrix_to_euler(mats, order).reshape(n, len(ks), 3)
            local[:, ks] = mats.reshape(n, len(ks), 3, 3)
        else:  # zero to two rotation axes: angles interpolate linearly
            rotations[:, ks] = resample(motion.rotations[:, ks], motion.fps, dst_fps)
            local[:, ks] = euler_to_matrix(rotations[:, ks, : len(order)], order)
    positions, _ = forward_kinematics(motion.parents, translations, local)
    return Motion(motion.joint_names, motion.parents, motion.offsets, motion.channels, rotations,
                  motion.rotation_orders, translations, positions, float(dst_fps), motion.source,
                  motion.end_sites)  # fmt: skip
