"""``trainer bench``: training throughput beside the pure physics rate, measured in one run.

Figures, all in control steps per second over all characters of this process:
``full_loop`` (collection with the policy in the loop + the PPO update, as ``train`` runs),
``collection`` (the same without the update), ``env_only`` (``env.step`` with zero actions, no
policy), ``physics_only`` (``BatchSim.step`` alone on the same characters, threads and kind of
states: reference-initialised episodes of 1 s tracking the keys).

The physics-only and env-only figures come from short bursts between the training iterations
(the episodes put back after each), so both sides of the ratio see the same sittings of the
machine. ``compare_bench`` runs a candidate config and a baseline alternately in one process,
so both see the same sitting of the machine (its speed drifts by up to a third between
sittings).
"""

from __future__ import annotations

import os
import time
from dataclasses import replace

import numpy as np
import torch

from blender_addon.core.bench import DEMO_CLIP

from .config import TrainConfig, load_config
from .runner import Trainer, make_env, physics_threads

DEFAULT_CONFIG = os.path.join(os.path.dirname(__file__), "configs", "default.toml")


def _physics_steps(env, seconds: float) -> tuple[int, float]:
    """Character-steps and seconds inside ``BatchSim.step`` over at least ``seconds``."""
    steps, busy = 0, 0.0
    while busy < seconds:
        env._reset_envs(np.arange(env.num_envs))
        for _ in range(30):
            ctrl = env.base_ctrl()
            t0 = time.perf_counter()
            env.sim.step(ctrl)
            busy += time.perf_counter() - t0
            env.k += 1
            steps += 1
    return steps * env.num_envs, busy


def _env_steps(env, seconds: float) -> tuple[int, float]:
    """Character-steps and seconds of ``env.step`` with zero actions over ``seconds``."""
    zero = torch.zeros(env.num_envs, env.num_actions)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.step(zero)
        steps += 1
    return steps * env.num_envs, time.perf_counter() - t0


class _Bursts:
    """Physics-only and env-only bursts after every training iteration, so that all three
    rates see the same sittings of the machine (a burst measured once at the end drifted by a
    third between runs); the training episodes are put back after each burst."""

    def __init__(self, env, seconds_each: float):
        self.env, self.seconds = env, seconds_each
        self.physics, self.env_only = [0, 0.0], [0, 0.0]

    def __call__(self, _row=None) -> None:
        env = self.env
        state, stats = env.state_dict(), dict(env.stats)
        for total, measure in ((self.physics, _physics_steps), (self.env_only, _env_steps)):
            steps, seconds = measure(env, self.seconds)
            total[0] += steps
            total[1] += seconds
            env.load_state_dict(state)
            env.stats = dict(stats)


def run_bench(config: str | None = None, iterations: int = 4, num_envs: int = 0,
              seconds: float = 3.0) -> dict:
    cfg: TrainConfig = load_config(config or DEFAULT_CONFIG)
    if config is None or not os.path.exists(cfg.env.data):
        cfg = replace(cfg, env=replace(cfg.env, data=str(DEMO_CLIP), split="", clips=()))
    if num_envs:
        cfg = replace(cfg, env=replace(cfg.env, num_envs=num_envs))
    cfg = replace(cfg, run=replace(cfg.run, tensorboard=False))
    env = make_env(cfg)
    trainer = Trainer(env, cfg, None, quiet=True)
    trainer.learn(1)  # warm-up: allocations, first-touch memory
    bursts = _Bursts(env, seconds / iterations)
    rows = trainer.learn(iterations, on_iteration=bursts)[-iterations:]
    steps = sum(r["steps"] for r in rows)
    collect = sum(r["collect_s"] for r in rows)
    learn = sum(r["learn_s"] for r in rows)
    env_only = bursts.env_only[0] / bursts.env_only[1]
    physics = bursts.physics[0] / bursts.physics[1]
    full = steps / (collect + learn)
    env.close()
    return {
        "num_envs": cfg.env.num_envs, "physics_threads": physics_threads(cfg),
        "torch_threads": torch.get_num_threads(), "cpu_count": os.cpu_count(),
        "gomp_spincount": os.environ.get("GOMP_SPINCOUNT", "libgomp's default"),
        "batch_per_iteration": steps // iterations,
        "ppo": f"{cfg.ppo.num_learning_epochs} epochs x {cfg.ppo.num_mini_batches} minibatches",
        "full_loop_steps_per_s": round(full), "collection_steps_per_s": round(steps / collect),
        "env_only_steps_per_s": round(env_only), "physics_only_steps_per_s": round(physics),
        "full_loop_over_physics": round(full / physics, 3),
        "update_share_of_wall_time": round(learn / (collect + learn), 3),
        "steps_per_hour_millions": round(full * 3600 / 1e6, 2),
    }


RATES = ("full_loop_steps_per_s", "collection_steps_per_s", "env_only_steps_per_s",
         "physics_only_steps_per_s", "full_loop_over_physics", "update_share_of_wall_time")


def compare_bench(candidate: str | None, baseline: str | None, repeats: int = 2,
                  iterations: int = 4, num_envs: int = 0) -> dict:
    """``run_bench`` of ``baseline`` and ``candidate`` alternated ``repeats`` times: every
    run's figures and, per config, the mean of each rate."""
    runs: dict[str, list[dict]] = {"baseline": [], "candidate": []}
    for _ in range(repeats):
        for name, config in (("baseline", baseline), ("candidate", candidate)):
            runs[name].append(run_bench(config, iterations, num_envs))
    mean = {name: {k: round(float(np.mean([r[k] for r in rows])), 3) for k in RATES}
            for name, rows in runs.items()}
    configs = {"baseline": baseline or DEFAULT_CONFIG, "candidate": candidate or DEFAULT_CONFIG}
    return {"configs": configs, "runs": runs, "mean": mean}
