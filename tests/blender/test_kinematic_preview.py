"""The kinematic preview mode: the learned in-betweener (the tiny test model) through the same
rig mapping and the same non-destructive output as the physics bake, in the panel and the
batch script."""

from __future__ import annotations

import json

import bpy
import numpy as np
import pytest
from layout_stub import draw
from policy_fixtures import linear_policy
from rigs import BANDAI_LONG_WALK, TINY_KINEMATIC, action_state, bandai_rig, dense_values

import blender_addon.core.kinematic_model as kinematic_model
from blender_addon.batch import main
from blender_addon.blender import panel
from blender_addon.core.defaults import default_humanoid, expected_spec


def kinematic_rig(seconds: int = 10):
    """The 15.5 s Bandai walk, keys every 30 frames, baked over its first ``seconds``."""
    obj = bandai_rig(30, path=BANDAI_LONG_WALK)
    s = obj.physics_inbetween
    s.mode, s.kinematic_path = "KINEMATIC", str(TINY_KINEMATIC)
    s.use_frame_range, s.frame_start, s.frame_end = True, 1, 1 + 30 * seconds
    return obj


def test_kinematic_bake_of_10_s_writes_a_new_action_and_keeps_the_original():
    obj = kinematic_rig(10)
    original = obj.animation_data.action
    before = action_state(obj)
    keys_before = dense_values(obj)
    assert bpy.ops.physics_inbetween.bake() == {"FINISHED"}
    baked = obj.animation_data.action
    assert baked.name == original.name + "_kinematic"
    assert action_state(obj, original) == before
    rep = json.loads(obj.physics_inbetween.report_json)
    assert rep["mode"] == "kinematic" and rep["controller"] == "kinematic model tiny_kinematic.onnx"
    assert (rep["first_frame"], rep["last_frame"]) == (1.0, 301.0)
    assert rep["key_frames"] == [1.0 + 30 * i for i in range(11)]
    assert 0.0 < rep["model_time_s"] < 1.0  # the preview aims at ≤ 0.2 s; a loaded CI box varies
    values = dense_values(obj)
    dense = {k: v for k, v in values.items() if len(v) == 301}
    assert len(dense) == 21 * 3 + 3  # every mapped Euler channel and the hips' location
    for co in dense.values():
        assert np.array_equal(co[:, 0], np.arange(1.0, 302.0)) and np.all(np.isfinite(co))
    hips = [k for k in dense if k[0] == 'pose.bones["Hips"].location']
    for k in hips:  # the model passes through the keys: the hips sit on their keys
        src = keys_before[k]
        at = np.isin(src[:, 0], np.arange(1.0, 302.0, 30.0))
        assert np.allclose(dense[k][src[at, 0].astype(int) - 1, 1], src[at, 1], atol=0.05)
    between = dense[hips[2]][15, 1]  # frame 16, half-way to the second key
    assert not np.isclose(between, keys_before[hips[2]][0, 1], atol=1.0)  # it moves (cm)
    texts = draw(panel.PIB_PT_report).texts()
    assert f"kinematic preview (no physics), model time {rep['model_time_s']:.3f} s" in texts


def test_physics_and_kinematic_results_sit_side_by_side_and_revert_to_the_keys():
    obj = kinematic_rig(3)
    original = obj.animation_data.action
    s = obj.physics_inbetween
    s.mode, s.policy_mode = "PHYSICS", "TRACKER"
    bpy.ops.physics_inbetween.bake()
    s.mode = "KINEMATIC"
    bpy.ops.physics_inbetween.bake()
    bpy.ops.physics_inbetween.bake()  # a re-bake replaces its own result only
    assert sorted(a.name for a in bpy.data.actions) == sorted(
        [original.name, original.name + "_kinematic", original.name + "_physics"])
    assert obj.animation_data.action.name == original.name + "_kinematic"
    bpy.ops.physics_inbetween.revert()
    assert obj.animation_data.action == original


def test_panel_shows_the_mode_and_hides_the_physics_only_settings():
    obj = bandai_rig(30)
    obj.physics_inbetween.policy_mode = "TRACKER"  # the planner takes no assist
    main_log = draw(panel.PIB_PT_main).log
    assert ("prop", "mode", False) in main_log and ("prop", "assist", False) in main_log
    assert ("prop", "policy_mode", False) in draw(panel.PIB_PT_policy).log
    obj.physics_inbetween.mode = "KINEMATIC"
    assert ("prop", "assist", False) not in draw(panel.PIB_PT_main).log
    policy_log = draw(panel.PIB_PT_policy).log
    assert ("prop", "kinematic_path", False) in policy_log
    assert ("prop", "policy_mode", False) not in policy_log
    assert "pushes apply to the physics mode only" in draw(panel.PIB_PT_pushes).texts()


def test_a_missing_bundled_model_is_named_and_nothing_changes(tmp_path, monkeypatch):
    missing = tmp_path / "assets" / "kinematic.onnx"
    monkeypatch.setattr(kinematic_model, "DEFAULT_KINEMATIC_FILE", missing)
    obj = kinematic_rig(3)
    obj.physics_inbetween.kinematic_path = ""
    before = action_state(obj)
    with pytest.raises(RuntimeError, match=f"the bundled {missing} is missing"):
        bpy.ops.physics_inbetween.bake()
    assert [a.name for a in bpy.data.actions] == [obj.animation_data.action.name]
    assert action_state(obj) == before and not obj.physics_inbetween.report_json


@pytest.mark.parametrize("which, needle", [
    ("missing", "nowhere.onnx does not exist"),
    ("policy", "is a physics policy"),
    ("junk", "junk.onnx is not a readable ONNX model"),
])
def test_a_bad_kinematic_model_file_is_reported_and_nothing_changes(tmp_path, which, needle):
    path = tmp_path / {"missing": "nowhere", "policy": "policy", "junk": "junk"}[which]
    path = path.with_suffix(".onnx")
    if which == "policy":
        linear_policy(path, expected_spec(default_humanoid()))
    elif which == "junk":
        path.write_bytes(b"not a model")
    obj = kinematic_rig(3)
    obj.physics_inbetween.kinematic_path = str(path)
    actions = [a.name for a in bpy.data.actions]
    with pytest.raises(RuntimeError, match=needle):
        bpy.ops.physics_inbetween.bake()
    assert [a.name for a in bpy.data.actions] == actions


def test_batch_kinematic_mode_bakes_prints_and_records_the_model_time(tmp_path, capsys):
    name = bandai_rig(30, path=BANDAI_LONG_WALK).name
    scene = tmp_path / "long_walk.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene), copy=True)
    out, rep_path = tmp_path / "preview.blend", tmp_path / "report.json"
    assert main(["batch.py", str(scene), "--armature", name, "--out", str(out), "--mode",
                 "kinematic", "--kinematic-model", str(TINY_KINEMATIC), "--report",
                 str(rep_path)]) == 0
    rep = json.loads(rep_path.read_text())
    assert rep["mode"] == "kinematic" and rep["model_time_s"] > 0
    # the report rounds the model time to 0.1 ms; the phase timings are not rounded
    assert rep["timings_s"]["simulate_s"] >= rep["model_time_s"] - 0.5e-4
    printed = capsys.readouterr().out
    assert f"kinematic preview, no physics; model time {rep['model_time_s']:.3f} s" in printed
    bpy.ops.wm.open_mainfile(filepath=str(out))
    assert bpy.data.objects[name].animation_data.action.name.endswith("_kinematic")


@pytest.mark.parametrize("extra, needle", [
    (["--mode", "kinematic", "--assist", "0.5", "--push", "61:Chest:1,0,0:200"],
     "--push, --assist only apply to --mode physics"),
    (["--mode", "kinematic", "--policy", "none"], "--policy only apply to --mode physics"),
    (["--mode", "kinematic", "--refine"], "--refine only apply to --mode physics"),
    (["--mode", "kinematic", "--restarts", "2"], "--restarts only apply to --mode physics"),
    (["--mode", "kinematic", "--fall-restarts", "1"],
     "--fall-restarts only apply to --mode physics"),
    (["--kinematic-model", str(TINY_KINEMATIC)], "--kinematic-model only applies to --mode "
     "kinematic"),
    (["--mode", "kinematic", "--kinematic-model", "nowhere.onnx"], "nowhere.onnx does not "
     "exist"),
])
def test_batch_kinematic_bad_input_exits_2_and_saves_nothing(scene, tmp_path, capsys, extra,
                                                             needle):
    path, name, _ = scene
    out = tmp_path / "never.blend"
    assert main(["batch.py", str(path), "--armature", name, "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err
    assert not out.exists()
