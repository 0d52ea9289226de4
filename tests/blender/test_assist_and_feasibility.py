"""The assist dial in the panel and the batch script, and the feasibility report after a bake,
on the Bandai walk imported by Blender's BVH importer (keys every 30 frames, 1 cm units)."""

from __future__ import annotations

import json

import bpy
import numpy as np
import pytest
from layout_stub import draw
from rigs import bandai_rig, dense_values, hips_world, move_hips_key

from blender_addon.batch import main
from blender_addon.blender import panel
from blender_addon.blender.bake import bake
from blender_addon.blender.bake_options import BakeOptions
from blender_addon.blender.props import PIB_PG_settings

MOVED_KEY = 151  # the sixth key (frame 150 of the clip, as in the core's test)


def report(obj) -> dict:
    return json.loads(obj.physics_inbetween.report_json)


def test_the_assist_slider_is_drawn_with_its_tooltip_and_limits():
    obj = bandai_rig(30)
    obj.physics_inbetween.policy_mode = "DEFAULT"
    assert ("prop", "assist", False) in draw(panel.PIB_PT_main).log
    prop = PIB_PG_settings.bl_rna.properties["assist"]
    assert prop.description.startswith("0 = fully physical")
    assert (prop.hard_min, prop.hard_max, prop.default) == (0.0, 1.0, 0.0)


def test_the_planner_is_the_default_and_hides_the_assist_it_does_not_take():
    obj = bandai_rig(30)
    assert obj.physics_inbetween.policy_mode == "PLANNER"
    assert ("prop", "assist", False) not in draw(panel.PIB_PT_main).log
    with pytest.raises(ValueError, match="the planner is fully physical and takes no assist"):
        BakeOptions(assist=0.5).check()


def test_assist_zero_bakes_exactly_the_default_and_assist_one_changes_and_costs():
    obj = bandai_rig(30)
    bake(bpy.context.scene, obj, BakeOptions(policy="tracker"))  # no assist given at all
    default = dense_values(obj)
    s = obj.physics_inbetween
    s.policy_mode, s.assist = "TRACKER", 0.0
    assert bpy.ops.physics_inbetween.bake() == {"FINISHED"}
    zero = dense_values(obj)
    assert zero.keys() == default.keys()
    assert all(np.array_equal(zero[k], default[k]) for k in default)
    rep = report(obj)
    assert rep["assist"] == 0.0 and rep["assist_peak_bw"] == 0.0
    assert "assist 0 (fully physical)" in draw(panel.PIB_PT_report).texts()

    s.assist = 1.0
    assert bpy.ops.physics_inbetween.bake() == {"FINISHED"}
    rep = report(obj)
    assert any(not np.array_equal(dense_values(obj)[k], default[k]) for k in default)
    assert rep["assist"] == 1.0 and rep["fall_frames"] == []  # the walk is carried through
    assert 0.0 < rep["assist_mean_bw"] <= rep["assist_peak_bw"] <= 1.0 + 1e-9
    assert (f"assist 1.00: mean {rep['assist_mean_bw']:.2f}, peak "
            f"{rep['assist_peak_bw']:.2f} body weights") in draw(panel.PIB_PT_report).texts()


def test_a_key_moved_1_5_m_is_named_in_the_report_and_the_real_keys_are_not():
    obj = bandai_rig(30)
    s = obj.physics_inbetween
    s.policy_mode, s.assist = "TRACKER", 1.0
    bpy.ops.physics_inbetween.bake()
    assert report(obj)["infeasible_key_frames"] == []
    assert "every key within what a body can do" in draw(panel.PIB_PT_report).texts()
    bpy.ops.physics_inbetween.revert()

    before = hips_world(obj, MOVED_KEY)
    move_hips_key(obj, MOVED_KEY, (150.0, 0.0, 0.0))  # 1.5 m to the side of a walk along -Y
    assert np.allclose(hips_world(obj, MOVED_KEY) - before, (150.0, 0.0, 0.0), atol=1e-3)
    assert bpy.ops.physics_inbetween.bake() == {"FINISHED"}
    rep = report(obj)
    assert MOVED_KEY in rep["infeasible_key_frames"]
    item = next(f for f in rep["feasibility"] if f["end_frame"] == MOVED_KEY)
    assert item["start_frame"] == MOVED_KEY - 30
    assert item["suggestion"].startswith(f"key at frame {MOVED_KEY} ")
    assert len(rep["feasibility"]) == 9  # one per key interval
    lines = draw(panel.PIB_PT_report).log
    flagged = [t for k, t, alert in lines if k == "label" and alert]
    assert any(t.startswith("keys asking too much: frames ") and str(MOVED_KEY) in t
               for t in flagged)
    assert any(t.startswith(f"key at frame {MOVED_KEY} ") for t in flagged)  # the suggestion


def test_batch_assist_is_used_recorded_and_printed(scene, tmp_path, capsys):
    path, name, _ = scene
    rep_path = tmp_path / "report.json"
    assert main(["batch.py", str(path), "--armature", name, "--out", str(tmp_path / "o.blend"),
                 "--policy", "none", "--assist", "0.5", "--report", str(rep_path)]) == 0
    rep = json.loads(rep_path.read_text())
    assert rep["assist"] == 0.5 and 0.0 < rep["assist_mean_bw"] <= rep["assist_peak_bw"]
    assert len(rep["feasibility"]) == 9 and rep["infeasible_key_frames"] == []
    assert report(bpy.data.objects[name])["assist"] == 0.5  # also on the armature
    out = capsys.readouterr().out
    assert f"assist 0.50: mean {rep['assist_mean_bw']:.2f}, peak" in out


def test_batch_prints_the_feasibility_warnings_of_a_moved_key(tmp_path, capsys):
    obj = bandai_rig(30)
    move_hips_key(obj, MOVED_KEY, (150.0, 0.0, 0.0))
    path = tmp_path / "moved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    rep_path = tmp_path / "report.json"
    assert main(["batch.py", str(path), "--armature", obj.name, "--out",
                 str(tmp_path / "o.blend"), "--policy", "none", "--report", str(rep_path)]) == 0
    rep = json.loads(rep_path.read_text())
    assert rep["assist"] == 0.0 and MOVED_KEY in rep["infeasible_key_frames"]
    captured = capsys.readouterr()
    assert "keys asking too much at frames" in captured.out
    assert f"warning: key at frame {MOVED_KEY} " in captured.err


@pytest.mark.parametrize("value", ["1.5", "-0.1", "nan"])
def test_batch_assist_outside_zero_to_one_exits_2_and_saves_nothing(scene, tmp_path, capsys,
                                                                    value):
    path, name, _ = scene
    out = tmp_path / "never.blend"
    assert main(["batch.py", str(path), "--armature", name, "--out", str(out), "--policy",
                 "none", "--assist", value]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: assist must be between 0 and 1, got {float(value):g}"
    assert not out.exists()
