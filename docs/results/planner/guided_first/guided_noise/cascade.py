"""A guided plan at 0.3 × the sampling noise before the default, composed from runs.

Run from the repository root: python docs/results/planner/guided_first/guided_noise/cascade.py
The low-noise guided plan (``*_noise0.3.json``: ``scripts/planner_eval.py CLIPS --guide
--samples 275 --restarts 1 --fall-restarts 0 --seed 0 --threads 1 --noise 0.3``) is kept where
it stands within 10 cm of the keys; else the default follows (``guided_first/default/``) and the
closer of the two is kept, a fall always losing (``compose.composed``'s rule, with the default
in place of the unguided plans). The ds-1, CMU and pushed runs were stopped early, so those
sets are compared on the clips they reached.
"""

import json
import sys
from pathlib import Path

sys.path[:0] = ["scripts", "docs/results/planner/guided_first"]
from compose import ABOVE_M, _rank, composed  # noqa: E402
from planner_eval import summary  # noqa: E402

HERE = Path("docs/results/planner/guided_first")


def _line(s: dict) -> str:
    return (f"falls {s['falls']}, keys {s['key_mpjpe_cm']:.1f} cm, root "
            f"{s['key_root_error_cm']:.1f}, jerk {s['jerk_over_mocap']:.2f}, skate "
            f"{s['skate_over_mocap']:.2f}, physics {s['physics_steps_per_motion_s'] / 1e3:.0f} k")


for name in ("validation", "heldout_styles", "heldout_styles_ds1", "cmu",
             "heldout_styles_pushes"):
    low = json.loads((HERE / "guided_noise" / f"{name}_noise0.3.json").read_text())["rows"]
    default = json.loads((HERE / "default" / f"{name}.json").read_text())["rows"][:len(low)]
    rows = [composed(first, after) for first, after in zip(low, default)]
    held = sum(_rank(r) <= (False, ABOVE_M) for r in low)
    print(f"{name}, {len(rows)} clips, the low-noise plan kept on {held}\n"
          f"  default: {_line(summary(default))}\n  with it: {_line(summary(rows))}")
