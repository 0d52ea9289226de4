"""Speed figures of the core (printed by ``python -m blender_addon bench``); no bpy or torch."""

from __future__ import annotations

import time

import numpy as np

from .defaults import ASSETS, default_humanoid
from .kinematics import pose_to_qpos, standing_pose
from .sim import BatchSim

DEMO_CLIP = ASSETS / "clips" / "dataset-2_walk_elderly_004.bvh"


def _standing(sim: BatchSim) -> tuple[np.ndarray, np.ndarray]:
    root, rot = standing_pose(sim.humanoid.skeleton)
    return pose_to_qpos(sim.layout, root, rot)[0], sim.actuators.ctrl_from_pose(rot)[0]


def control_rate(n: int, threads: int, seconds: float, trials: int = 3) -> float:
    """Control steps per second (all characters together) of batched stepping; the best of
    ``trials`` runs, since this 2-core machine's figures vary by ±20 % run to run."""
    return max(_control_rate_once(n, threads, seconds / trials) for _ in range(trials))


def _control_rate_once(n: int, threads: int, seconds: float) -> float:
    sim = BatchSim(default_humanoid(), n, threads=threads)
    try:
        qpos, ctrl = _standing(sim)
        for i in range(n):
            sim.reset(i, qpos)
        ctrl = np.tile(ctrl, (n, 1))
        sim.step(ctrl)
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            sim.step(ctrl)
            steps += 1
        return steps * n / (time.perf_counter() - t0)
    finally:
        sim.close()


def physics_step_us(seconds: float) -> float:
    import mujoco

    sim = BatchSim(default_humanoid(), 1, threads=1)
    qpos, ctrl = _standing(sim)
    sim.reset(0, qpos)
    d = sim.datas[0]
    d.ctrl[:] = ctrl
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            mujoco.mj_step(sim.model, d)
        steps += 100
    sim.close()
    return (time.perf_counter() - t0) / steps * 1e6


def inbetween_10s_seconds() -> float:
    from .clip import load_bvh_clip
    from .engine import inbetween
    from .keyframes import keys_every

    clip = load_bvh_clip(DEMO_CLIP).clip
    clip = clip.__class__(clip.root_pos_m[:301], clip.local_quat_wxyz[:301], clip.fps,
                          clip.skeleton, clip.name)
    keys = keys_every(clip, 1.0)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        inbetween(keys)
        best = min(best, time.perf_counter() - t0)
    return float(best)


def run_bench(seconds: float = 2.0) -> dict:
    out: dict = {"physics_hz": default_humanoid().config.physics_hz, "control_hz": 30,
                 "us_per_physics_step": round(physics_step_us(seconds), 2)}
    for n in (1, 64):
        for threads in (1, 2):
            out[f"control_steps_per_s_{n}chars_{threads}threads"] = round(
                control_rate(n, threads, seconds), 1)
    one, two = (out[f"control_steps_per_s_64chars_{t}threads"] for t in (1, 2))
    out["speedup_64chars_2_vs_1_threads"] = round(two / one, 3)
    out["seconds_to_inbetween_10s_clip_key_tracker"] = round(inbetween_10s_seconds(), 3)
    return out
