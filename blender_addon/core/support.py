"""Stretches of a bake where the body is not on its own feet, though it did not fall.

A fall detector sees a body on the floor. It does not see a body carried by the assist (the
pelvis held up by the wrench, the legs doing nothing) or one leaning like a plank; reports name
those stretches too. No bpy, mujoco or torch here.
"""

from __future__ import annotations

import numpy as np

from .kinematics import forward_kinematics
from .rotations import quat_rotate
from .skeleton import JOINT_INDEX

CARRIED_BW = 0.5  # the assist holding half the body's weight or more ...
TILTED_DEG = 45.0  # ... or the chest leaning further than this from upright ...
MIN_STRETCH_S = 0.3  # ... for this long at least


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) indices, the end exclusive, of each run of True in ``mask`` [T]."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(int)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def stretches(mask: np.ndarray, hz: float,
              min_s: float = MIN_STRETCH_S) -> list[tuple[float, float]]:
    """(start, end) seconds of the runs of True in ``mask`` [T] (one value per 1/hz) that last
    at least ``min_s``."""
    out = []
    for a, b in true_runs(mask):
        if (b - a) / hz >= min_s - 1e-9:
            out.append((round(a / hz, 3), round(b / hz, 3)))
    return out


def chest_tilt_deg(skeleton, root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray) -> np.ndarray:
    """Shape [T]: the chest's up axis from the world's, degrees."""
    rot, _ = forward_kinematics(skeleton, root_pos_m, local_quat_wxyz)
    up = quat_rotate(rot[:, JOINT_INDEX["Chest"]], np.array([0.0, 0.0, 1.0]))
    return np.degrees(np.arccos(np.clip(up[:, 2], -1.0, 1.0)))


def unsupported(assist_bw: np.ndarray, tilt_deg: np.ndarray, hz: float) -> dict:
    """The carried and the tilted stretches (seconds), for the report."""
    return {"carried_by_assist_s": stretches(np.asarray(assist_bw) > CARRIED_BW, hz),
            "trunk_tilted_s": stretches(np.asarray(tilt_deg) > TILTED_DEG, hz)}
