"""Run by test_extension_build.py inside a venv that has bpy but neither mujoco nor onnxruntime
(nor this repository): install the built extension zip the way Blender does, enable it, and
bake a real rig with it in both modes. Prints one JSON line with what it found.

    python extension_smoke.py ZIP USER_RESOURCES BVH KINEMATIC_ONNX
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
import sys
from pathlib import Path


def main() -> int:
    zip_path, user, bvh, kinematic = sys.argv[1:5]
    os.environ["BLENDER_USER_RESOURCES"] = user
    missing_before = {m: importlib.util.find_spec(m) is None
                      for m in ("mujoco", "onnxruntime", "blender_addon")}
    import bpy

    result = bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True)
    package = "bl_ext.user_default.physics_inbetween"
    enabled = package in bpy.context.preferences.addons
    action_io = importlib.import_module(package + ".blender.action_io")
    import mujoco
    import onnxruntime

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    bpy.ops.import_anim.bvh(filepath=bvh, update_scene_fps=True, update_scene_duration=True)
    obj = bpy.context.active_object
    for fc in action_io.curves(obj.animation_data.action, action_io.assigned_slot(obj)):
        keep = [(k.co[0], k.co[1]) for k in fc.keyframe_points if (k.co[0] - 1) % 30 == 0]
        fc.keyframe_points.clear()
        fc.keyframe_points.add(len(keep))
        for point, co in zip(fc.keyframe_points, keep):
            point.co = co
        fc.update()
    original = obj.animation_data.action.name
    baked = {}
    s = obj.physics_inbetween
    s.policy_mode = "DEFAULT"  # the policy bundled in the zip
    for mode in ("PHYSICS", "KINEMATIC"):
        s.mode, s.kinematic_path = mode, kinematic
        done = bpy.ops.physics_inbetween.bake()
        report = json.loads(s.report_json)
        fc = next(fc for fc in action_io.curves(obj.animation_data.action,
                                                action_io.assigned_slot(obj))
                  if fc.data_path == 'pose.bones["Hips"].location')
        baked[mode] = {"result": sorted(done), "action": obj.animation_data.action.name,
                       "frames": len(fc.keyframe_points), "mode": report["mode"],
                       "policy": report.get("policy", "")}
    print(json.dumps({
        "missing_before": missing_before, "install": sorted(result), "enabled": enabled,
        "addon_file": sys.modules[package].__file__, "mujoco_file": mujoco.__file__,
        "onnxruntime_file": onnxruntime.__file__, "original": original, "baked": baked,
        "user": str(Path(user).resolve())}), flush=True)
    import addon_utils

    addon_utils.disable(package)  # bpy 4.2's module crashes at exit with classes registered
    return 0


if __name__ == "__main__":
    sys.exit(main())
