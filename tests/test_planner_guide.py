"""The policy as the planner's guide: a correction from every candidate's own state."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
from fixture_paths import BANDAI_10S

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.defaults import CONTROL_HZ, default_humanoid
from blender_addon.core.features import features_from_datas, joint_body_ids, reference_qpos_qvel
from blender_addon.core.keyframes import keys_every
from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE, KinematicModel
from blender_addon.core.observation import observe
from blender_addon.core.planner import PlannerConfig, SamplingPlanner
from blender_addon.core.planner_guide import PolicyGuide
from blender_addon.core.reference import engine_reference
from blender_addon.core.request import InbetweenRequest, load_policy, run


def _inputs(planner, reference, steps):
    """Start state, reference states and PD base of the planner's own simulation."""
    root, rot = reference.root_pos_m[:steps + 1], reference.local_quat_wxyz[:steps + 1]
    qpos, qvel = reference_qpos_qvel(planner.model, planner.layout, root, rot, CONTROL_HZ)
    base = planner.actuators.ctrl_from_pose(rot[1:])
    return qpos, qvel, base


def _walk_planner(frames: int, config: PlannerConfig):
    """The bundled walk's first ``frames``' reference, the humanoid, the bundled policy and a
    planner guided by it."""
    keys = keys_every(load_bvh_clip(BANDAI_10S).clip.cut(0, frames), 1.0)
    reference, _, _ = engine_reference(keys, "kinematic", KinematicModel(DEFAULT_KINEMATIC_FILE))
    humanoid = default_humanoid()
    policy = load_policy(None, humanoid)
    return reference, humanoid, policy, SamplingPlanner(humanoid, config, policy)


def test_a_guided_plan_asks_the_policy_at_every_step_of_every_candidate_and_replays():
    config = PlannerConfig(samples=30, key_retries=0, threads=1)
    reference, humanoid, policy, planner = _walk_planner(61, config)
    steps = 60
    qpos, qvel, base = _inputs(planner, reference, steps)
    on_body = reference.on_skeleton(humanoid.skeleton)
    obs_keys = replace(on_body, times_s=on_body.times_s - on_body.times_s[0])
    guide = PolicyGuide(policy, planner.model, planner.layout, obs_keys, base)
    args = (qpos[0], qvel[0], base, qpos[1:], qvel[1:], np.array([29, 59]))
    *_, guided = planner.plan(*args, guide=guide)
    *_, plain = planner.plan(*args)
    assert guide.evaluations == guided.stats.samples * config.segment_steps
    assert not np.array_equal(guided.qpos, plain.qpos)
    start = planner.start_state(qpos[0], qvel[0])
    state, _ = mujoco.rollout.rollout(planner.model, mujoco.MjData(planner.model), start[None],
                                      guided.ctrl[None], control_spec=mujoco.mjtState.mjSTATE_CTRL)
    replayed = state[0, planner.substeps - 1::planner.substeps, 1:1 + planner.model.nq]
    np.testing.assert_array_equal(replayed, guided.qpos[1:])


def test_the_request_guides_the_planner_with_the_bundled_policy():
    clip = load_bvh_clip(BANDAI_10S).clip
    keys = keys_every(clip.cut(0, 31), 1.0)
    *_, result = run(InbetweenRequest(keys, budget=20, guide=True))
    assert result.report.to_dict()["planner"]["guide"] == "policy policy.onnx"
    *_, plain = run(InbetweenRequest(keys, budget=20, guided_plan=False))
    assert plain.report.to_dict()["planner"]["guide"] is None


def test_the_guides_observation_is_the_one_after_a_full_forward_pass():
    # the guide skips collision and the constraint solve: the observation must not change
    reference, humanoid, policy, planner = _walk_planner(31, PlannerConfig(samples=8, threads=1))
    qpos, qvel, base = _inputs(planner, reference, 30)
    guide = PolicyGuide(policy, planner.model, planner.layout, reference.on_skeleton(
        humanoid.skeleton), base)
    rng = np.random.default_rng(0)
    states = np.stack([planner.start_state(q, v) for q, v in zip(qpos[:8], qvel[:8])])
    states[:, 1:] += rng.normal(0, 0.02, states[:, 1:].shape)  # and in contact, off balance
    got = guide.observation(states, 5)
    datas = [mujoco.MjData(planner.model) for _ in states]
    for d, s in zip(datas, states):
        mujoco.mj_setState(planner.model, d, s, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        mujoco.mj_forward(planner.model, d)
    feats = features_from_datas(planner.model, datas, planner.layout,
                                joint_body_ids(planner.model))
    want = observe(feats, guide.obs_keys, np.full(len(states), 5 / CONTROL_HZ))
    np.testing.assert_array_equal(got, want)


def test_a_jerk_cost_in_the_guided_plan_acts_there_only():
    def plans(jerk):
        config = PlannerConfig(samples=30, key_retries=0, threads=1, guided_jerk=jerk)
        reference, humanoid, policy, planner = _walk_planner(31, config)
        qpos, qvel, base = _inputs(planner, reference, 30)
        guide = PolicyGuide(policy, planner.model, planner.layout, reference.on_skeleton(
            humanoid.skeleton), base)
        args = (qpos[0], qvel[0], base, qpos[1:], qvel[1:], np.array([29]))
        *_, guided = planner.plan(*args, guide=guide)
        *_, plain = planner.plan(*args)
        return guided, plain

    (guided0, plain0), (guided2, plain2) = plans(0.0), plans(2.0)
    np.testing.assert_array_equal(plain0.qpos, plain2.qpos)  # unguided: the weight is ignored
    assert not np.array_equal(guided0.qpos, guided2.qpos)
