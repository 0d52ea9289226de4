"""Windows of a clip's planner inputs: planning on from a state reached another way."""

from __future__ import annotations

import numpy as np
from fixture_paths import BANDAI_10S

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.defaults import CONTROL_HZ, default_humanoid
from blender_addon.core.engine import inbetween, planner_inputs
from blender_addon.core.keyframes import keys_every
from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE, KinematicModel
from blender_addon.core.planner import PlannerConfig, SamplingPlanner
from blender_addon.core.reference import engine_reference
from blender_addon.core.request import load_policy


def _walk(seconds: int):
    keys = keys_every(load_bvh_clip(BANDAI_10S).clip.cut(0, seconds * 30 + 1), 1.0)
    reference, _, _ = engine_reference(keys, "kinematic", KinematicModel(DEFAULT_KINEMATIC_FILE))
    return keys, reference


def test_a_window_cuts_the_reference_and_counts_its_keys_from_its_start():
    keys, reference = _walk(3)
    planner = SamplingPlanner(default_humanoid(), PlannerConfig(samples=20, threads=1))
    inputs = planner_inputs(keys, planner, default_humanoid(), reference)
    assert inputs.steps == 90 and list(inputs.key_steps) == [29, 59, 89]
    whole = inputs.window(0)
    assert len(whole["base_ctrl"]) == 90 and len(whole["ref_qpos"]) == 90
    w = inputs.window(40, 30)
    np.testing.assert_array_equal(w["base_ctrl"], inputs.base_ctrl[40:70])
    np.testing.assert_array_equal(w["ref_qpos"], inputs.ref_qpos[41:71])
    assert list(w["key_steps"]) == [19]  # the key at 2 s ends the window's 20th step
    assert list(inputs.window(80, 30)["key_steps"]) == [9]  # cut at the clip's end
    assert len(inputs.window(80, 30)["base_ctrl"]) == 10
    assert w["guide"] is None and w["xfrc"] is None


def test_a_window_plans_on_from_a_stepped_runs_state_with_the_guide_on_the_clips_clock():
    keys, reference = _walk(2)
    humanoid = default_humanoid()
    policy = load_policy(None, humanoid)
    stepped = inbetween(keys, controller=policy, humanoid=humanoid, reference=reference)
    planner = SamplingPlanner(humanoid, PlannerConfig(samples=20, key_retries=0, threads=1),
                              policy)
    inputs = planner_inputs(keys, planner, humanoid, reference)
    start = 21
    w = inputs.window(start, 15)
    # the shifted guide asks the policy what the whole clip's guide asks at the same time
    states = np.stack([planner.start_state(stepped.sim_qpos[start + j], stepped.sim_qvel[start + j])
                       for j in range(2)])
    np.testing.assert_array_equal(w["guide"].residual(states, 3),
                                  inputs.guide.residual(states, start + 3))
    assert not np.array_equal(w["guide"].residual(states, 3), inputs.guide.residual(states, 3))
    *_, plan = planner.plan(stepped.sim_qpos[start], stepped.sim_qvel[start], seed=0, **w)
    assert plan.qpos.shape[0] == 16 and plan.offsets.shape[0] == 5
    np.testing.assert_array_equal(plan.qpos[0], stepped.sim_qpos[start])


def test_the_inputs_carry_the_pushes_a_stepped_run_felt_and_a_window_cuts_them():
    keys, reference = _walk(4)
    humanoid = default_humanoid()
    stepped = inbetween(keys, humanoid=humanoid, reference=reference, random_push_seed=3)
    pushes = stepped.report.pushes
    assert pushes
    planner = SamplingPlanner(humanoid, PlannerConfig(samples=20, key_retries=0, threads=1))
    inputs = planner_inputs(keys, planner, humanoid, reference, pushes)
    sub, chest = inputs.substeps, planner.model.body("Chest").id
    forces = inputs.xfrc.reshape(inputs.steps, sub, planner.model.nbody, 6)
    for s in range(inputs.steps):
        active = [p for p in pushes if p.active(s / CONTROL_HZ + 1e-9)]
        want = sum((p.force_n() for p in active), np.zeros(3))
        np.testing.assert_allclose(forces[s, :, chest, :3], np.broadcast_to(want, (sub, 3)))
    assert np.count_nonzero(forces[:, :, np.arange(planner.model.nbody) != chest]) == 0
    assert np.count_nonzero(forces) > 0
    first = int(np.ceil(pushes[0].start_s * CONTROL_HZ))
    start = first - 3
    w = inputs.window(start, 15)
    np.testing.assert_array_equal(w["xfrc"], inputs.xfrc[start * sub:(start + 15) * sub])
    # the push acts in the window's plan: the same state and seed plan elsewhere without it
    plain = planner_inputs(keys, planner, humanoid, reference).window(start, 15)
    *_, pushed_plan = planner.plan(stepped.sim_qpos[start], stepped.sim_qvel[start], seed=0, **w)
    *_, plain_plan = planner.plan(stepped.sim_qpos[start], stepped.sim_qvel[start], seed=0,
                                  **plain)
    assert not np.allclose(pushed_plan.qpos[-1], plain_plan.qpos[-1], atol=1e-3)
