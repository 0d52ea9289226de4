"""Deterministic rollouts of an actor in the training environment (no learning): the figures
a training run is judged by, on fixed episode starts (the environment's seed)."""

from __future__ import annotations

import numpy as np
import torch

from .env import CONTROL_HZ, InbetweenEnv


@torch.inference_mode()
def rollout_stats(env: InbetweenEnv, actor, steps: int) -> dict:
    """Run ``actor``'s mean action for ``steps`` control steps on every environment. Episodes
    still running at the end count with their length so far."""
    actor.eval()
    obs = env.get_observations()
    n = env.num_envs
    length = np.zeros(n)
    lengths, rewards = [], []
    for _ in range(steps):
        obs, reward, done, _ = env.step(actor(obs))
        rewards.append(reward.numpy())
        length += 1
        ended = done.numpy() > 0
        lengths.extend(length[ended].tolist())
        length[ended] = 0
    lengths.extend(length[length > 0].tolist())
    stats = env.take_stats()
    return {"mean_episode_s": float(np.mean(lengths)) / CONTROL_HZ,
            "mean_step_reward": float(np.mean(rewards)),
            "fall_rate": stats["falls"] / max(stats["episodes"], 1),
            "episodes": stats["episodes"]}
