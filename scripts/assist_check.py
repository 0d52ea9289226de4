"""What the assist does to motion quality: zero-residual PD tracking of the dense mocap from 64
mocap starts for 30 control steps at assist 0 and 1 (reward per step, falls), and the key
tracker's root angular speed on a 10 s test walk (95th percentile, rad/s) against the mocap's.
The figures behind the per-substep assist (docs/results.md, "Session 4").

    python scripts/assist_check.py [--config trainer/checkpoints/tracking_lead.toml]

Needs the trainer's venv and the cache (``python -m trainer prepare``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from fixture_paths import BANDAI_10S  # noqa: E402

from blender_addon.core.clip import load_bvh_clip  # noqa: E402
from blender_addon.core.engine import inbetween  # noqa: E402
from blender_addon.core.keyframes import keys_every  # noqa: E402
from blender_addon.core.rotations import axis_angle_from_quat, quat_conj, quat_mul  # noqa: E402
from trainer.config import load_config  # noqa: E402
from trainer.runner import make_env  # noqa: E402


def root_speed_p95(clip) -> float:
    q = clip.local_quat_wxyz[:, 0]
    speed = np.linalg.norm(axis_angle_from_quat(quat_mul(quat_conj(q[:-1]), q[1:])), axis=-1)
    return float(np.percentile(speed * clip.fps, 95))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="trainer/checkpoints/tracking_lead.toml")
    args = ap.parse_args()
    cfg = load_config(args.config)
    for assist in (0.0, 1.0):
        env = make_env(dataclasses.replace(cfg, env=dataclasses.replace(
            cfg.env, observation="tracking", pushes=False, low_reward=-1.0,
            assist_fraction=1.0 if assist else 0.0, assist_range=(assist, assist))))
        rewards = [env.step(torch.zeros(env.num_envs, env.num_actions))[1].numpy().mean()
                   for _ in range(30)]
        stats = env.take_stats()
        env.close()
        print(f"assist {assist:g}: zero-residual tracking reward per step {np.mean(rewards):.4f}, "
              f"falls {stats['falls']} of {stats['episodes']} episodes", flush=True)
    mocap = load_bvh_clip(BANDAI_10S).clip
    keys = keys_every(mocap, 1.0)
    for assist in (0.0, 1.0):
        res = inbetween(keys, assist=assist)
        print(f"key tracker, assist {assist:g}: root angular speed p95 "
              f"{root_speed_p95(res.sim_clip):.2f} rad/s (mocap {root_speed_p95(mocap):.2f}), "
              f"fell: {res.report.fell}, mean assist {res.report.to_dict()['assist_mean_bw']:.2f}"
              " body weights")


if __name__ == "__main__":
    main()
