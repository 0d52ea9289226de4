"""Bakes on rigs made by Blender's own importers from real files, keys every 30 frames."""

from __future__ import annotations

import json

import bpy
import numpy as np
import pytest
from layout_stub import draw
from rigs import BANDAI_WALK, action_state, bandai_rig, cmu_rig, dense_values

from blender_addon.blender import action_io, panel, props
from blender_addon.blender.bake import bake
from blender_addon.blender.bake_logic import canonical_pose, keyframes_from_samples, map_rig
from blender_addon.blender.bake_options import BakeOptions, RandomPushSpec
from blender_addon.blender.rig_read import armature_rest, pose_samples
from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.engine import Cancelled
from blender_addon.core.keyframes import keys_every
from blender_addon.core.planner import PlannerConfig
from blender_addon.core.retarget import rotation_error_deg
from blender_addon.core.skeleton import JOINT_INDEX

RIGS = {"bandai": bandai_rig, "cmu_fbx": cmu_rig}


def _bake(obj, **kw):
    return bake(bpy.context.scene, obj, BakeOptions(policy="tracker", **kw))


def test_bandai_keys_read_in_blender_equal_the_bvh_path():
    obj = bandai_rig(30)
    rest = armature_rest(obj)
    frames = np.arange(1.0, 272.0, 30.0)
    samples = pose_samples(obj, obj.animation_data.action, action_io.assigned_slot(obj),
                           frames, rest)
    mapped = map_rig(rest, samples)
    keys = keyframes_from_samples(mapped, samples, 30.0)
    ref = keys_every(load_bvh_clip(BANDAI_WALK).clip, 1.0)
    assert mapped.calibrated and mapped.rig_map.unit_scale_m == 0.01
    assert rotation_error_deg(keys.local_quat_wxyz, ref.local_quat_wxyz).max() < 1e-3
    assert np.abs(keys.root_pos_m - ref.root_pos_m).max() < 1e-4
    knee = keys.local_quat_wxyz[:, JOINT_INDEX["LowerLeg_L"]]
    bend = knee[:, 1:] / np.linalg.norm(knee[:, 1:], axis=1, keepdims=True)
    assert np.abs(bend[:, 1]).min() > 0.95  # knees bend about +Y, as on the BVH path


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_bake_writes_one_key_per_frame_per_mapped_channel_without_nan(rig):
    obj = RIGS[rig](30)
    res = _bake(obj)
    first, last = res.summary["first_frame"], res.summary["last_frame"]
    assert first == 1.0 and (last - 1) % 30 == 0 and last > 60
    assert res.summary["preset"] == rig
    stored = json.loads(obj.physics_inbetween.report_json)  # what the panel shows
    assert len(stored["keys"]) == (last - first) // 30 + 1
    values = dense_values(obj)
    n_rot = 3 if rig == "bandai" else 4  # Euler ZXY bones vs quaternion bones
    dense = {k: v for k, v in values.items() if len(v) == res.frames}
    assert len(dense) == res.channels == 21 * n_rot + 3
    for co in dense.values():
        assert np.array_equal(co[:, 0], np.arange(first, last + 1))
        assert np.all(np.isfinite(co[:, 1]))
    assert obj.animation_data.action.name == obj.physics_inbetween.source_action.name + "_physics"


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_default_bake_leaves_the_original_action_unchanged(rig):
    obj = RIGS[rig](30)
    original = obj.animation_data.action
    before = action_state(obj)
    _bake(obj)
    _bake(obj)  # a re-bake reads the keys again and replaces the result
    assert obj.physics_inbetween.source_action == original
    assert action_state(obj, original) == before
    assert [a.name for a in bpy.data.actions] == [original.name, original.name + "_physics"]


def test_undo_restores_the_scene_before_the_bake():
    obj = bandai_rig(30)
    obj.physics_inbetween.policy_mode = "TRACKER"
    name, action = obj.name, obj.animation_data.action.name
    before = action_state(obj)
    bpy.ops.ed.undo_push(message="before bake")
    assert bpy.ops.physics_inbetween.bake("EXEC_DEFAULT", True) == {"FINISHED"}
    assert bpy.data.objects[name].animation_data.action.name == action + "_physics"
    bpy.ops.ed.undo()
    obj = bpy.data.objects[name]
    assert obj.animation_data.action.name == action
    assert [a.name for a in bpy.data.actions] == [action]
    assert action_state(obj) == before


def test_same_seed_gives_the_same_keys_and_another_seed_other_keys():
    obj = bandai_rig(30)
    pushes = RandomPushSpec(seed=3, rate_per_s=1.0, strength_n=300.0)
    runs = []
    for seed in (5, 5, 6):
        _bake(obj, seed=seed, random_pushes=pushes)
        runs.append(dense_values(obj))
    assert runs[0].keys() == runs[1].keys()
    assert all(np.array_equal(runs[0][k], runs[1][k]) for k in runs[0])
    assert any(not np.array_equal(runs[0][k], runs[2][k]) for k in runs[0])


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_written_keys_read_back_as_the_simulated_motion(rig):
    obj = RIGS[rig](30)
    res = _bake(obj)
    rest = armature_rest(obj)
    keys_action = obj.physics_inbetween.source_action
    slot = action_io.assigned_slot(obj)
    key_frames = np.array([k["frame"] for k in res.summary["keys"]])
    mapped = map_rig(rest, pose_samples(obj, keys_action, slot, key_frames, rest))
    back = pose_samples(obj, obj.animation_data.action, slot, res.frame_numbers, rest)
    root, local = canonical_pose(mapped, back)
    assert rotation_error_deg(local, res.local_quat_wxyz).max() < 0.05  # float32 curves
    assert np.abs(root - res.root_pos_m).max() < 1e-3


def test_a_planner_bake_reports_its_search_and_a_cancel_changes_nothing():
    obj = bandai_rig(30)
    s = obj.physics_inbetween
    s.use_frame_range, s.frame_start, s.frame_end = True, 1, 61  # 2 s: 20 segments
    s.budget, s.use_guided_plan = 40, False  # the unguided plans' own budget is reported
    before = action_state(obj)
    with pytest.raises(Cancelled):
        bake(bpy.context.scene, obj, props.bake_options(s), cancel=lambda: True)
    assert action_state(obj) == before and not s.report_json
    seen = []
    res = bake(bpy.context.scene, obj, props.bake_options(s), progress=seen.append)
    assert len(seen) >= 20 and seen[-1] <= 0.95
    planner = res.summary["planner"]
    assert planner["samples_per_segment"] == 40 and planner["segments"] == 20
    assert res.summary["reference"] == "kinematic"
    texts = draw(panel.PIB_PT_report).texts()
    assert any(t.startswith("planner: 40 samples, 4 kept") for t in texts)


def _expected_s() -> float:
    """The panel's expected bake time (s) for the active rig's settings."""
    line = [t for t in draw(panel.PIB_PT_policy).texts() if t.startswith("about ")]
    return float(line[0].split()[1])


def test_the_smoothing_pass_is_a_planner_choice_that_doubles_the_expected_time():
    obj = bandai_rig(30)
    s = obj.physics_inbetween
    s.use_guided_plan = False  # the estimate is the unguided plans' then

    assert ("prop", "use_refine", False) in draw(panel.PIB_PT_policy).log
    one = _expected_s()
    assert not props.bake_options(s).refine
    s.use_refine = True
    assert _expected_s() == pytest.approx(2 * one, abs=1) and props.bake_options(s).refine
    s.policy_mode = "TRACKER"  # the other controllers make one pass
    assert not props.bake_options(s).refine


def test_the_guided_first_plan_is_a_planner_choice_the_panel_prices():
    obj = bandai_rig(30)
    s = obj.physics_inbetween
    assert ("prop", "use_guided_plan", False) in draw(panel.PIB_PT_policy).log
    assert s.use_guided_plan and props.bake_options(s).guided_plan is True
    guided = _expected_s()
    misses = [t for t in draw(panel.PIB_PT_policy).texts() if "guided plan misses" in t]
    s.use_guided_plan = False
    unguided = _expected_s()
    assert guided == pytest.approx(unguided / 2, abs=1)  # half the samples
    assert float(misses[0].split()[0]) == pytest.approx(guided + unguided, abs=1)
    assert props.bake_options(s).guided_plan is False
    assert not any("guided plan" in t for t in draw(panel.PIB_PT_policy).texts())
    s.policy_mode = "TRACKER"
    assert props.bake_options(s).guided_plan is None


def test_plans_are_a_planner_choice_and_the_panel_says_what_they_may_cost():
    obj = bandai_rig(30)
    s = obj.physics_inbetween

    def texts() -> list[str]:
        return draw(panel.PIB_PT_policy).texts()

    log = draw(panel.PIB_PT_policy).log
    assert ("prop", "restarts", False) in log and ("prop", "fall_restarts", False) in log
    assert s.restarts == PlannerConfig().restarts == 2 and props.bake_options(s).restarts == 2
    assert s.fall_restarts == PlannerConfig().fall_restarts == 2
    assert props.bake_options(s).fall_restarts == 2
    assert "up to 2× where a plan misses its keys" in texts()
    assert "up to 4× where the plans fall" in texts()
    one = _expected_s()
    s.restarts, s.fall_restarts = 1, 0
    assert _expected_s() == one and not any(t.startswith("up to") for t in texts())
    s.restarts, s.fall_restarts = 3, 1
    assert "up to 3× where a plan misses its keys" in texts()
    assert "up to 4× where the plans fall" in texts()
    assert props.bake_options(s).restarts == 3 and props.bake_options(s).fall_restarts == 1
    s.policy_mode = "TRACKER"  # the other controllers plan nothing
    assert props.bake_options(s).restarts is None and props.bake_options(s).fall_restarts is None


def test_the_report_names_which_of_several_plans_was_kept():
    from blender_addon.blender.report_text import planner_line

    planner = {"samples_per_segment": 40, "kept_states": 4, "backtracks": 0, "key_retries": 1,
               "physics_steps": 2_000_000, "restart_kept": 1,
               "restarts": [{"seed": 0, "fell": False, "key_mpjpe_m": 0.2},
                            {"seed": 1, "fell": False, "key_mpjpe_m": 0.1}]}
    line = planner_line({"planner": planner})
    assert "2 plans (plan 2 kept: the standing plan closest to the keys)" in line
    planner["restarts"] = [dict(r, fell=True) for r in planner["restarts"]]
    assert "2 plans (plan 2 kept: every plan fell)" in planner_line({"planner": planner})
    assert "2 plans" not in planner_line({"planner": {k: v for k, v in planner.items()
                                                      if k != "restarts"}})
    planner["restarts"][0]["guided"] = True
    assert "2 plans (the first guided by the policy) (plan 2 kept" in planner_line(
        {"planner": planner})
    alone = {k: v for k, v in planner.items() if k != "restarts"}
    assert "guided by the policy" in planner_line({"planner": {**alone, "guide": "policy p"}})
