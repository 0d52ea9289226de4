"""Batched rotation maths on NumPy arrays: quaternions are ``[..., 4]`` in w, x, y, z order.

Pure NumPy (works on 1.26 and 2.x); no bpy, mujoco, torch or scipy. Euler sequences are
*intrinsic* and written in upper case, as BVH channel orders are ("ZXY" = rotate about Z, then
the new X, then the newest Y, i.e. ``R = Rz @ Rx @ Ry``).
"""

from __future__ import annotations

import numpy as np

_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}
_EPS = 1e-12


def sum_last(a: np.ndarray) -> np.ndarray:
    """``np.sum(a, axis=-1)`` over a short last axis (3 or 4 here), added left to right as
    NumPy's reduction adds it, so the same bits, without its per-row reduction loop: about 10x
    faster on the training loop's [64, 22, 4] arrays."""
    a = np.asarray(a)
    if a.shape[-1] < 2:
        return np.sum(a, axis=-1)
    out = a[..., 0] + a[..., 1]
    for i in range(2, a.shape[-1]):
        out += a[..., i]
    return out


def norm_last(a: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(a, axis=-1)`` the same way as ``sum_last``."""
    a = np.asarray(a)
    return np.sqrt(sum_last(a * a))


def quat_normalize(q_wxyz: np.ndarray) -> np.ndarray:
    """Unit quaternions with a non-negative w (one canonical sign per rotation)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    q = q / np.maximum(norm_last(q)[..., None], _EPS)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_identity(shape: tuple[int, ...] = ()) -> np.ndarray:
    q = np.zeros(shape + (4,))
    q[..., 0] = 1.0
    return q


def quat_mul(a_wxyz: np.ndarray, b_wxyz: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply b first, then a)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a_wxyz, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b_wxyz, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q_wxyz: np.ndarray) -> np.ndarray:
    q = np.array(q_wxyz, dtype=np.float64, copy=True)
    q[..., 1:] *= -1.0
    return q


def quat_rotate(q_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v [..., 3]`` by unit quaternions ``q [..., 4]`` (broadcasting)."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` over the last axis (length 3, broadcasting), without its axis juggling: on
    the engine's small per-step arrays np.cross takes a third of a policy bake's time."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def quat_from_axis_angle(rotvec: np.ndarray) -> np.ndarray:
    """Axis-angle vectors ``[..., 3]`` (radians, angle = norm) to quaternions."""
    r = np.asarray(rotvec, dtype=np.float64)
    angle = norm_last(r)[..., None]
    half = 0.5 * angle
    # sin(x/2)/x, with its Taylor series near 0 to stay exact for tiny angles
    k = np.where(angle > 1e-8, np.sin(half) / np.maximum(angle, _EPS), 0.5 - angle**2 / 48.0)
    return np.concatenate([np.cos(half), r * k], axis=-1)


def axis_angle_from_quat(q_wxyz: np.ndarray) -> np.ndarray:
    """Quaternions to axis-angle vectors with angle in [0, pi] (the shortest rotation)."""
    q = quat_normalize(q_wxyz)
    w = np.clip(q[..., :1], -1.0, 1.0)
    s = norm_last(q[..., 1:])[..., None]
    angle = 2.0 * np.arctan2(s, w)
    k = np.where(s > 1e-8, angle / np.maximum(s, _EPS), 2.0 + s**2 / 3.0)
    return q[..., 1:] * k


def matrix_from_quat(q_wxyz: np.ndarray) -> np.ndarray:
    q = quat_normalize(q_wxyz)
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` to quaternions (Shepperd's method, robust near 180°)."""
    m = np.asarray(m, dtype=np.float64)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    choice = np.argmax(np.concatenate([tr[:, None], diag], axis=1), axis=1)
    q = np.empty((m.shape[0], 4))
    # w is largest
    s = np.sqrt(np.maximum(1.0 + tr, _EPS)) * 2.0
    qw = np.stack([0.25 * s, (m[:, 2, 1] - m[:, 1, 2]) / s, (m[:, 0, 2] - m[:, 2, 0]) / s,
                   (m[:, 1, 0] - m[:, 0, 1]) / s], axis=1)
    s = np.sqrt(np.maximum(1.0 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2], _EPS)) * 2.0
    qx = np.stack([(m[:, 2, 1] - m[:, 1, 2]) / s, 0.25 * s, (m[:, 0, 1] + m[:, 1, 0]) / s,
                   (m[:, 0, 2] + m[:, 2, 0]) / s], axis=1)
    s = np.sqrt(np.maximum(1.0 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2], _EPS)) * 2.0
    qy = np.stack([(m[:, 0, 2] - m[:, 2, 0]) / s, (m[:, 0, 1] + m[:, 1, 0]) / s, 0.25 * s,
                   (m[:, 1, 2] + m[:, 2, 1]) / s], axis=1)
    s = np.sqrt(np.maximum(1.0 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2], _EPS)) * 2.0
    qz = np.stack([(m[:, 1, 0] - m[:, 0, 1]) / s, (m[:, 0, 2] + m[:, 2, 0]) / s,
                   (m[:, 1, 2] + m[:, 2, 1]) / s, 0.25 * s], axis=1)
    for idx, cand in enumerate((qw, qx, qy, qz)):
        sel = choice == idx
        q[sel] = cand[sel]
    return quat_normalize(q.reshape(shape + (4,)))


def _axis_quat(axis: str, angle_rad: np.ndarray) -> np.ndarray:
    angle_rad = np.asarray(angle_rad, dtype=np.float64)
    q = np.zeros(angle_rad.shape + (4,))
    q[..., 0] = np.cos(0.5 * angle_rad)
    q[..., 1 + _AXIS_INDEX[axis]] = np.sin(0.5 * angle_rad)
    return q


def _check_order(order: str) -> str:
    order = order.upper()
    if len(order) != 3 or set(order) != {"X", "Y", "Z"}:
        raise ValueError(f"Euler order must be a permutation of 'XYZ', got {order!r}")
    return order


def quat_from_euler(angles_rad: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles ``[..., 3]`` (radians, in the order given) to quaternions."""
    order = _check_order(order)
    a = np.asarray(angles_rad, dtype=np.float64)
    q = _axis_quat(order[0], a[..., 0])
    q = quat_mul(q, _axis_quat(order[1], a[..., 1]))
    return quat_mul(q, _axis_quat(order[2], a[..., 2]))


def euler_from_quat(q_wxyz: np.ndarray, order: str) -> np.ndarray:
    """Quaternions to intrinsic Euler angles (radians) so that ``R = R_a @ R_b @ R_c``."""
    order = _check_order(order)
    i, j, k = (_AXIS_INDEX[c] for c in order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    m = matrix_from_quat(q_wxyz)
    b = np.arcsin(np.clip(sign * m[..., i, k], -1.0, 1.0))
    a = np.arctan2(-sign * m[..., j, k], m[..., k, k])
    c = np.arctan2(-sign * m[..., i, j], m[..., i, i])
    # gimbal lock: the middle angle is ±90°, so only a ± c is defined; put it all in a
    # |cos b| from the other two entries of that row: exact where 1 - sin b loses digits
    locked = np.hypot(m[..., i, i], m[..., i, j]) < 1e-9
    if np.any(locked):
        a_l = np.arctan2(sign * m[..., k, j], m[..., j, j])
        a = np.where(locked, a_l, a)
        c = np.where(locked, 0.0, c)
    return np.stack([a, b, c], axis=-1)


def quat_slerp(a_wxyz: np.ndarray, b_wxyz: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation from a (t=0) to b (t=1) along the shorter arc; t broadcasts."""
    a = quat_normalize(a_wxyz)
    b = quat_normalize(b_wxyz)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = sum_last(a * b)[..., None]
    b = np.where(dot < 0.0, -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-6
    wa = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / np.where(near, 1.0, sin_theta))
    wb = np.where(near, t, np.sin(t * theta) / np.where(near, 1.0, sin_theta))
    return quat_normalize(wa * a + wb * b)


def quat_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Shortest rotation taking direction u to direction v (``[..., 3]`` each)."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u = u / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), _EPS)
    v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), _EPS)
    w = 1.0 + np.sum(u * v, axis=-1, keepdims=True)
    axis = np.cross(u, v)
    # opposite vectors: any axis perpendicular to u
    opposite = w[..., 0] < 1e-9
    if np.any(opposite):
        alt = np.cross(u, np.array([1.0, 0.0, 0.0]))
        small = np.linalg.norm(alt, axis=-1, keepdims=True) < 1e-6
        alt = np.where(small, np.cross(u, np.array([0.0, 1.0, 0.0])), alt)
        axis = np.where(opposite[..., None], alt, axis)
        w = np.where(opposite[..., None], 0.0, w)
    return quat_normalize(np.concatenate([w, axis], axis=-1))


_FORWARD = np.array([1.0, 0.0, 0.0])


def heading_angle(q_wxyz: np.ndarray) -> np.ndarray:
    """Yaw (radians, about +Z) of the rotated forward axis (+X) projected on the ground."""
    f = quat_rotate(q_wxyz, np.broadcast_to(_FORWARD, np.shape(q_wxyz)[:-1] + (3,)))
    return np.arctan2(f[..., 1], f[..., 0])


def quat_from_yaw(yaw_rad: np.ndarray) -> np.ndarray:
    return _axis_quat("Z", yaw_rad)


# Rotations about Z alone, with the products of the quaternion's zero x and y left out: the
# same bits as the general functions (up to the sign of a zero), at a third of the work. Every
# training step turns each body of every character into its facing frame.
def _yaw_wz(yaw_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    half = 0.5 * np.asarray(yaw_rad, dtype=np.float64)
    return np.cos(half), np.sin(half)


def yaw_rotate(yaw_rad: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``quat_rotate(quat_from_yaw(yaw_rad), v)``; ``yaw_rad`` broadcasts against
    ``v[..., 0]``."""
    w, z = _yaw_wz(yaw_rad)
    v = np.asarray(v, dtype=np.float64)
    vx, vy = v[..., 0], v[..., 1]
    t0, t1 = -2.0 * (z * vy), 2.0 * (z * vx)
    out = np.empty(np.broadcast_shapes(w.shape, vx.shape) + (3,))
    out[..., 0] = (vx + w * t0) - z * t1
    out[..., 1] = (vy + w * t1) + z * t0
    out[..., 2] = v[..., 2]
    return out


def yaw_mul(yaw_rad: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """``quat_mul(quat_from_yaw(yaw_rad), q_wxyz)``; ``yaw_rad`` broadcasts against
    ``q_wxyz[..., 0]``."""
    w, z = _yaw_wz(yaw_rad)
    q = np.asarray(q_wxyz, dtype=np.float64)
    bw, bx, by, bz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(np.broadcast_shapes(w.shape, bw.shape) + (4,))
    out[..., 0] = w * bw - z * bz
    out[..., 1] = w * bx - z * by
    out[..., 2] = w * by + z * bx
    out[..., 3] = w * bz + z * bw
    return out


def wrap_angle(angle_rad: np.ndarray) -> np.ndarray:
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi


def quat_angle(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation angle in [0, pi] of each quaternion."""
    return np.linalg.norm(axis_angle_from_quat(q_wxyz), axis=-1)
