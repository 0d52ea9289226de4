"""One motion type: canonical poses at increasing times.

Sparse keys, a dense reference, a mocap clip and a simulated result are all a ``Motion``:
times (s), root positions, local rotations, the skeleton they are on, and, for keys, which
joints each pose sets. ``sample`` is the one interpolation of all of them (root linear,
rotations slerp); ``at_rate`` builds an evenly spaced one. No bpy, mujoco or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from .errors import UserError
from .retarget import rotation_error_deg
from .rotations import quat_slerp
from .skeleton import Skeleton


class KeyframeError(UserError):
    """Keys (or a motion) that cannot be in-betweened; the message says which and why."""


def sample_pose(times_s: np.ndarray, root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray,
                t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses at increasing ``times_s`` [N], read at times ``t_s`` [M] (clamped to their span):
    root positions [M, 3] (linear) and local rotations [M, J, 4] (slerp)."""
    times = np.asarray(times_s, dtype=np.float64)
    t = np.clip(np.asarray(t_s, dtype=np.float64), times[0], times[-1])
    if len(times) == 1:
        return (np.repeat(root_pos_m[:1], len(t), axis=0),
                np.repeat(local_quat_wxyz[:1], len(t), axis=0))
    nxt = np.clip(np.searchsorted(times, t, side="right"), 1, len(times) - 1)
    cur = nxt - 1
    w = np.clip((t - times[cur]) / (times[nxt] - times[cur]), 0.0, 1.0)
    root = root_pos_m[cur] * (1 - w)[:, None] + root_pos_m[nxt] * w[:, None]
    return root, quat_slerp(local_quat_wxyz[cur], local_quat_wxyz[nxt], w[:, None])


def root_on_skeleton(root_pos_m: np.ndarray, src: Skeleton, target: Skeleton) -> np.ndarray:
    """A root path [T, 3] for a character of other proportions: scaled with the leg length, its
    height measured above the planted ankle, so both characters' soles meet the floor at the
    same moments."""
    ratio = target.leg_length_m() / src.leg_length_m()
    root = root_pos_m * ratio
    root[:, 2] = target.ankle_height_m() + (root_pos_m[:, 2] - src.ankle_height_m()) * ratio
    return root


def _bad_poses(times_s: np.ndarray, root_pos_m: np.ndarray, quat: np.ndarray) -> list[int]:
    finite = (np.isfinite(times_s) & np.all(np.isfinite(root_pos_m), axis=1)
              & np.all(np.isfinite(quat), axis=(1, 2)))
    return np.flatnonzero(~finite).tolist()


@dataclass(frozen=True)
class Motion:
    """``times_s`` Shape [N], increasing; ``root_pos_m`` [N, 3]; ``local_quat_wxyz`` [N, J, 4];
    ``joint_set`` [N, J] bool or None: which joints each key sets (joint 0, the hips, with the
    root position), the rest filled in (``keyframes.partial_keys``); None: every pose sets
    every joint. Raises ``KeyframeError`` on fewer than 2 poses, arrays of other lengths than
    the times, NaN, times that do not increase, or zero-length rotations."""

    times_s: np.ndarray
    root_pos_m: np.ndarray
    local_quat_wxyz: np.ndarray
    skeleton: Skeleton
    joint_set: np.ndarray | None = None
    name: str = ""

    def __post_init__(self):
        t = np.asarray(self.times_s, dtype=np.float64)
        if t.ndim != 1 or len(t) < 2:
            raise KeyframeError(f"need at least 2 keys to in-between, got {t.size}")
        if len(self.root_pos_m) != len(t) or len(self.local_quat_wxyz) != len(t):
            raise KeyframeError(f"{len(t)} times but {len(self.root_pos_m)} root positions "
                                f"and {len(self.local_quat_wxyz)} poses")
        bad = _bad_poses(t, np.asarray(self.root_pos_m), np.asarray(self.local_quat_wxyz))
        if bad:
            raise KeyframeError(f"keys {bad[:20]} contain NaN or infinite values")
        gaps = np.diff(t)
        if np.any(gaps <= 0):
            i = int(np.argmax(gaps <= 0))
            raise KeyframeError(f"key times must increase: key {i + 1} at {t[i + 1]:.3f} s "
                                f"does not come after key {i} at {t[i]:.3f} s")
        if np.any(np.linalg.norm(self.local_quat_wxyz, axis=-1) < 1e-6):
            raise KeyframeError("keys contain zero-length rotations")
        object.__setattr__(self, "times_s", t)

    @classmethod
    def at_rate(cls, root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray, fps: float,
                skeleton: Skeleton, name: str = "", start_s: float = 0.0) -> Motion:
        """Poses every 1/``fps`` s from ``start_s``."""
        times = start_s + np.arange(len(root_pos_m)) / float(fps)
        return cls(times, root_pos_m, local_quat_wxyz, skeleton, name=name)

    @property
    def num_frames(self) -> int:
        return len(self.times_s)

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1] - self.times_s[0])

    @cached_property
    def even_fps(self) -> float | None:
        """The frame rate if the poses are evenly spaced, else None."""
        gaps = np.diff(self.times_s)
        even = np.allclose(gaps, gaps.mean(), rtol=1e-6, atol=1e-9)
        return float(1.0 / gaps.mean()) if even else None

    @property
    def fps(self) -> float:
        """The frame rate of an evenly spaced motion (raises ValueError otherwise)."""
        if self.even_fps is None:
            raise ValueError(f"{self.name or 'this motion'} is not evenly spaced: no frame rate")
        return self.even_fps

    @property
    def partial(self) -> bool:
        return self.joint_set is not None and not bool(np.all(self.joint_set))

    def intervals_s(self) -> np.ndarray:
        return np.diff(self.times_s)

    def window(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For times ``t_s`` [N]: index of the current pose, of the next, and the time to
        arrival at the next (s). Past the last pose the window stays on the last pair."""
        t = np.asarray(t_s, dtype=np.float64)
        nxt = np.clip(np.searchsorted(self.times_s, t, side="right"), 1, self.num_frames - 1)
        return nxt - 1, nxt, np.maximum(self.times_s[nxt] - t, 0.0)

    def sample(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Root positions [M, 3] (linear) and local rotations [M, J, 4] (slerp) at ``t_s``."""
        return sample_pose(self.times_s, self.root_pos_m, self.local_quat_wxyz, t_s)

    def resampled(self, fps: float) -> Motion:
        """Evenly spaced at ``fps`` from the first pose to the last (itself if it already is)."""
        if self.even_fps is not None and abs(self.even_fps - fps) < 1e-9:
            return self
        n = int(np.floor(self.duration_s * fps + 1e-6)) + 1
        root, rot = self.sample(self.times_s[0] + np.arange(n) / fps)
        return Motion.at_rate(root, rot, fps, self.skeleton, self.name, float(self.times_s[0]))

    def played_at(self, speed: float) -> Motion:
        """The motion played ``speed`` times as fast (0.5: half speed), resampled back to its
        own frame rate (root linear, rotations slerped); the joint set is dropped."""
        if speed <= 0 or not np.isfinite(speed):
            raise ValueError(f"a playback speed must be positive, not {speed}")
        fps = self.fps
        t0 = float(self.times_s[0])
        played = replace(self, times_s=t0 + (self.times_s - t0) / speed, joint_set=None)
        return played.resampled(fps)

    def cut(self, start: int = 0, stop: int | None = None) -> Motion:
        """Poses ``start:stop``, their times counted from the first of them."""
        sl = slice(start, stop)
        js = None if self.joint_set is None else self.joint_set[sl]
        return replace(self, times_s=self.times_s[sl] - self.times_s[start],
                       root_pos_m=self.root_pos_m[sl], local_quat_wxyz=self.local_quat_wxyz[sl],
                       joint_set=js)

    def bind_pose_frames(self, jump_deg: float = 45.0) -> int:
        """How many leading frames are no part of the motion: an exported bind pose (FBX
        exports often start with the T-pose), a frame some joint leaves by more than
        ``jump_deg`` for the next while the rest of the clip moves under a fifth of that."""
        q = self.local_quat_wxyz
        if len(q) < 8:
            return 0
        step_deg = rotation_error_deg(q[:-1], q[1:]).max(axis=1)  # [T-1] largest joint turn
        lead = 0
        for n in range(3):
            if step_deg[n] > jump_deg and np.median(step_deg[n + 1:]) < step_deg[n] / 5.0:
                lead = n + 1
        return lead

    def on_skeleton(self, target: Skeleton) -> Motion:
        """The same motion for a character of other proportions: rotations carry over, the
        root path as ``root_on_skeleton``."""
        return replace(self, root_pos_m=root_on_skeleton(self.root_pos_m, self.skeleton, target),
                       skeleton=target)


def without_bind_pose(clip: Motion) -> Motion:
    """The clip from its first frame of motion (``Motion.bind_pose_frames``)."""
    n = clip.bind_pose_frames()
    return clip if n == 0 else clip.cut(n)
