"""Real rigs made by Blender's own importers, thinned to sparse keys, and small helpers."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from blender_addon.blender import action_io

DATA = Path(__file__).resolve().parents[1] / "data"
BANDAI_WALK = DATA / "bandai" / "dataset-2_walk_normal_001.bvh"
BANDAI_LONG_WALK = DATA / "bandai" / "dataset-2_walk_elderly_004.bvh"  # 15.5 s
TINY_KINEMATIC = DATA / "kinematic" / "tiny_kinematic.onnx"
CMU_FBX = DATA / "cmu" / "07_01_cmu.fbx"


def curves_of(obj, action=None):
    action = action or obj.animation_data.action
    slot = action_io.assigned_slot(obj)
    if action_io.SLOTTED and action is not obj.animation_data.action:
        slot = next(s for s in action.slots if s.identifier == slot.identifier)
    return action_io.curves(action, slot)


def thin_keys(obj, every: int, first: float = 1.0, scale: float = 1.0) -> None:
    """Keep only the keys on frames first, first + every, ...; ``scale`` retimes them."""
    for fc in curves_of(obj):
        n = len(fc.keyframe_points)
        co = np.empty(2 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        co = co.reshape(-1, 2)
        co[:, 0] = first + (co[:, 0] - first) * scale
        rel = np.round(co[:, 0] - first, 3)
        keep = co[np.isclose(rel % every, 0.0) | np.isclose(rel % every, every)]
        fc.keyframe_points.clear()
        fc.keyframe_points.add(len(keep))
        fc.keyframe_points.foreach_set("co", keep.ravel())
        fc.update()


def bandai_rig(every: int = 30, fps: int = 30, path: Path = BANDAI_WALK):
    """A Bandai walk (9 s by default) imported by Blender's BVH importer (30 fps), keys every
    ``every`` frames after retiming the clip to ``fps`` (the motion keeps its speed)."""
    bpy.ops.import_anim.bvh(filepath=str(path), update_scene_fps=True,
                            update_scene_duration=True)
    obj = bpy.context.active_object
    bpy.context.scene.render.fps, bpy.context.scene.render.fps_base = fps, 1.0
    thin_keys(obj, every, scale=fps / 30.0)
    return obj


def cmu_rig(every: int = 30):
    """CMU 07_01 imported by Blender's FBX importer (120 fps, T-pose rest), keys every
    ``every`` frames."""
    bpy.ops.import_scene.fbx(filepath=str(CMU_FBX))
    obj = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    bpy.context.view_layer.objects.active = obj
    thin_keys(obj, every)
    return obj


def action_state(obj, action=None) -> dict:
    action = action or obj.animation_data.action
    slot = action_io.assigned_slot(obj)
    if action_io.SLOTTED and action is not obj.animation_data.action:
        slot = next(s for s in action.slots if s.identifier == slot.identifier)
    return action_io.snapshot(action, slot)


def dense_values(obj, action=None) -> dict[tuple[str, int], np.ndarray]:
    out = {}
    for fc in curves_of(obj, action):
        n = len(fc.keyframe_points)
        co = np.empty(2 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out[(fc.data_path, fc.array_index)] = co.reshape(-1, 2)
    return out


def move_hips_key(obj, frame: float, delta_world) -> None:
    """Move the hips key at ``frame`` by ``delta_world`` (world units) by editing its location
    keys (the rig's root bone is constant and the object unrotated, as the importer makes it)."""
    hips = obj.pose.bones["Hips"]
    rest = np.array(hips.bone.matrix_local.to_3x3())
    delta_local = rest.T @ np.asarray(delta_world, dtype=np.float64)
    for fc in curves_of(obj):
        if fc.data_path == 'pose.bones["Hips"].location':
            key = next(k for k in fc.keyframe_points if abs(k.co[0] - frame) < 1e-3)
            key.co[1] += delta_local[fc.array_index]
            key.handle_left[1] += delta_local[fc.array_index]
            key.handle_right[1] += delta_local[fc.array_index]
            fc.update()


def hips_world(obj, frame: float) -> np.ndarray:
    bpy.context.scene.frame_set(int(frame))
    return np.array(obj.matrix_world @ obj.pose.bones["Hips"].head)
