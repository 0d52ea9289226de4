"""Sparse keyframes: sampled from a clip or given at explicit times, validated, interpolated.

``Keyframes`` hold canonical poses at increasing times (keys, or a dense reference at every
frame). ``sample`` is the slerp/linear in-between the non-learned controller tracks and the
baseline policy sees, the same interpolation as a clip's (``clip.sample_pose``).
No bpy, mujoco or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .clip import CanonicalClip, root_on_skeleton, sample_pose
from .errors import UserError
from .rotations import quat_normalize
from .skeleton import Skeleton


class KeyframeError(UserError):
    """Keys that cannot be in-betweened; the message says which and why."""


@dataclass(frozen=True)
class Keyframes:
    """``times_s`` Shape [K]; ``root_pos_m`` [K, 3]; ``local_quat_wxyz`` [K, J, 4];
    ``joint_set`` [K, J] bool or None: which joints each key sets (joint 0, the hips, with the
    root position), the rest filled in by ``partial_keys``; None: every key sets every joint."""

    times_s: np.ndarray
    root_pos_m: np.ndarray
    local_quat_wxyz: np.ndarray
    skeleton: Skeleton
    joint_set: np.ndarray | None = None

    def __post_init__(self):
        t = np.asarray(self.times_s, dtype=np.float64)
        if t.ndim != 1 or len(t) < 2:
            raise KeyframeError(f"need at least 2 keys to in-between, got {t.size}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(self.root_pos_m))
                and np.all(np.isfinite(self.local_quat_wxyz))):
            bad = [i for i in range(len(t)) if not (np.isfinite(t[i])
                   and np.all(np.isfinite(self.root_pos_m[i]))
                   and np.all(np.isfinite(self.local_quat_wxyz[i])))]
            raise KeyframeError(f"keys {bad} contain NaN or infinite values")
        gaps = np.diff(t)
        if np.any(gaps <= 0):
            i = int(np.argmax(gaps <= 0))
            raise KeyframeError(f"key times must increase: key {i + 1} at {t[i + 1]:.3f} s "
                                f"does not come after key {i} at {t[i]:.3f} s")
        norms = np.linalg.norm(self.local_quat_wxyz, axis=-1)
        if np.any(norms < 1e-6):
            raise KeyframeError("keys contain zero-length rotations")

    @property
    def partial(self) -> bool:
        return self.joint_set is not None and not bool(np.all(self.joint_set))

    @property
    def count(self) -> int:
        return len(self.times_s)

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1] - self.times_s[0])

    def intervals_s(self) -> np.ndarray:
        return np.diff(self.times_s)

    def window(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For times ``t_s`` [N]: index of the current key, of the next key, and the time to
        arrival at the next key (s). Past the last key the window stays on the last pair."""
        t = np.asarray(t_s, dtype=np.float64)
        nxt = np.clip(np.searchsorted(self.times_s, t, side="right"), 1, self.count - 1)
        cur = nxt - 1
        return cur, nxt, np.maximum(self.times_s[nxt] - t, 0.0)

    def sample(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Root positions [N, 3] (linear) and local rotations [N, J, 4] (slerp) at ``t_s``."""
        return sample_pose(self.times_s, self.root_pos_m, self.local_quat_wxyz, t_s)

    def on_skeleton(self, target: Skeleton) -> Keyframes:
        """The same keys for a character of other proportions (``clip.root_on_skeleton``)."""
        return replace(self, root_pos_m=root_on_skeleton(self.root_pos_m, self.skeleton, target),
                       skeleton=target)


def partial_keys(times_s: np.ndarray, root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray,
                 skeleton: Skeleton, joint_set: np.ndarray) -> Keyframes:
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
    return Keyframes(t, root, rot, skeleton, mask)


def keys_every(clip: CanonicalClip, interval_s: float = 1.0) -> Keyframes:
    """Keys at 0, k, 2k, ... seconds (nearest frames) up to the clip's end."""
    if not np.isfinite(interval_s) or interval_s <= 0:
        raise KeyframeError(f"key interval must be a positive number of seconds, got {interval_s}")
    step = interval_s * clip.fps
    count = int(np.floor((clip.num_frames - 1) / step + 1e-3)) + 1
    frames = np.unique(np.round(np.arange(count) * step).astype(int))
    return keys_at_frames(clip, frames)


def keys_at_frames(clip: CanonicalClip, frames: np.ndarray) -> Keyframes:
    frames = np.asarray(frames, dtype=int)
    if np.any((frames < 0) | (frames >= clip.num_frames)):
        raise KeyframeError(f"key frames {frames.tolist()} fall outside the clip's "
                            f"{clip.num_frames} frames")
    return Keyframes(frames / clip.fps, clip.root_pos_m[frames].copy(),
                     quat_normalize(clip.local_quat_wxyz[frames]), clip.skeleton)


def keys_at_times(clip: CanonicalClip, times_s: np.ndarray) -> Keyframes:
    """Keys at explicit times (interpolated between the clip's frames)."""
    root, rot = clip.sample(np.asarray(times_s, dtype=np.float64))
    return Keyframes(np.asarray(times_s, dtype=np.float64), root, rot, clip.skeleton)
