"""Issue 3's floor: a tiny real training run improves on its own untrained policy."""

from __future__ import annotations

import numpy as np
import torch
from trainer_helpers import train_tiny


def test_a_tiny_run_lengthens_episodes_and_raises_the_reward(tmp_path):
    # fixed seed, one real 9 s walk (tiny.toml), 16 characters, one thread: deterministic.
    # The tracking observation and the summed reward learn fastest here (docs/results.md);
    # with the product reward the low-reward termination caps every episode near 1 s.
    torch.set_num_threads(1)
    _, history = train_tiny(tmp_path / "run", 60, env={"observation": "tracking",
                                                       "reward": "sum", "threads": 1})
    episode = np.array([r["mean_episode_s"] for r in history])
    reward = np.array([r["mean_step_reward"] for r in history])
    # first 10 iterations: the untrained policy (its std 0.05 around the reference)
    assert episode[-10:].mean() > 1.15 * episode[:10].mean()
    assert reward[-10:].mean() > reward[:10].mean()
