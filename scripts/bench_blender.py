"""Bake timings inside bpy for a 10 s clip: reading keys, simulation (+ policy), writing keys.

    .venv-test/bin/python scripts/bench_blender.py [CLIP.bvh] [--repeats 5] [--json]

Imports the clip with Blender's BVH importer, keeps keys every 30 frames over its first 10 s,
and bakes it repeatedly with the add-on's bake path: physics (the default policy and the key
tracker, assist 0 and 1) and the kinematic preview; prints the median of each phase. Run with
the bpy module.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CLIP = ROOT / "blender_addon" / "assets" / "clips" / "dataset-2_walk_elderly_004.bvh"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_blender.py", description=__doc__.splitlines()[0])
    p.add_argument("clip", type=Path, nargs="?", default=CLIP)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    for path in (ROOT, ROOT / "scripts"):
        sys.path.insert(0, str(path))
    from contact_sheet import empty_scene, import_clip, key_frames_wanted, thin_to_keys

    import blender_addon
    from blender_addon.blender.bake import bake
    from blender_addon.blender.bake_options import POLICY_TRACKER, BakeOptions

    scene = empty_scene()
    obj = import_clip(args.clip.resolve())
    f0 = float(scene.frame_start)
    keys = key_frames_wanted(f0, float(scene.frame_end), 30, 300)
    thin_to_keys(obj, keys)
    scene.frame_end = int(keys[-1])
    configs = {"physics, default policy, assist 0": BakeOptions(controller="policy"),
               "physics, default policy, assist 1": BakeOptions(controller="policy",
                                                                   assist=1.0),
               "physics, key tracker, assist 0": BakeOptions(policy=POLICY_TRACKER),
               "physics, key tracker, assist 1": BakeOptions(policy=POLICY_TRACKER, assist=1.0),
               "kinematic preview": BakeOptions(mode="kinematic")}
    blender_addon.register()
    out = {"clip": args.clip.name, "keys": len(keys), "frames": int(keys[-1] - f0 + 1),
           "bones": len(obj.data.bones)}
    try:
        for name, opts in configs.items():
            runs = [bake(scene, obj, opts).timings_s for _ in range(args.repeats)]
            out[name] = {k: round(float(np.median([r[k] for r in runs])), 4) for k in runs[0]}
    finally:
        blender_addon.unregister()
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else None))
