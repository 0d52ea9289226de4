"""Every bad input ends with a clear message and leaves the scene exactly as it was."""

from __future__ import annotations

import bpy
import pytest
from policy_fixtures import linear_policy
from rigs import action_state, bandai_rig, curves_of

from blender_addon.blender.bake import bake
from blender_addon.blender.bake_options import BakeOptions
from blender_addon.core.defaults import default_humanoid, expected_spec
from blender_addon.core.engine import Cancelled


def scene_state() -> dict:
    """Actions, their curves, and which action each object has."""
    objs = {o.name: (o.animation_data.action.name if o.animation_data and
                     o.animation_data.action else None) for o in bpy.data.objects}
    curves = {}
    for o in bpy.data.objects:
        if o.animation_data and o.animation_data.action:
            curves[o.name] = action_state(o)
    return {"actions": sorted(a.name for a in bpy.data.actions), "objects": objs,
            "curves": curves}


def bake_fails(match: str) -> None:
    before = scene_state()
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.physics_inbetween.bake()
    assert scene_state() == before


def test_no_active_object_is_refused():
    bake_fails("no active object")


def test_a_mesh_is_refused():
    bpy.ops.mesh.primitive_cube_add()
    bake_fails("Cube is a mesh, not an armature")


def test_an_armature_without_action_is_refused():
    bpy.ops.object.armature_add()
    bake_fails("has no action")


def test_one_key_only_is_refused():
    obj = bandai_rig(1000)
    assert obj.animation_data.action
    bake_fails("need at least 2 keys .* found 1 at frame 1")


def test_an_unmappable_rig_names_the_missing_joints():
    obj = bandai_rig(30)
    for side in "LR":
        obj.data.bones[f"Foot_{side}"].name = f"Paw_{side}"
    bake_fails("Foot_L")


def test_a_corrupt_policy_file_is_reported(tmp_path):
    obj = bandai_rig(30)
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    obj.physics_inbetween.policy_mode = "FILE"
    obj.physics_inbetween.policy_path = str(junk)
    bake_fails("junk.onnx is not a readable ONNX model")


def test_a_policy_for_another_humanoid_is_reported(tmp_path):
    obj = bandai_rig(30)
    other = tmp_path / "other.onnx"
    linear_policy(other, expected_spec(default_humanoid(), humanoid_hash="0123abcd"))
    obj.physics_inbetween.policy_mode = "FILE"
    obj.physics_inbetween.policy_path = str(other)
    bake_fails("trained for humanoid 0123abcd")


def test_a_missing_policy_file_is_reported(tmp_path):
    obj = bandai_rig(30)
    obj.physics_inbetween.policy_mode = "FILE"
    bake_fails("no policy file chosen")
    obj.physics_inbetween.policy_path = str(tmp_path / "nowhere.onnx")
    bake_fails("does not exist")


def test_a_simulation_blow_up_is_reported():
    obj = bandai_rig(30)
    obj.physics_inbetween.budget = 40  # the planner, the default controller
    push = obj.physics_inbetween.pushes.add()
    push.frame, push.strength_n = 40, 1e6
    bake_fails("blew up")


def test_a_frame_range_without_two_keys_is_refused():
    obj = bandai_rig(30)
    s = obj.physics_inbetween
    s.use_frame_range, s.frame_start, s.frame_end = True, 2, 40
    bake_fails("found 1 at frame 31")


def test_cancel_leaves_the_scene_unchanged():
    obj = bandai_rig(30)
    before = scene_state()
    calls = []
    with pytest.raises(Cancelled):
        bake(bpy.context.scene, obj, BakeOptions(policy="tracker"),
             cancel=lambda: calls.append(1) or len(calls) > 50)
    assert scene_state() == before
    assert not obj.physics_inbetween.report_json


def test_keys_on_unmapped_bones_only_are_not_keys():
    obj = bandai_rig(30)
    for fc in curves_of(obj):
        if "joint_Root" not in fc.data_path:
            fc.keyframe_points.clear()
    bake_fails("found 0")


@pytest.mark.parametrize("options, needle", [
    (BakeOptions(policy="tracker", assist=1.5), "assist must be between 0 and 1, got 1.5"),
    (BakeOptions(policy="tracker", mode="dance"), "mode 'dance' is not one of physics, "
     "kinematic"),
])
def test_bad_bake_options_are_refused_before_anything_runs(options, needle):
    obj = bandai_rig(30)
    before = scene_state()
    with pytest.raises(ValueError, match=needle):
        bake(bpy.context.scene, obj, options)
    assert scene_state() == before and not obj.physics_inbetween.report_json
