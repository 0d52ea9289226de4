"""Episode starts: clip and time drawn uniformly over frames, mixed with a draw weighted towards
the 1 s segments where episodes started and then failed recently (a running failure rate).
No torch or mujoco here.
"""

from __future__ import annotations

import numpy as np

SEGMENT_FRAMES = 30
EMA = 0.1  # weight of the newest outcome in a segment's failure rate


class StartSampler:
    def __init__(self, lengths: np.ndarray, failure_weight: float):
        self.lengths = np.asarray(lengths)
        clip, first, size = [], [], []
        for c, n in enumerate(self.lengths):
            for f in range(0, int(n) - 1, SEGMENT_FRAMES):
                clip.append(c)
                first.append(f)
                size.append(min(SEGMENT_FRAMES, int(n) - 1 - f))
        self.seg_clip = np.array(clip)
        self.seg_first = np.array(first)
        self.seg_size = np.array(size, dtype=np.float64)
        self.failure_weight = float(failure_weight)
        self.fail_rate = np.full(len(clip), 0.5)

    def sample(self, rng: np.random.Generator, n: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``n`` starts: clip index, frame within the clip, segment index."""
        uniform = self.seg_size / self.seg_size.sum()
        p = uniform
        if self.failure_weight > 0:
            failing = self.seg_size * (self.fail_rate + 1e-3)
            p = (1 - self.failure_weight) * uniform + self.failure_weight * failing / failing.sum()
        seg = rng.choice(len(p), size=n, p=p)
        frame = self.seg_first[seg] + np.floor(rng.random(n) * self.seg_size[seg]).astype(int)
        return self.seg_clip[seg], frame, seg

    def record(self, seg: np.ndarray, failed: np.ndarray) -> None:
        for s, f in zip(np.asarray(seg), np.asarray(failed, dtype=np.float64)):
            self.fail_rate[s] += EMA * (f - self.fail_rate[s])

    def state_dict(self) -> dict:
        return {"fail_rate": self.fail_rate.tolist()}

    def load_state_dict(self, state: dict) -> None:
        rate = np.asarray(state["fail_rate"], dtype=np.float64)
        if rate.shape == self.fail_rate.shape:  # other data: keep the fresh rates
            self.fail_rate = rate
