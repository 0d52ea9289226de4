"""A rig whose bones say nothing by their names (every bone renamed ``Bone.NNN`` in Blender)
maps by its rest pose's shape: the panel finds the same bones the names found, and the bake
runs end to end on it."""

from __future__ import annotations

import bpy
import numpy as np
from rigs import cmu_rig, curves_of

from blender_addon.blender import panel
from blender_addon.blender.bake import bake
from blender_addon.blender.bake_options import BakeOptions


def test_a_rig_with_meaningless_bone_names_maps_by_shape_and_bakes():
    obj = cmu_rig(30)
    named = panel.detection(obj)
    assert not named.missing
    originals = [b.name for b in obj.data.bones]
    for i, bone in enumerate(obj.data.bones):  # Blender renames the action's curves with them
        bone.name = f"Bone.{i:03d}"
    by_shape = panel.detection(obj)
    assert by_shape.preset == "auto" and not by_shape.missing
    assert {j: originals[int(b.split(".")[1])] for j, b in by_shape.bones.items()} == named.bones
    res = bake(bpy.context.scene, obj, BakeOptions(policy="tracker"))
    assert res.frames > 60
    hips = by_shape.bones["Hips"]
    curves = [fc for fc in curves_of(obj) if fc.data_path == f'pose.bones["{hips}"].location']
    assert len(curves) == 3 and all(len(fc.keyframe_points) == res.frames for fc in curves)
    assert all(np.isfinite(k.co[1]) for fc in curves for k in fc.keyframe_points)
