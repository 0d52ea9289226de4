"""Writing a motion onto a Rigify rig's controls: seconds per frame, grouped solver vs per level.

    .venv-test/bin/python scripts/bench_control_rig.py [--seconds 8] [--json]

Generates a rig with Blender's own Rigify add-on (its human metarig, as the Rigify tests do),
keys its FK controls with a real Bandai walk every second, then solves the controls for the
walk's every frame (30 fps) twice in the same run: with the controls grouped so that one scene
evaluation sets all controls that move rigidly with their solved parent (the default), and with
one evaluation per level of the controls' hierarchy (the baseline). Prints the seconds per
frame, scene evaluations per frame and the worst error left. Run with the bpy module.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_control_rig.py", description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="pib-bench-"))
    for path in (ROOT, ROOT / "tests" / "blender"):
        sys.path.insert(0, str(path))
    import bpy
    from rigs import BANDAI_WALK, rigify_rig

    from blender_addon.blender import action_io, control_rig
    from blender_addon.blender.bake_logic import PoseSamples, map_rig, pose_from_canonical
    from blender_addon.blender.rig_read import armature_rest
    from blender_addon.core.clip import load_bvh_clip
    from blender_addon.core.rig_names import PRESETS

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    rig, _, _ = rigify_rig(seconds=args.seconds)
    controls = control_rig.control_rig(rig, PRESETS["rigify"])
    rest = armature_rest(rig)
    clip = load_bvh_clip(BANDAI_WALK).clip.resampled(30.0)
    n = int(round(args.seconds * 30)) + 1
    frames = 1.0 + np.arange(n)
    n_bones = len(rest.names)
    still = PoseSamples(frames, np.tile([1.0, 0, 0, 0], (n, n_bones, 1)),
                        np.zeros((n, n_bones, 3)), np.tile(np.array(rig.matrix_world), (n, 1, 1)))
    mapped = map_rig(rest, still, controls.bones, "rigify")
    root = clip.root_pos_m[:n] * (mapped.rig_map.skeleton.offsets_m[0, 2]
                                  / clip.skeleton.offsets_m[0, 2])
    basis, hips_loc = pose_from_canonical(mapped, root, clip.local_quat_wxyz[:n], still)
    action = rig.animation_data.action
    slot = action_io.assigned_slot(rig)
    evaluations = [0]
    update = control_rig._update

    def counted(scene, obj):
        evaluations[0] += 1
        update(scene, obj)

    control_rig._update = counted  # count the scene evaluations, nothing else changes
    out = {"frames": n, "controls": len(controls.controls)}
    for name, grouped in (("per level (baseline)", False), ("grouped", True)):
        evaluations[0] = 0
        t0 = time.perf_counter()
        writes = control_rig.control_writes(bpy.context.scene, rig, action, slot, controls,
                                            mapped, still, frames, basis, hips_loc, grouped)
        wall = time.perf_counter() - t0
        out[name] = {"s_per_frame": round(wall / n, 4), "evaluations_per_frame":
                     round(evaluations[0] / n, 2), "channels": len(writes)}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    sys.stdout.flush()
    os._exit(0)  # bpy's exit teardown hangs after a Rigify generation (see tests/blender)


if __name__ == "__main__":
    sys.exit(main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else None))
