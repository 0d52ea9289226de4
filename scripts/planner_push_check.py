"""Does a push still move the planned character? Pelvis displacement 0.3 s after a push.

    python scripts/planner_push_check.py [CLIP.bvh] [--at 0.5] [--newtons 300] [--samples 400]

The first 2 s of the clip (keys every 1 s, the learned reference), a 0.2 s push on the pelvis
sideways (canonical +Y) starting at ``--at`` seconds. For the planner and for the key tracker
(PD on the same reference; measured before it falls), each run as the add-on runs it (one
``core.request`` per bake): the pelvis's horizontal displacement from the same controller's
unpushed run, 0.3 s after the push began. Baseline and candidate in the same run.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from blender_addon.core.clip import load_bvh_clip  # noqa: E402
from blender_addon.core.defaults import DEFAULT_SKELETON_FILE  # noqa: E402
from blender_addon.core.engine import inbetween_result  # noqa: E402
from blender_addon.core.keyframes import keys_every  # noqa: E402
from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE  # noqa: E402
from blender_addon.core.planner import DEFAULT_SAMPLES  # noqa: E402
from blender_addon.core.request import InbetweenRequest, run  # noqa: E402
from blender_addon.core.sim import Push  # noqa: E402

DEMO = DEFAULT_SKELETON_FILE.parent / "clips" / "dataset-2_walk_elderly_004.bvh"


def displacement(request: InbetweenRequest, at_s: float, newtons: float
                 ) -> tuple[float, bool, str]:
    """(pelvis displacement m, fell before the window ended, the reference followed)."""
    push = (Push("Hips", at_s, 0.2, (0.0, 1.0, 0.0), newtons),)
    calm = inbetween_result(run(request))
    pushed = inbetween_result(run(replace(request, pushes=push)))
    f = int(round((at_s + 0.3) * 30))
    d = pushed.sim_clip.root_pos_m[f, :2] - calm.sim_clip.root_pos_m[f, :2]
    falls = calm.report.fall_times_s + pushed.report.fall_times_s
    fell_before = any(t <= at_s + 0.3 for t in falls)
    return float(np.linalg.norm(d)), fell_before, calm.report.extra["reference"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("clip", type=Path, nargs="?", default=DEMO)
    p.add_argument("--at", type=float, default=0.5)
    p.add_argument("--newtons", type=float, default=300.0)
    p.add_argument("--samples", type=int, default=DEFAULT_SAMPLES)
    p.add_argument("--kinematic-model", type=Path, default=DEFAULT_KINEMATIC_FILE)
    args = p.parse_args(argv)
    clip = load_bvh_clip(args.clip).clip
    clip = clip.cut(0, 61)
    keys = keys_every(clip, 1.0)
    model = str(args.kinematic_model)
    for name, request in (
            ("key tracker", InbetweenRequest(keys, "tracker", reference="kinematic",
                                             kinematic_model_file=model)),
            ("planner", InbetweenRequest(keys, budget=args.samples, kinematic_model_file=model))):
        d, fell, kind = displacement(request, args.at, args.newtons)
        print(f"{name}: pelvis moved {100 * d:.1f} cm in the 0.3 s after a {args.newtons:g} N, "
              f"0.2 s push at {args.at:g} s ({kind} reference)"
              + ("; it fell in that window" if fell else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
