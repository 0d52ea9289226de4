"""The physics mode's reference (the keys' slerp or the kinematic model's motion) in the panel,
the bake and the batch script; and the key-spacing warning of each mode."""

from __future__ import annotations

import json

import bpy
import numpy as np
import pytest
from layout_stub import draw
from rigs import BANDAI_LONG_WALK, TINY_KINEMATIC, action_state, bandai_rig, dense_values

import blender_addon.core.kinematic_model as kinematic_model
from blender_addon.batch import main
from blender_addon.blender import panel
from blender_addon.blender.bake_options import KINEMATIC_INTERVAL_S, spacing_checks
from blender_addon.blender.props import bake_options
from blender_addon.blender.report_text import report_lines


def reference_rig(reference: str = "KINEMATIC", seconds: int = 3):
    """The long Bandai walk, keys every 30 frames, the key tracker, the first ``seconds``."""
    obj = bandai_rig(30, path=BANDAI_LONG_WALK)
    s = obj.physics_inbetween
    s.policy_mode, s.reference, s.kinematic_path = "TRACKER", reference, str(TINY_KINEMATIC)
    s.use_frame_range, s.frame_start, s.frame_end = True, 1, 1 + 30 * seconds
    return obj


def baked_channels(obj) -> dict:
    """The channels the bake wrote: one key per frame of 1–91."""
    return {k: v for k, v in dense_values(obj).items() if len(v) == 91}


def test_the_learned_reference_changes_the_motion_keeps_the_keys_and_is_reported():
    obj = reference_rig("SLERP")
    original = obj.animation_data.action
    before = action_state(obj)
    assert bpy.ops.physics_inbetween.bake() == {"FINISHED"}
    rep = json.loads(obj.physics_inbetween.report_json)
    assert rep["reference"] == "slerp" and rep["reference_followed"]
    slerp = baked_channels(obj)
    obj.physics_inbetween.reference = "KINEMATIC"
    assert bpy.ops.physics_inbetween.bake() == {"FINISHED"}  # replaces the slerp result
    assert obj.animation_data.action.name == original.name + "_physics"
    assert sorted(a.name for a in bpy.data.actions) == sorted(
        [original.name, original.name + "_physics"])
    assert action_state(obj, original) == before
    rep = json.loads(obj.physics_inbetween.report_json)
    assert rep["mode"] == "physics" and rep["reference"] == "kinematic"
    assert rep["reference_followed"] and rep["reference_warnings"] == []
    learned = baked_channels(obj)
    assert learned.keys() == slerp.keys() and len(learned) == 21 * 3 + 3
    for co in learned.values():
        assert np.array_equal(co[:, 0], np.arange(1.0, 92.0)) and np.all(np.isfinite(co))
    moved = max(float(np.abs(learned[k][:, 1] - slerp[k][:, 1]).max()) for k in learned)
    assert moved > 1.0  # degrees or cm: the tracker followed another motion
    texts = draw(panel.PIB_PT_report).texts()
    assert "reference: learned motion (kinematic model)" in texts


def test_a_policy_trained_on_the_learned_reference_gets_it_unless_the_user_picks(tmp_path):
    """"As the policy was trained" (the default) reads the policy file's reference; Check
    Policy shows it to the panel; an explicit pick wins."""
    from policy_fixtures import linear_policy

    from blender_addon.core.defaults import default_humanoid, expected_spec

    policy = tmp_path / "tracking_kin.onnx"
    linear_policy(policy, expected_spec(default_humanoid(), observation="tracking",
                                        reference="kinematic", key_interval_s=(1 / 30, 1 / 30)))
    obj = reference_rig("POLICY", seconds=2)
    s = obj.physics_inbetween
    s.policy_mode, s.policy_path = "FILE", str(policy)
    assert bpy.ops.physics_inbetween.check_policy() == {"FINISHED"}
    assert s.policy_reference == "kinematic"
    assert bpy.ops.physics_inbetween.bake() == {"FINISHED"}
    assert json.loads(s.report_json)["reference"] == "kinematic"
    s.reference = "SLERP"
    assert bpy.ops.physics_inbetween.bake() == {"FINISHED"}
    assert json.loads(s.report_json)["reference"] == "slerp"


def test_the_reference_is_built_from_the_keys_the_engine_gets(monkeypatch):
    """Same keys (rig mapping, times) for the reference and the engine; the model's motion is
    what reaches the engine."""
    import blender_addon.core.engine as engine
    import blender_addon.core.reference as reference

    seen = {}
    real_engine, real_ref = engine.run_inbetween, reference.engine_reference

    def spy_engine(keys, **kw):
        seen["engine_keys"], seen["reference"] = keys, kw["reference"]
        return real_engine(keys, **kw)

    def spy_reference(keys, kind, model=None, fps=30.0, **kw):
        seen["reference_keys"] = keys
        return real_ref(keys, kind, model, fps, **kw)

    monkeypatch.setattr(engine, "run_inbetween", spy_engine)
    monkeypatch.setattr(reference, "engine_reference", spy_reference)
    obj = reference_rig("KINEMATIC", seconds=2)
    assert bpy.ops.physics_inbetween.bake() == {"FINISHED"}
    keys, ref = seen["engine_keys"], seen["reference"]
    assert seen["reference_keys"] is keys
    assert np.allclose(keys.times_s - keys.times_s[0], [0.0, 1.0, 2.0])
    assert np.isclose(ref.times_s[0], keys.times_s[0]) and len(ref.times_s) == 61
    at_keys = np.searchsorted(ref.times_s, keys.times_s - 1e-9)
    assert np.allclose(ref.root_pos_m[at_keys], keys.root_pos_m, atol=1e-5)
    model = kinematic_model.KinematicModel(TINY_KINEMATIC)
    dense = model.inbetween(keys, out_fps=30.0).clip
    assert np.allclose(ref.root_pos_m, dense.root_pos_m)
    assert json.loads(obj.physics_inbetween.report_json)["reference"] == "kinematic"


def test_the_policy_panel_offers_the_reference_and_its_model_in_physics_mode_only():
    obj = bandai_rig(30)
    s = obj.physics_inbetween
    s.policy_mode = "DEFAULT"  # the bundled policy
    log = draw(panel.PIB_PT_policy).log
    assert ("prop", "reference", False) in log and ("prop", "kinematic_path", False) not in log
    assert s.reference == "POLICY" and bake_options(s).reference is None  # the policy's own
    s.policy_reference = "kinematic"  # what Check Policy found in the file
    assert ("prop", "kinematic_path", False) in draw(panel.PIB_PT_policy).log
    s.policy_reference = "slerp"
    s.reference = "KINEMATIC"
    log = draw(panel.PIB_PT_policy).log
    assert ("prop", "reference", False) in log and ("prop", "kinematic_path", False) in log
    assert bake_options(s).reference == "kinematic"
    s.mode = "KINEMATIC"
    assert ("prop", "reference", False) not in draw(panel.PIB_PT_policy).log
    assert bake_options(s).reference is None  # the preview simulates nothing
    prop = s.bl_rna.properties["reference"]
    assert "key tracker" in prop.description and "tracking policy" in prop.description
    assert [i.name for i in prop.enum_items] == ["As the policy was trained", "Slerp of the keys",
                                                 "Learned motion (kinematic model)"]


def test_a_missing_bundled_model_for_the_reference_is_named_and_nothing_changes(
        tmp_path, monkeypatch):
    missing = tmp_path / "assets" / "kinematic.onnx"
    monkeypatch.setattr(kinematic_model, "DEFAULT_KINEMATIC_FILE", missing)
    obj = reference_rig("KINEMATIC")
    obj.physics_inbetween.kinematic_path = ""
    assert "no bundled model kinematic.onnx: choose a file" in draw(panel.PIB_PT_policy).texts()
    before = action_state(obj)
    with pytest.raises(RuntimeError, match=f"the learned reference needs a model file: the "
                                           f"bundled {missing} is missing"):
        bpy.ops.physics_inbetween.bake()
    assert [a.name for a in bpy.data.actions] == [obj.animation_data.action.name]
    assert action_state(obj) == before and not obj.physics_inbetween.report_json


def test_a_corrupt_model_for_the_reference_is_reported_and_nothing_changes(tmp_path):
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    obj = reference_rig("KINEMATIC")
    obj.physics_inbetween.kinematic_path = str(junk)
    before = action_state(obj)
    with pytest.raises(RuntimeError, match="junk.onnx is not a readable ONNX model"):
        bpy.ops.physics_inbetween.bake()
    assert [a.name for a in bpy.data.actions] == [obj.animation_data.action.name]
    assert action_state(obj) == before and not obj.physics_inbetween.report_json


def test_batch_reference_kinematic_bakes_and_records_it(tmp_path, capsys):
    name = bandai_rig(30, path=BANDAI_LONG_WALK).name
    scene = tmp_path / "long_walk.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene), copy=True)
    out, rep_path = tmp_path / "learned.blend", tmp_path / "report.json"
    assert main(["batch.py", str(scene), "--armature", name, "--out", str(out), "--policy",
                 "none", "--reference", "kinematic", "--kinematic-model", str(TINY_KINEMATIC),
                 "--report", str(rep_path)]) == 0
    rep = json.loads(rep_path.read_text())
    assert rep["mode"] == "physics" and rep["reference"] == "kinematic"
    assert "kinematic reference; assist 0" in capsys.readouterr().out
    bpy.ops.wm.open_mainfile(filepath=str(out))
    assert bpy.data.objects[name].animation_data.action.name.endswith("_physics")


@pytest.mark.parametrize("extra, needle", [
    (["--mode", "kinematic", "--reference", "kinematic"],
     "--reference only apply to --mode physics"),
    (["--mode", "kinematic", "--reference", "kinematic", "--kinematic-model",
      str(TINY_KINEMATIC)], "--reference only apply to --mode physics"),
    (["--reference", "slerp", "--kinematic-model", str(TINY_KINEMATIC)],
     "--kinematic-model only applies to --mode kinematic or --reference kinematic"),
    (["--reference", "kinematic", "--kinematic-model", "nowhere.onnx"],
     "nowhere.onnx does not exist"),
    (["--reference", "learned"], "invalid choice: 'learned'"),
])
def test_batch_reference_bad_input_exits_2_and_saves_nothing(scene, tmp_path, capsys, extra,
                                                             needle):
    path, name, _ = scene
    out = tmp_path / "never.blend"
    assert main(["batch.py", str(path), "--armature", name, "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err.split("error: ", 1)[-1]
    assert not out.exists()


def spacing_warnings(obj) -> list[str]:
    return [t for t in draw(panel.PIB_PT_main).texts() if "spacing" in t]


def test_half_second_keys_warn_for_the_policy_but_not_the_planner_or_the_kinematic_preview():
    obj = bandai_rig(15)  # 30 fps: keys every 0.5 s
    assert spacing_warnings(obj) == []  # the planner, on the learned reference's 0.5-2 s
    obj.physics_inbetween.policy_mode = "DEFAULT"  # a policy trained for keys every 1 s
    assert spacing_warnings(obj) == [
        "key spacing differs from the policy's 1 s at frames 16, 31, 46, 61, 76, 91, 106, 121 "
        "and 10 more"]
    obj.physics_inbetween.mode = "KINEMATIC"
    assert spacing_warnings(obj) == []


@pytest.mark.parametrize("every, frames", [(6, "7, 13, 19"), (75, "76, 151, 226")])
def test_keys_outside_half_to_two_seconds_warn_in_the_kinematic_preview(every, frames):
    obj = bandai_rig(every)  # 30 fps: keys every 0.2 s or 2.5 s
    obj.physics_inbetween.mode = "KINEMATIC"
    warning = spacing_warnings(obj)
    assert len(warning) == 1
    assert warning[0].startswith(f"key spacing differs from the kinematic model's 0.5–2 s at "
                                 f"frames {frames}")


def test_the_learned_reference_adds_the_kinematic_models_range_in_physics_mode():
    assert KINEMATIC_INTERVAL_S == (0.5, 2.0)
    frames = np.arange(1.0, 200.0, 90.0)  # 3 s apart at 30 fps
    info, slerp = spacing_checks(frames, 30.0, "physics", "slerp", (0.5, 4.0))
    assert info.count == 3 and slerp == []
    _, learned = spacing_checks(frames, 30.0, "physics", "kinematic", (0.5, 4.0))
    assert learned == ["learned reference: key spacing differs from the kinematic model's "
                       "0.5–2 s at frames 91, 181"]
    _, preview = spacing_checks(frames, 30.0, "kinematic", "slerp", (0.5, 4.0))
    assert preview == ["key spacing differs from the kinematic model's 0.5–2 s at frames 91, "
                       "181"]


def test_report_lines_say_a_keys_only_policy_does_not_follow_the_reference():
    summary = {"action": "a_physics", "first_frame": 1.0, "last_frame": 31.0,
               "wall_time_s": 0.1, "policy": "p", "mode": "physics", "fall_frames": [],
               "mean_key_error_cm": 1.0, "reference": "kinematic", "reference_followed": False,
               "reference_warnings": [], "assist": 0.0, "unreached_key_frames": [],
               "infeasible_key_frames": [], "keys": [], "feasibility": []}
    texts = [line.text for line in report_lines(summary)]
    assert ("reference: learned motion (kinematic model) (not used: the policy sees the keys "
            "only)") in texts
