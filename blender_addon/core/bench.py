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


def _demo_keys(motion_s: float = 10.0):
    """Keys every 1 s on the first ``motion_s`` of the demo clip."""
    from .clip import load_bvh_clip
    from .keyframes import keys_every

    clip = load_bvh_clip(DEMO_CLIP).clip
    n = int(round(motion_s * clip.fps)) + 1
    return keys_every(clip.cut(0, n), 1.0)


def inbetween_10s_seconds() -> float:
    from .engine import inbetween

    keys = _demo_keys()
    return _best_of(lambda: inbetween(keys))


def _best_of(fn, trials: int = 3) -> float:
    best = np.inf
    for _ in range(trials):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def bvh_parse_seconds() -> float:
    from .bvh import parse_bvh

    text = DEMO_CLIP.read_text()
    return _best_of(lambda: parse_bvh(text))


def kinematic_inbetween_10s_seconds() -> float:
    from .kinematic_model import DEFAULT_KINEMATIC_FILE, KinematicModel

    keys = _demo_keys()
    model = KinematicModel(DEFAULT_KINEMATIC_FILE)
    model.inbetween(keys)  # the first call pays onnxruntime's warm-up
    return _best_of(lambda: model.inbetween(keys))


def rollout_us_per_step(samples: int, threads: int, trials: int = 3) -> float:
    """µs per physics step of one ``mujoco.rollout`` call of the planner's shape (``samples``
    candidates of one 0.1 s segment from a standing state): this machine's limit for it."""
    import mujoco
    from mujoco import rollout

    from .planner import SamplingPlanner

    planner = SamplingPlanner(default_humanoid())
    sim = BatchSim(default_humanoid(), 1, threads=1)
    qpos, ctrl = _standing(sim)
    sim.close()
    start = planner.start_state(qpos, np.zeros(planner.model.nv))
    nstep = 3 * planner.substeps
    controls = np.tile(ctrl, (samples, nstep, 1))
    datas = [mujoco.MjData(planner.model) for _ in range(threads)]
    pool = rollout.Rollout(nthread=threads) if threads > 1 else None
    best = np.inf
    try:
        for _ in range(trials):
            t0 = time.perf_counter()
            if pool is not None:
                pool.rollout(planner.model, datas, np.tile(start, (samples, 1)), controls)
            else:
                rollout.rollout(planner.model, datas[0], np.tile(start, (samples, 1)), controls)
            best = min(best, time.perf_counter() - t0)
    finally:
        if pool is not None:
            pool.close()
    return best / (samples * nstep) * 1e6


def planner_figures(motion_s: float = 10.0, budgets: tuple[int | None, ...] = (None,)) -> dict:
    """The planner on the first ``motion_s`` of the demo clip (keys every 1 s, the learned
    reference) at each of ``budgets`` (samples per segment; None: the default): physics steps
    and wall seconds per second of motion, and its rate as a share of the raw rollout rate of
    the same shape. Several budgets are measured in one sitting so that they compare (this
    machine's speed drifts between sittings); figures of a budget other than the first carry
    its samples in their names. The first budget is measured without the guided first plan
    too (``_unguided``), the baseline of the same sitting."""
    out: dict = {}
    for i, budget in enumerate(budgets):
        figures = _planner_figures_once(motion_s, budget)
        suffix = "" if i == 0 else f"_{budgets[i] or 'default'}samples"
        out.update({k + suffix: v for k, v in figures.items()})
    out.update({k + "_unguided": v for k, v in
                _planner_figures_once(motion_s, budgets[0], guided_plan=False).items()})
    return out


def _planner_figures_once(motion_s: float, budget: int | None,
                          guided_plan: bool | None = None) -> dict:
    from .request import InbetweenRequest, run

    keys = _demo_keys(motion_s)
    t0 = time.perf_counter()
    *_, result = run(InbetweenRequest(keys, budget=budget, guided_plan=guided_plan))
    wall = time.perf_counter() - t0
    stats = result.report.to_dict()["planner"]
    raw = rollout_us_per_step(stats["samples_per_segment"], 2)
    us = wall / stats["physics_steps"] * 1e6
    return {"planner_samples_per_segment": stats["samples_per_segment"],
            "planner_physics_steps_per_motion_s": round(stats["physics_steps"] / keys.duration_s),
            "planner_wall_s_per_motion_s": round(wall / keys.duration_s, 3),
            "planner_wall_s_10s_clip_estimate": round(10.0 * wall / keys.duration_s, 1),
            "planner_us_per_physics_step": round(us, 2),
            "rollout_us_per_physics_step_2threads": round(raw, 2),
            "rollout_us_per_physics_step_1thread": round(
                rollout_us_per_step(stats["samples_per_segment"], 1), 2),
            "planner_share_of_rollout_rate": round(raw / us, 3),
            "planner_backtracks": stats["backtracks"],
            "planner_key_retries": stats["key_retries"],
            "planner_plans": len(stats.get("restarts", ())) or 1,  # more where one missed or fell
            "planner_guided_plan_kept": bool(stats.get("guide")),
            "planner_motion_s": keys.duration_s}


def run_bench(seconds: float = 2.0, planner_s: float = 10.0,
              planner_budgets: tuple[int | None, ...] = (None,)) -> dict:
    out: dict = {"physics_hz": default_humanoid().config.physics_hz, "control_hz": 30,
                 "us_per_physics_step": round(physics_step_us(seconds), 2)}
    for n in (1, 64):
        for threads in (1, 2):
            out[f"control_steps_per_s_{n}chars_{threads}threads"] = round(
                control_rate(n, threads, seconds), 1)
    one, two = (out[f"control_steps_per_s_64chars_{t}threads"] for t in (1, 2))
    out["speedup_64chars_2_vs_1_threads"] = round(two / one, 3)
    out["seconds_to_inbetween_10s_clip_key_tracker"] = round(inbetween_10s_seconds(), 3)
    out["seconds_to_inbetween_10s_clip_kinematic"] = round(kinematic_inbetween_10s_seconds(), 3)
    out["seconds_to_parse_demo_bvh"] = round(bvh_parse_seconds(), 3)
    out.update(planner_figures(planner_s, planner_budgets))
    return out
