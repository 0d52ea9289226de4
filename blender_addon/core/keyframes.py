"""Sparse keys picked from a clip, or keys that set only some joints, as a ``Motion``.

Keys are a ``motion.Motion`` like every other motion: ``Motion.sample`` is the slerp/linear
in-between the key tracker follows and the baseline policy sees. No bpy, mujoco or torch here.
"""

from __future__ import annotations

import numpy as np

from .motion import KeyframeError, Motion, sample_pose
from .rotations import quat_normalize
from .skeleton import Skeleton

__all__ = ["KeyframeError", "keys_at_frames", "keys_at_times", "keys_every", "partial_keys"]


def partial_keys(times_s: np.ndarray, root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray,
                 skeleton: Skeleton, joint_set: np.ndarray) -> Motion:
    """Keys that set only some joints (``joint_set`` [K, J]); every joint a key leaves unset
    takes the slerp (the root: linear) between the nearest keys before and after that set it,
    or the nearest one's value past the first or last; a joint no key sets keeps the values
    given. The result carries ``joint_set``, so costs and reports can tell set from filled."""
    t = np.asarray(times_s, dtype=np.float64)
    root = np.array(root_pos_m, dtype=np.float64, copy=True)
    rot = quat_normalize(np.array(local_quat_wxyz, dtype=np.float64, copy=True))
    mask = np.asarray(joint_set, dtype=bool)
    if mask.shape != rot.shape[:2]:
        raise KeyframeError(f"joint_set has shape {mask.shape}, the keys {rot.shape[:2]}")
    for j in range(mask.shape[1]):
        have, unset = mask[:, j], ~mask[:, j]
        if not have.any() or not unset.any():
            continue
        r, q = sample_pose(t[have], root[have], rot[have][:, [j]], t[unset])
        rot[unset, j] = q[:, 0]
        if j == 0:
            root[unset] = r
    return Motion(t, root, rot, skeleton, mask)


def keys_every(clip: Motion, interval_s: float = 1.0) -> Motion:
    """Keys at 0, k, 2k, ... seconds (nearest frames) up to the clip's end."""
    if not np.isfinite(interval_s) or interval_s <= 0:
        raise KeyframeError(f"key interval must be a positive number of seconds, got {interval_s}")
    step = interval_s * clip.fps
    count = int(np.floor((clip.num_frames - 1) / step + 1e-3)) + 1
    frames = np.unique(np.round(np.arange(count) * step).astype(int))
    return keys_at_frames(clip, frames)


def keys_at_frames(clip: Motion, frames: np.ndarray) -> Motion:
    frames = np.asarray(frames, dtype=int)
    if np.any((frames < 0) | (frames >= clip.num_frames)):
        raise KeyframeError(f"key frames {frames.tolist()} fall outside the clip's "
                            f"{clip.num_frames} frames")
    return Motion(clip.times_s[frames], clip.root_pos_m[frames].copy(),
                  quat_normalize(clip.local_quat_wxyz[frames]), clip.skeleton)


def keys_at_times(clip: Motion, times_s: np.ndarray) -> Motion:
    """Keys at explicit times (interpolated between the clip's frames)."""
    root, rot = clip.sample(np.asarray(times_s, dtype=np.float64))
    return Motion(np.asarray(times_s, dtype=np.float64), root, rot, clip.skeleton)
