"""Blender's rotation modes <-> quaternions (w, x, y, z), batched, with continuity for writing.

Blender's Euler mode 'XYZ' rotates about X first, then Y, then Z, about the parent's axes, so
``R = Rz @ Ry @ Rx``: the intrinsic sequence is the mode reversed ("ZYX"), with the values still
stored per axis (x, y, z). Axis-angle is stored as (angle, x, y, z) with any axis length.
Pure NumPy, no bpy: tested against ``mathutils`` in tests/blender.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.rotations import (
    axis_angle_from_quat,
    euler_from_quat,
    quat_from_axis_angle,
    quat_from_euler,
    quat_normalize,
)  # fmt: skip

EULER_MODES = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
ROTATION_MODES = ("QUATERNION", "AXIS_ANGLE") + EULER_MODES
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def rotation_property(mode: str) -> str:
    """The pose-bone property that holds the rotation in ``mode``."""
    if mode == "QUATERNION":
        return "rotation_quaternion"
    if mode == "AXIS_ANGLE":
        return "rotation_axis_angle"
    if mode in EULER_MODES:
        return "rotation_euler"
    raise ValueError(f"unknown rotation mode {mode!r}; Blender's are {', '.join(ROTATION_MODES)}")


def channel_count(mode: str) -> int:
    return 3 if rotation_property(mode) == "rotation_euler" else 4


def quat_from_channels(mode: str, values: np.ndarray) -> np.ndarray:
    """Stored rotation values ``[..., 3 | 4]`` in ``mode`` -> unit quaternions ``[..., 4]``."""
    v = np.asarray(values, dtype=np.float64)
    if mode == "QUATERNION":
        return quat_normalize(v)
    if mode == "AXIS_ANGLE":
        axis = v[..., 1:]
        norm = np.linalg.norm(axis, axis=-1, keepdims=True)
        unit = np.where(norm > 1e-12, axis / np.maximum(norm, 1e-12), np.array([0.0, 1.0, 0.0]))
        return quat_normalize(quat_from_axis_angle(unit * v[..., :1]))
    rotation_property(mode)  # validates the mode
    order = mode[::-1]
    angles = np.stack([v[..., _AXIS[a]] for a in order], axis=-1)
    return quat_normalize(quat_from_euler(angles, order))


def channels_from_quat(mode: str, q_wxyz: np.ndarray) -> np.ndarray:
    """Unit quaternions ``[T, 4]`` (a time series) -> stored values ``[T, 3 | 4]`` in ``mode``,
    continuous in time: quaternion signs kept in one hemisphere, Euler angles unwrapped to the
    equivalent triple nearest the previous frame (as Blender's ``to_euler(order, compat)``)."""
    q = quat_normalize(q_wxyz)
    if mode == "QUATERNION":
        return _continuous_quat(q)
    if mode == "AXIS_ANGLE":
        return _continuous_axis_angle(q)
    rotation_property(mode)
    order = mode[::-1]
    angles = euler_from_quat(q, order)  # about order[0], order[1], order[2]
    angles = _continuous_euler(angles)
    out = np.empty_like(angles)
    for i, a in enumerate(order):
        out[..., _AXIS[a]] = angles[..., i]
    return out


def _continuous_quat(q: np.ndarray) -> np.ndarray:
    out = q.copy()
    for t in range(1, len(out)):
        if np.dot(out[t], out[t - 1]) < 0.0:
            out[t] = -out[t]
    return out


def _continuous_axis_angle(q: np.ndarray) -> np.ndarray:
    """(angle, axis) per frame; each frame takes (a + 2πk, n) or (-a + 2πk, -n), whichever is
    closest to the previous frame, so the angle may run past 2π but never jumps."""
    rv = axis_angle_from_quat(q)
    angle = np.linalg.norm(rv, axis=-1)
    axis = rv / np.maximum(angle, 1e-12)[:, None]
    defined = np.flatnonzero(angle > 1e-9)
    if defined.size == 0:
        axis[:] = (0.0, 1.0, 0.0)
    else:  # no rotation: any axis; take the nearest frame's so the curve does not jump
        last = defined[0]
        for t in range(len(axis)):
            if angle[t] > 1e-9:
                last = t
            else:
                axis[t] = axis[last]
    out = np.concatenate([angle[:, None], axis], axis=-1)
    for t in range(1, len(out)):
        prev = out[t - 1]
        best, cost = None, np.inf
        for sign in (1.0, -1.0):
            a = _unwrap_near(np.array(sign * angle[t]), prev[0])
            cand = np.concatenate([[a], sign * axis[t]])
            c = abs(a - prev[0]) + np.abs(cand[1:] - prev[1:]).sum()
            if c < cost:
                best, cost = cand, c
        out[t] = best
    return out


def _unwrap_near(a: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return a + 2.0 * np.pi * np.round((ref - a) / (2.0 * np.pi))


def _continuous_euler(angles: np.ndarray) -> np.ndarray:
    """Per frame, choose between (a, b, c) and its twin (a + pi, pi - b, c + pi), each angle
    shifted by whole turns, the one closest to the previous frame.

    Sequential by nature, so on Python floats: NumPy's per-call cost on 3-vectors made this
    loop the slowest part of writing keys (about 0.1 s of a 10 s clip's bake)."""
    rows = angles.tolist()
    turn = 2.0 * math.pi
    prev = rows[0]
    for t in range(1, len(rows)):
        x, y, z = rows[t]
        best, best_cost = None, math.inf
        for cand in ((x, y, z), (x + math.pi, math.pi - y, z + math.pi)):
            u = [c + turn * round((p - c) / turn) for c, p in zip(cand, prev)]
            cost = abs(u[0] - prev[0]) + abs(u[1] - prev[1]) + abs(u[2] - prev[2])
            if cost < best_cost:  # ties keep the first (the plain angles)
                best, best_cost = u, cost
        rows[t] = prev = best
    return np.array(rows, dtype=angles.dtype).reshape(angles.shape)
