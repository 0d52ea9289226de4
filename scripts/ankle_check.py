"""Does the ankles' armature stop the feet chattering, and does the rest pose still stand under
PD alone? Baseline and candidate in one run: the figures behind
``HumanoidConfig.ankle_armature`` (docs/results.md, "Ankle chatter").

    python scripts/ankle_check.py [--armature 0.02 0.2] [--config CONFIG]

Per armature: the rest pose under PD for 10 s (fell? pelvis drift), and zero-residual tracking
of the dense mocap from 64 mocap starts for 30 control steps (no pushes, no early end): reward
per step, the reward's weighted joint-velocity error and the ankles' mean squared velocity
error ((rad/s)^2). Needs the trainer's venv and the cache (``python -m trainer prepare``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from blender_addon.core.defaults import default_humanoid  # noqa: E402
from blender_addon.core.humanoid import build_humanoid  # noqa: E402
from blender_addon.core.kinematics import pose_to_qpos, standing_pose  # noqa: E402
from blender_addon.core.reward import WEIGHTS  # noqa: E402
from blender_addon.core.sim import BatchSim  # noqa: E402
from blender_addon.core.skeleton import JOINT_NAMES  # noqa: E402
from trainer.config import load_config  # noqa: E402
from trainer.runner import make_env  # noqa: E402

ANKLES = [JOINT_NAMES.index("Foot_L"), JOINT_NAMES.index("Foot_R")]


def stand(humanoid, seconds: float = 10.0) -> tuple[float | None, float]:
    """When the rest pose under PD fell (s, None if never) and how far the pelvis moved (m)."""
    sim = BatchSim(humanoid, 1)
    root, rot = standing_pose(humanoid.skeleton)
    sim.reset(0, pose_to_qpos(sim.layout, root, rot)[0])
    ctrl = np.reshape(sim.actuators.ctrl_from_pose(rot), (1, -1))
    start, fell_s = sim.datas[0].xpos[1].copy(), None
    for s in range(int(seconds * 30)):
        sim.step(ctrl)
        if fell_s is None and sim.fallen(0.5, 1.0)[0]:
            fell_s = (s + 1) / 30
    return fell_s, float(np.linalg.norm(sim.datas[0].xpos[1] - start))


def track(cfg, humanoid, steps: int) -> tuple[float, float, float]:
    env = make_env(dataclasses.replace(cfg, env=dataclasses.replace(
        cfg.env, observation="tracking", pushes=False, low_reward=-1.0)), humanoid=humanoid)
    rewards, vel, ankle = [], [], []
    for _ in range(steps):
        rewards.append(env.step(torch.zeros(env.num_envs, env.num_actions))[1].numpy().mean())
        ref = env.bank.features.take(env.f0 + env.k)
        sq = np.sum((env.feats.local_ang_vel - ref.local_ang_vel) ** 2, axis=-1)
        vel.append((sq * WEIGHTS / WEIGHTS.sum()).sum(axis=-1).mean())
        ankle.append(sq[:, ANKLES].mean())
    env.close()
    return float(np.mean(rewards)), float(np.mean(vel)), float(np.mean(ankle))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--armature", type=float, nargs="+", default=[0.02, 0.2])
    ap.add_argument("--config", default="trainer/checkpoints/tracking_lead.toml")
    ap.add_argument("--steps", type=int, default=30)
    args = ap.parse_args()
    cfg = load_config(args.config)
    base = default_humanoid()
    for arm in args.armature:
        h = build_humanoid(base.skeleton, dataclasses.replace(base.config, ankle_armature=arm))
        fell_s, drift = stand(h)
        reward, vel, ankle = track(cfg, h, args.steps)
        pose = f"fell at {fell_s:.1f} s" if fell_s else "stood"
        print(f"ankle armature {arm:g} kg·m²: rest pose {pose}"
              f" (pelvis moved {drift * 100:.1f} cm); tracking reward per step {reward:.4f}, "
              f"velocity error {vel:.2f}, ankles {ankle:.1f} (rad/s)^2", flush=True)


if __name__ == "__main__":
    main()
