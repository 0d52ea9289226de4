"""Rotation modes, scene frame rates and armature object transforms, read and written."""

from __future__ import annotations

import bpy
import mathutils
import numpy as np
import pytest
from rigs import bandai_rig, curves_of

from blender_addon.blender import action_io
from blender_addon.blender.bake import bake
from blender_addon.blender.bake_logic import canonical_pose, keyframes_from_samples, map_rig
from blender_addon.blender.bake_options import BakeOptions
from blender_addon.blender.rig_read import armature_rest, pose_samples
from blender_addon.blender.rotation_modes import (
    EULER_MODES,
    ROTATION_MODES,
    channels_from_quat,
    quat_from_channels,
)  # fmt: skip
from blender_addon.core.retarget import rotation_error_deg

RNG = np.random.default_rng(7)


def _mathutils_quat(mode: str, v) -> np.ndarray:
    if mode == "QUATERNION":
        q = mathutils.Quaternion(v).normalized()
    elif mode == "AXIS_ANGLE":
        q = mathutils.Quaternion(mathutils.Vector(v[1:]).normalized(), v[0])
    else:
        q = mathutils.Euler(v, mode).to_quaternion()
    return np.array(q)


@pytest.mark.parametrize("mode", ROTATION_MODES)
def test_rotation_channels_agree_with_mathutils(mode):
    values = RNG.uniform(-2.5, 2.5, (20, 3 if mode in EULER_MODES else 4))
    ours = quat_from_channels(mode, values)
    ref = np.array([_mathutils_quat(mode, v) for v in values])
    assert rotation_error_deg(ours, ref).max() < 1e-4
    back = quat_from_channels(mode, channels_from_quat(mode, ours))
    assert rotation_error_deg(back, ours).max() < 1e-6


@pytest.mark.parametrize("mode", ROTATION_MODES)
def test_written_rotations_are_continuous_in_time(mode):
    t = np.linspace(0, 4 * np.pi, 400)[:, None]
    axis = np.array([0.3, 0.9, -0.3]) / np.linalg.norm([0.3, 0.9, -0.3])
    q = np.concatenate([np.cos(t / 2), np.sin(t / 2) * axis], axis=1)  # two full turns
    ch = channels_from_quat(mode, q)
    step = np.abs(np.diff(ch, axis=0)).max()
    assert step < 0.2, step  # 0.063 rad per frame; no ±2π or sign jumps


def set_rotation_mode(obj, modes: dict[str, str]) -> None:
    """Re-key bones in other rotation modes with the same poses (converted by mathutils)."""
    fcs = curves_of(obj)
    for name, mode in modes.items():
        pb = obj.pose.bones[name]
        old = pb.rotation_mode
        path = pb.path_from_id("rotation_euler")
        curves = [fcs.find(path, index=i) for i in range(3)]
        frames = [k.co[0] for k in curves[0].keyframe_points]
        values = [[c.evaluate(f) for c in curves] for f in frames]
        for c in curves:
            fcs.remove(c)
        pb.rotation_mode = mode
        prop = {"QUATERNION": "rotation_quaternion",
                "AXIS_ANGLE": "rotation_axis_angle"}.get(mode, "rotation_euler")
        for f, v in zip(frames, values):
            q = mathutils.Euler(v, old).to_quaternion()
            if mode == "QUATERNION":
                pb.rotation_quaternion = q
            elif mode == "AXIS_ANGLE":
                axis, angle = q.to_axis_angle()
                pb.rotation_axis_angle = (angle, *axis)
            else:
                pb.rotation_euler = q.to_euler(mode)
            pb.keyframe_insert(prop, frame=f)


def _keys(obj, fps=30.0):
    rest = armature_rest(obj)
    action = obj.physics_inbetween.source_action or obj.animation_data.action
    slot = action_io.assigned_slot(obj)
    frames = np.unique([k.co[0] for fc in curves_of(obj, action) for k in fc.keyframe_points])
    samples = pose_samples(obj, action, slot, frames, rest)
    mapped = map_rig(rest, samples)
    return mapped, keyframes_from_samples(mapped, samples, fps)


MIXED = {"Hips": "QUATERNION", "Spine": "AXIS_ANGLE", "UpperLeg_L": "XYZ", "LowerLeg_L": "YZX",
         "Foot_R": "ZYX", "UpperArm_R": "QUATERNION", "Head": "XZY", "Chest": "YXZ"}


def test_keys_read_the_same_in_every_rotation_mode():
    obj = bandai_rig(30)
    _, ref = _keys(obj)
    set_rotation_mode(obj, MIXED)
    _, keys = _keys(obj)
    assert rotation_error_deg(keys.local_quat_wxyz, ref.local_quat_wxyz).max() < 1e-3


def test_bake_writes_each_bone_in_its_own_rotation_mode():
    obj = bandai_rig(30)
    set_rotation_mode(obj, MIXED)
    res = bake(bpy.context.scene, obj, BakeOptions(policy="tracker"))
    written = {fc.data_path for fc in curves_of(obj) if len(fc.keyframe_points) == res.frames}
    for bone, mode in MIXED.items():
        prop = {"QUATERNION": "rotation_quaternion",
                "AXIS_ANGLE": "rotation_axis_angle"}.get(mode, "rotation_euler")
        assert obj.pose.bones[bone].path_from_id(prop) in written
    mapped, _ = _keys(obj)
    back = pose_samples(obj, obj.animation_data.action, action_io.assigned_slot(obj),
                        res.frame_numbers, armature_rest(obj))
    _, local = canonical_pose(mapped, back)
    assert rotation_error_deg(local, res.local_quat_wxyz).max() < 0.05


def test_every_scene_rate_gets_one_key_per_frame_and_the_same_motion():
    seconds_root = {}
    for fps in (30, 24, 25, 50, 60):
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        obj = bandai_rig(every=fps, fps=fps)  # the same walk, keys every second
        res = bake(bpy.context.scene, obj, BakeOptions(policy="tracker"))
        assert np.array_equal(res.frame_numbers, np.arange(1, 1 + 9 * fps + 1)), fps
        whole = (res.frame_numbers - 1) % fps == 0
        seconds_root[fps] = res.root_pos_m[whole]
    for fps, root in seconds_root.items():  # control stays 30 Hz: the same simulation
        assert np.abs(root - seconds_root[30]).max() < 1e-6, fps


def test_object_transform_moves_the_character_not_its_pose():
    obj = bandai_rig(30)
    _, ref = _keys(obj)
    obj.scale = (0.01, 0.01, 0.01)  # a cm rig shown in metres
    obj.rotation_euler = (0.0, 0.0, np.pi / 2)
    obj.location = (3.0, -2.0, 0.0)
    bpy.context.view_layer.update()
    mapped, keys = _keys(obj)
    assert mapped.rig_map.unit_scale_m == 1.0  # the world-space rig is human-sized in metres
    assert rotation_error_deg(keys.local_quat_wxyz, ref.local_quat_wxyz).max() < 1e-3
    shift = keys.root_pos_m - ref.root_pos_m
    assert np.abs(shift - shift[0]).max() < 1e-4  # the whole walk moved rigidly
    assert np.linalg.norm(shift[0]) == pytest.approx(np.hypot(3.0, 2.0), abs=1e-4)


def test_animated_object_transform_is_undone_when_writing():
    obj = bandai_rig(30)
    for frame, x in ((1, 0.0), (271, 150.0)):
        obj.location.x = x
        obj.keyframe_insert("location", index=0, frame=frame)
    obj.rotation_euler.z = 0.3
    obj.keyframe_insert("rotation_euler", index=2, frame=121)
    res = bake(bpy.context.scene, obj, BakeOptions(policy="tracker"))
    mapped, _ = _keys(obj)
    back = pose_samples(obj, obj.animation_data.action, action_io.assigned_slot(obj),
                        res.frame_numbers, armature_rest(obj))
    root, local = canonical_pose(mapped, back)
    assert rotation_error_deg(local, res.local_quat_wxyz).max() < 0.05
    assert np.abs(root - res.root_pos_m).max() < 1e-3
