"""With no policy (zero residual), how well do the PD servos track the dense mocap, with and
without the velocity lead? The figures behind docs/results.md's "PD targets led by the
reference's velocity" (reward per step 0.037 -> 0.096 over 90 steps, 64 characters).

    python scripts/pd_lead_check.py [--config trainer/checkpoints/tracking_lead.toml]

Needs the trainer's venv and the cache (``python -m trainer prepare``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from trainer.config import load_config  # noqa: E402
from trainer.runner import make_env  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="trainer/checkpoints/tracking_lead.toml")
    ap.add_argument("--steps", type=int, default=90)
    args = ap.parse_args()
    cfg = load_config(args.config)
    for lead in (0.0, 0.1):
        env_cfg = dataclasses.replace(cfg.env, observation="tracking", pushes=False,
                                      low_reward=-1.0, velocity_lead_s=lead)
        env = make_env(dataclasses.replace(cfg, env=env_cfg))
        zero = torch.zeros(env.num_envs, env.num_actions)
        rewards = [env.step(zero)[1].numpy() for _ in range(args.steps)]
        s = env.take_stats()
        env.close()
        print(f"lead {lead:.1f} s: reward per step {np.mean(rewards):.4f}, episodes "
              f"{s['episodes']} (falls {s['falls']}), steps per episode "
              f"{args.steps * env.num_envs / max(1, s['episodes']):.1f}")


if __name__ == "__main__":
    main()
