"""Quaternion (w, x, y, z) and 6D-rotation helpers for numpy arrays and torch tensors.

Every function broadcasts over leading dimensions and returns the array type it was given
(torch in, torch out, differentiable). Rotations act on column vectors: ``qrot(q, v) = q v q*``
and ``quat_to_matrix(q) @ v`` agree. Written component-wise so one code path serves both libraries.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from trustmotion.errors import TrustmotionError

Array = Any  # np.ndarray or torch.Tensor

_AXES = {"X": 0, "Y": 1, "Z": 2}


def is_torch(x: Any) -> bool:
    return type(x).__module__.split(".")[0] == "torch"


def _as_like(x: Any, ref: Any) -> Any:
    """`x` converted to `ref`'s library (and, for torch, its dtype and device)."""
    if is_torch(ref):
        import torch

        if is_torch(x):
            return x
        return torch.as_tensor(np.asarray(x), dtype=ref.dtype, device=ref.device)
    if is_torch(x):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def _pair(a: Any, b: Any) -> tuple[Any, Any]:
    """Both operands in one library; torch wins so gradients keep flowing."""
    if is_torch(a) or is_torch(b):
        ref = a if is_torch(a) else b
        return _as_like(a, ref), _as_like(b, ref)
    return np.asarray(a, dtype=np.result_type(a, b, np.float32)), np.asarray(
        b, dtype=np.result_type(a, b, np.float32)
    )


def _stack(xs: list[Any], axis: int = -1) -> Any:
    if is_torch(xs[0]):
        import torch

        return torch.stack(xs, dim=axis)
    return np.stack(xs, axis=axis)


def _sqrt(x: Any) -> Any:
    return x.sqrt() if is_torch(x) else np.sqrt(x)


def _where(cond: Any, a: Any, b: Any) -> Any:
    if is_torch(cond):
        import torch

        return torch.where(cond, a, b)
    return np.where(cond, a, b)


def _split(q: Any) -> tuple[Any, Any, Any, Any]:
    return q[..., 0], q[..., 1], q[..., 2], q[..., 3]


def _check_last(x: Any, n: int, name: str) -> None:
    if x.shape[-1] != n:
        raise TrustmotionError(f"{name}: expected last dimension {n}, got shape {tuple(x.shape)}")


def cross(a: Array, b: Array) -> Array:
    """Cross product over the last axis (size 3), broadcasting."""
    a, b = _pair(a, b)
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return _stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx])


def dot(a: Array, b: Array) -> Array:
    """Dot product over the last axis, keeping it (size 1)."""
    a, b = _pair(a, b)
    return (a * b).sum(-1, keepdims=True) if not is_torch(a) else (a * b).sum(-1, keepdim=True)


def normalize(v: Array, eps: float = 1e-12) -> Array:
    """`v` scaled to unit length over the last axis (zero vectors stay zero)."""
    n = _sqrt(dot(v, v))
    return v / np.maximum(n, eps) if not is_torch(v) else v / n.clamp_min(eps)


def qnormalize(q: Array) -> Array:
    _check_last(q, 4, "qnormalize")
    return normalize(q)


def qidentity(shape: tuple[int, ...] = (), like: Any = None) -> Array:
    """Identity quaternions of the given leading shape, in `like`'s library (numpy float64 by default)."""
    q = np.zeros((*shape, 4))
    q[..., 0] = 1.0
    return q if like is None else _as_like(q, like)


def qmul(q: Array, r: Array) -> Array:
    """Hamilton product q * r (apply r first, then q)."""
    q, r = _pair(q, r)
    _check_last(q, 4, "qmul q")
    _check_last(r, 4, "qmul r")
    w1, x1, y1, z1 = _split(q)
    w2, x2, y2, z2 = _split(r)
    return _stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def qinv(q: Array) -> Array:
    """Inverse of a unit quaternion (its conjugate)."""
    _check_last(q, 4, "qinv")
    w, x, y, z = _split(q)
    return _stack([w, -x, -y, -z])


def qrot(q: Array, v: Array) -> Array:
    """Rotate 3-vectors `v` by unit quaternions `q` (broadcast over leading dims)."""
    q, v = _pair(q, v)
    _check_last(q, 4, "qrot q")
    _check_last(v, 3, "qrot v")
    u = q[..., 1:]
    w = q[..., :1]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def qbetween(a: Array, b: Array) -> Array:
    """Shortest-arc unit quaternion rotating direction `a` onto direction `b`.

    Opposite vectors get a half turn about an axis perpendicular to `a` (the plain
    half-way formula would divide by zero there).
    """
    a, b = _pair(a, b)
    _check_last(a, 3, "qbetween a")
    _check_last(b, 3, "qbetween b")
    a = normalize(a)
    b = normalize(b)
    c = dot(a, b)
    v = cross(a, b)
    w = 1.0 + c
    q = _cat_last(w, v)
    # Antiparallel: pick the axis a x e, with e the basis vector least aligned with a.
    ax = a.abs() if is_torch(a) else np.abs(a)
    use_x = (ax[..., 0:1] <= ax[..., 1:2]) & (ax[..., 0:1] <= ax[..., 2:3])
    ex = _as_like(np.array([1.0, 0.0, 0.0]), a) + 0 * a
    ez = _as_like(np.array([0.0, 0.0, 1.0]), a) + 0 * a
    axis = normalize(cross(a, _where(use_x, ex, ez)))
    half_turn = _cat_last(0 * w, axis)
    degenerate = w < 1e-9
    return qnormalize(_where(degenerate, half_turn, q))


def _cat_last(w: Any, v: Any) -> Any:
    if is_torch(w):
        import torch

        return torch.cat([w, v], dim=-1)
    return np.concatenate([w, v], axis=-1)


def quat_from_axis_angle(axis: Array, angle: Array) -> Array:
    """Quaternion rotating by `angle` (radians, shape (...)) about unit `axis` (..., 3)."""
    axis, angle = _pair(axis, angle)
    half = angle[..., None] * 0.5
    s = half.sin() if is_torch(half) else np.sin(half)
    c = half.cos() if is_torch(half) else np.cos(half)
    return _cat_last(c, normalize(axis) * s)


def quat_to_matrix(q: Array) -> Array:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices."""
    _check_last(q, 4, "quat_to_matrix")
    q = qnormalize(q)
    w, x, y, z = _split(q)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = [
        _stack([1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)]),
        _stack([2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)]),
        _stack([2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)]),
    ]
    return _stack(rows, axis=-2)


def matrix_to_quat(m: Array) -> Array:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions with w >= 0.

    Uses the numerically best of the four branches per element, selected with `where`
    so the torch path stays differentiable away from branch boundaries.
    """
    if m.shape[-2:] != (3, 3):
        raise TrustmotionError(f"matrix_to_quat: expected (..., 3, 3), got {tuple(m.shape)}")
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    trace = m00 + m11 + m22

    def safe_sqrt(x: Any) -> Any:
        return _sqrt(x.clamp_min(1e-12)) if is_torch(x) else _sqrt(np.maximum(x, 1e-12))

    s0 = safe_sqrt(1.0 + trace) * 2  # 4w
    s1 = safe_sqrt(1.0 + m00 - m11 - m22) * 2  # 4x
    s2 = safe_sqrt(1.0 - m00 + m11 - m22) * 2  # 4y
    s3 = safe_sqrt(1.0 - m00 - m11 + m22) * 2  # 4z
    cands = [
        _stack([0.25 * s0, (m21 - m12) / s0, (m02 - m20) / s0, (m10 - m01) / s0]),
        _stack([(m21 - m12) / s1, 0.25 * s1, (m01 + m10) / s1, (m02 + m20) / s1]),
        _stack([(m02 - m20) / s2, (m01 + m10) / s2, 0.25 * s2, (m12 + m21) / s2]),
        _stack([(m10 - m01) / s3, (m02 + m20) / s3, (m12 + m21) / s3, 0.25 * s3]),
    ]
    key = _stack([trace, m00, m11, m22])
    best = key.argmax(-1) if is_torch(key) else np.argmax(key, axis=-1)
    q = cands[3]
    for i in (2, 1, 0):
        q = _where((best == i)[..., None], cands[i], q)
    q = qnormalize(q)
    return _where(q[..., :1] < 0, -q, q)


def quat_to_cont6d(q: Array) -> Array:
    """6D rotation: the first two columns of the rotation matrix, concatenated (..., 6)."""
    m = quat_to_matrix(q)
    return _cat_last(m[..., :, 0], m[..., :, 1])


def matrix_to_cont6d(m: Array) -> Array:
    return _cat_last(m[..., :, 0], m[..., :, 1])


def cont6d_to_matrix(d6: Array) -> Array:
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt: x = col0, z = x cross col1, y = z cross x."""
    _check_last(d6, 6, "cont6d_to_matrix")
    x = normalize(d6[..., 0:3])
    z = normalize(cross(x, d6[..., 3:6]))
    y = cross(z, x)
    return _stack([x, y, z], axis=-1)


def cont6d_to_quat(d6: Array) -> Array:
    return matrix_to_quat(cont6d_to_matrix(d6))


def _parse_order(order: str) -> list[int]:
    up = order.upper()
    if len(up) != 3 or any(c not in _AXES for c in up) or len(set(up)) != 3:
        raise TrustmotionError(f"Euler order {order!r}: expected a permutation of 'XYZ' such as 'ZXY'")
    return [_AXES[c] for c in up]


def quat_from_euler(angles: Array, order: str = "XYZ", degrees: bool = False) -> Array:
    """Quaternion from Euler angles (..., 3): angles[..., i] turns about axis order[i].

    Composition follows the BVH channel convention: for order "ZXY" the rotation is
    Rz(a0) @ Rx(a1) @ Ry(a2) (intrinsic, applied to the vector right-to-left).
    """
    _check_last(angles, 3, "quat_from_euler angles")
    axes = _parse_order(order)
    if degrees:
        angles = angles * (np.pi / 180.0)
    if not is_torch(angles):
        angles = np.asarray(angles, dtype=np.result_type(angles, np.float32))
    q = None
    for i, ax in enumerate(axes):
        e = np.zeros(3)
        e[ax] = 1.0
        qi = quat_from_axis_angle(_as_like(e, angles) + 0 * angles, angles[..., i])
        q = qi if q is None else qmul(q, qi)
    return q


def quat_to_euler(q: Array, order: str = "XYZ", degrees: bool = False) -> Array:
    """Inverse of `quat_from_euler` for Tait-Bryan orders; middle angle in [-pi/2, pi/2]."""
    axes = _parse_order(order)
    i, j, k = axes
    # +1 for cyclic orders (XYZ, YZX, ZXY), -1 for the others.
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    m = quat_to_matrix(q)
    if is_torch(m):
        import torch

        asin, atan2 = torch.asin, torch.atan2
        mid = asin((s * m[..., i, k]).clamp(-1.0, 1.0))
    else:
        asin, atan2 = np.arcsin, np.arctan2
        mid = asin(np.clip(s * m[..., i, k], -1.0, 1.0))
    first = atan2(-s * m[..., j, k], m[..., k, k])
    last = atan2(-s * m[..., i, j], m[..., i, i])
    out = _stack([first, mid, last])
    return out * (180.0 / np.pi) if degrees else out


def quat_y(angle: Array) -> Array:
    """Rotation by `angle` (radians, shape (...)) about +Y, as (cos a/2, 0, sin a/2, 0)."""
    z = 0 * angle
    half = angle * 0.5
    c = half.cos() if is_torch(half) else np.cos(half)
    s = half.sin() if is_torch(half) else np.sin(half)
    return _stack([c, z, s, z])
