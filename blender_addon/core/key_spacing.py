"""Key spacing: which keys are closer or farther apart than a model was trained for.

The panel shows it, and a run warns with it. No bpy, mujoco or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_INTERVAL_S = (1.0, 1.0)  # what the key tracker and the keys-only policy are built for


@dataclass(frozen=True)
class KeySpacing:
    count: int
    first: float
    last: float
    mean_interval_s: float
    off_frames: tuple[float, ...]
    """Frames of the keys ending an interval outside the supported spacing."""
    supported_s: tuple[float, float]
    trained: str = "policy"
    """What was trained for ``supported_s`` (named in the warning)."""

    def warning(self) -> str:
        if not self.off_frames:
            return ""
        lo, hi = self.supported_s
        want = f"{lo:g} s" if lo == hi else f"{lo:g}–{hi:g} s"
        frames = ", ".join(f"{f:g}" for f in self.off_frames[:8])
        more = f" and {len(self.off_frames) - 8} more" if len(self.off_frames) > 8 else ""
        return f"key spacing differs from the {self.trained}'s {want} at frames {frames}{more}"


def key_spacing(frames: np.ndarray, fps: float, supported_s: tuple[float, float] | None = None,
                trained: str = "policy") -> KeySpacing:
    """Count, range and mean interval of the keys; keys whose interval from the previous key is
    off the supported spacing by more than half a frame."""
    f = np.asarray(frames, dtype=np.float64)
    lo, hi = supported_s or DEFAULT_INTERVAL_S
    if len(f) == 0:
        return KeySpacing(0, 0.0, 0.0, 0.0, (), (lo, hi), trained)
    gaps = np.diff(f) / fps
    tol = 0.5 / fps
    off = tuple(float(x) for x in f[1:][(gaps < lo - tol) | (gaps > hi + tol)])
    mean = float(gaps.mean()) if len(gaps) else 0.0
    return KeySpacing(len(f), float(f[0]), float(f[-1]), mean, off, (lo, hi), trained)
