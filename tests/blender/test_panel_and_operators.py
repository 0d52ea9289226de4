"""The sidebar panel drawn into a recording layout, operator polls, and the small operators."""

from __future__ import annotations

import json

import bpy
import pytest
from layout_stub import draw
from policy_fixtures import linear_policy
from rigs import action_state, bandai_rig, cmu_rig

from blender_addon.blender import panel
from blender_addon.blender.props import mapping_dict
from blender_addon.core.defaults import default_humanoid, expected_spec
from blender_addon.core.skeleton import JOINT_NAMES


def test_main_panel_says_why_nothing_can_be_baked():
    assert draw(panel.PIB_PT_main).texts() == ["no active object: select an armature"]
    bpy.ops.mesh.primitive_cube_add()
    assert draw(panel.PIB_PT_main).texts() == ["Cube is a mesh, not an armature"]


def test_main_panel_shows_the_keys_and_the_bake_button():
    bandai_rig(30)
    out = draw(panel.PIB_PT_main)
    assert "10 keys, frames 1–271" in out.texts()
    assert "every 1.00 s on average" in out.texts()
    assert not [t for t in out.texts() if "spacing" in t]
    assert "physics_inbetween.bake" in out.texts("operator")


def test_main_panel_warns_about_key_spacing_naming_the_frames():
    obj = cmu_rig(30)  # 120 fps: keys every 0.25 s
    obj.physics_inbetween.policy_mode = "DEFAULT"
    warning = [t for t in draw(panel.PIB_PT_main).texts() if "spacing" in t]
    assert warning == ["key spacing differs from the policy's 1 s at frames 31, 61, 91, 121, "
                       "151, 181, 211, 241 and 2 more"]


def test_the_planner_warns_only_about_the_spacing_its_learned_reference_was_trained_for():
    cmu_rig(30)  # 120 fps: keys every 0.25 s; the planner is the default controller
    warning = [t for t in draw(panel.PIB_PT_main).texts() if "spacing" in t]
    assert warning == ["learned reference: key spacing differs from the kinematic model's "
                       "0.5–2 s at frames 31, 61, 91, 121, 151, 181, 211, 241 and 2 more"]


def test_mapping_panel_highlights_the_joints_without_a_bone():
    obj = bandai_rig(30)
    obj.data.bones["Foot_L"].name = "Paw_L"
    out = draw(panel.PIB_PT_mapping)
    assert ("label", "automatic: no bone for Foot_L", True) in out.log
    assert bpy.ops.physics_inbetween.detect_mapping() == {"FINISHED"}
    out = draw(panel.PIB_PT_mapping)
    rows = [(t, alert) for k, t, alert in out.log if k == "label" and t in JOINT_NAMES]
    assert len(rows) == len(JOINT_NAMES)
    assert [t for t, alert in rows if alert] == ["Foot_L"]
    obj.physics_inbetween.mapping[JOINT_NAMES.index("Foot_L")].bone = "Paw_L"
    assert not any(alert for k, t, alert in draw(panel.PIB_PT_mapping).log if k == "label")


def test_report_panel_lists_errors_per_key_and_the_fall_frames():
    obj = bandai_rig(30)
    obj.physics_inbetween.policy_mode = "TRACKER"  # it falls: the report shows where
    assert not panel.PIB_PT_report.poll(bpy.context)
    bpy.ops.physics_inbetween.bake()
    assert panel.PIB_PT_report.poll(bpy.context)
    texts = draw(panel.PIB_PT_report).texts()
    rep = json.loads(obj.physics_inbetween.report_json)
    assert f"falls at frames {rep['fall_frames'][0]:g}" in texts
    assert sum(t.startswith("key ") for t in texts) == 10


def test_pushes_panel_lists_pushes_with_their_remove_buttons():
    obj = bandai_rig(30)
    bpy.context.scene.frame_current = 45
    bpy.ops.physics_inbetween.add_push()
    bpy.ops.physics_inbetween.add_push()
    assert [p.frame for p in obj.physics_inbetween.pushes] == [45, 45]
    out = draw(panel.PIB_PT_pushes)
    assert out.texts("operator").count("physics_inbetween.remove_push") == 2
    assert bpy.ops.physics_inbetween.remove_push(index=0) == {"FINISHED"}
    assert len(obj.physics_inbetween.pushes) == 1
    for cls in (panel.PIB_PT_policy, panel.PIB_PT_output):
        assert draw(cls).log  # draws without errors


def test_operator_polls_say_why_they_are_unavailable():
    ops = bpy.ops.physics_inbetween
    assert not ops.bake.poll() and not ops.detect_mapping.poll() and not ops.revert.poll()
    bpy.ops.object.armature_add()
    assert not ops.bake.poll() and ops.detect_mapping.poll() and ops.add_push.poll()
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    bandai_rig(30).physics_inbetween.policy_mode = "TRACKER"
    assert ops.bake.poll() and not ops.revert.poll()
    ops.bake()
    assert ops.revert.poll()
    ops.revert()
    assert not ops.revert.poll()


def test_revert_and_in_place_bakes_keep_the_keys():
    obj = bandai_rig(30)
    original = obj.animation_data.action
    before = action_state(obj)
    obj.physics_inbetween.use_in_place = True
    obj.physics_inbetween.policy_mode = "TRACKER"
    bpy.ops.physics_inbetween.bake()
    assert obj.animation_data.action == original and action_state(obj) != before
    backup = obj.physics_inbetween.source_action
    assert backup.name == original.name + "_keys"
    assert action_state(obj, backup) == before
    bpy.ops.physics_inbetween.bake()  # again in place: reads the keys from the backup
    assert obj.physics_inbetween.source_action == backup
    bpy.ops.physics_inbetween.revert()
    assert obj.animation_data.action == backup and action_state(obj) == before


def test_mapping_presets_save_load_and_drive_the_bake(tmp_path):
    obj = cmu_rig(30)
    bpy.ops.physics_inbetween.detect_mapping()
    assert obj.physics_inbetween.mapping_preset == "cmu_fbx"
    obj.physics_inbetween.mapping[JOINT_NAMES.index("Spine")].bone = "Spine"
    path = tmp_path / "studio_rig.json"
    assert bpy.ops.physics_inbetween.save_mapping(filepath=str(path)) == {"FINISHED"}
    bpy.ops.physics_inbetween.clear_mapping()
    assert not obj.physics_inbetween.mapping
    assert bpy.ops.physics_inbetween.load_mapping(filepath=str(path)) == {"FINISHED"}
    assert mapping_dict(obj.physics_inbetween)["Spine"] == "Spine"
    obj.physics_inbetween.policy_mode = "TRACKER"
    bpy.ops.physics_inbetween.bake()
    assert json.loads(obj.physics_inbetween.report_json)["preset"] == "custom"
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something else"}')
    with pytest.raises(RuntimeError, match="not a Physics In-between rig mapping"):
        bpy.ops.physics_inbetween.load_mapping(filepath=str(bad))
    assert mapping_dict(obj.physics_inbetween)["Spine"] == "Spine"


def test_a_policy_file_is_checked_summarised_and_baked_with(tmp_path):
    obj = bandai_rig(30)
    policy = tmp_path / "zero.onnx"
    linear_policy(policy, expected_spec(default_humanoid()))
    s = obj.physics_inbetween
    s.policy_mode, s.policy_path = "FILE", str(policy)
    assert bpy.ops.physics_inbetween.check_policy() == {"FINISHED"}
    assert s.policy_summary.startswith("keys policy v1, keys every 1 s")
    assert bpy.ops.physics_inbetween.bake() == {"FINISHED"}
    assert json.loads(s.report_json)["policy"] == s.policy_summary


def test_an_in_place_bake_that_fails_while_writing_keeps_the_keys(monkeypatch):
    from blender_addon.blender import action_io

    obj = bandai_rig(30)
    obj.physics_inbetween.use_in_place = True
    obj.physics_inbetween.policy_mode = "TRACKER"
    name = obj.animation_data.action.name
    before = action_state(obj)
    real_write, calls = action_io.CurveWriter.write, []

    def failing_write(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == 3:  # two bones already overwritten
            raise RuntimeError("disk full")
        return real_write(self, *args, **kwargs)

    monkeypatch.setattr(action_io.CurveWriter, "write", failing_write)
    with pytest.raises(RuntimeError, match="disk full"):
        bpy.ops.physics_inbetween.bake()
    assert obj.animation_data.action.name == name
    assert action_state(obj) == before
    assert [a.name for a in bpy.data.actions] == [name]
