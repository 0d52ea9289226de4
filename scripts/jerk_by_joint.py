"""Where a bake's jerk comes from: each joint's jerk, the planner's and a smooth baseline's.

    python scripts/jerk_by_joint.py CLIP.bvh [--seconds 6] [--seed 0] [--guided-noise S]

Keys every 1 s. Per joint (m/s³, 30 fps joint positions): the planner's bake (the defaults,
one ``core.request`` run, as the add-on makes it; ``--guided-noise``: its guided first plan's
noise share), the shipped policy alone (the guided plan's base), the key tracker held up by
full assist while it follows the mocap itself (what the body's PD servos and contacts do when
nothing is sampled), and the mocap. Baseline and candidate in the same run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from blender_addon.core.clip import load_bvh_clip  # noqa: E402
from blender_addon.core.engine import inbetween_result, run_inbetween  # noqa: E402
from blender_addon.core.keyframes import keys_every  # noqa: E402
from blender_addon.core.metrics import jerk_per_joint, joint_positions  # noqa: E402
from blender_addon.core.motion import without_bind_pose  # noqa: E402
from blender_addon.core.request import InbetweenRequest, prepare, run  # noqa: E402
from blender_addon.core.skeleton import JOINT_NAMES  # noqa: E402


def per_joint(clip) -> np.ndarray:
    return jerk_per_joint(joint_positions(clip.resampled(30.0)), 30.0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("clip", type=Path)
    p.add_argument("--seconds", type=float, default=6.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--guided-noise", type=float, default=None)
    args = p.parse_args(argv)
    clip = without_bind_pose(load_bvh_clip(args.clip).clip)
    clip = clip.cut(0, min(clip.num_frames, int(round(args.seconds * clip.fps)) + 1))
    keys = keys_every(clip, 1.0)
    config = None
    if args.guided_noise is not None:
        from blender_addon.core.planner import PlannerConfig

        config = PlannerConfig(guided_noise_scale=args.guided_noise)
    planned = inbetween_result(run(InbetweenRequest(keys, seed=args.seed,
                                                    planner_config=config)))
    policy = inbetween_result(run(InbetweenRequest(keys, controller="policy")))
    tracker = prepare(InbetweenRequest(keys, controller="tracker", reference="slerp"))
    held = inbetween_result(run_inbetween(keys, controller=tracker.controller,
                                          humanoid=tracker.humanoid, assist=1.0, reference=clip))
    cols = {"planner": per_joint(planned.clip), "policy": per_joint(policy.clip),
            "tracker, assist 1, on the mocap":
            per_joint(held.clip), "mocap": per_joint(clip)}
    print(f"{'joint':12s} " + " | ".join(cols))
    for j, name in enumerate(JOINT_NAMES):
        print(f"{name:12s} " + " | ".join(f"{v[j]:8.0f}" for v in cols.values()))
    mocap = cols["mocap"].mean()
    print("mean         " + " | ".join(f"{v.mean():8.0f} ({v.mean() / mocap:.2f} x)"
                                       for v in cols.values()))
    print(f"planner fell: {planned.report.fell}; policy fell: {policy.report.fell}; "
          f"tracker fell: {held.report.fell}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
