"""The sampling planner: physical, deterministic, on its feet where PD alone falls, pushable.

Short clips and small budgets keep these to seconds; the figures of whole clips at the default
budget come from ``scripts/planner_eval.py`` (the results page).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from fixture_paths import BANDAI_10S

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.defaults import CONTROL_HZ, default_humanoid
from blender_addon.core.engine import inbetween
from blender_addon.core.errors import UserError
from blender_addon.core.keyframes import keys_every
from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE, KinematicModel
from blender_addon.core.planner import PlannerConfig, PlanStats, SamplingPlanner
from blender_addon.core.planner_cost import jerk_cost, rms_jerk_m_s3
from blender_addon.core.reference import engine_reference
from blender_addon.core.request import InbetweenRequest, run
from blender_addon.core.sim import Push, SimulationBlowUp


def _one_plan(**kwargs) -> PlannerConfig:
    """One whole plan: these tests look inside a plan (restarts have tests of their own)."""
    return PlannerConfig(restarts=1, fall_restarts=0, **kwargs)


def _keys(seconds: int):
    clip = load_bvh_clip(BANDAI_10S).clip  # a held-out style (elderly) in the style split
    n = seconds * 30 + 1
    return keys_every(clip.cut(0, n), 1.0)


@pytest.fixture(scope="module")
def walk_2s():
    keys = _keys(2)
    reference, kind, _ = engine_reference(keys, "kinematic", KinematicModel(DEFAULT_KINEMATIC_FILE))
    assert kind == "kinematic"
    return keys, reference


def _plan(walk, samples=30, threads=None, seed=0, pushes=None):
    keys, reference = walk
    planner = SamplingPlanner(default_humanoid(),
                              _one_plan(samples=samples, threads=threads))
    return inbetween(keys, controller=planner, humanoid=default_humanoid(), reference=reference,
                     seed=seed, pushes=pushes)


def _planner_inputs(walk):
    """(steps, reference qpos [steps + 1], qvel, PD base [steps]) of ``SamplingPlanner.plan``."""
    keys, reference = walk
    from blender_addon.core.features import reference_qpos_qvel
    from blender_addon.core.sim import BatchSim

    steps = int(round(keys.duration_s * CONTROL_HZ))
    sim = BatchSim(default_humanoid(), 1, threads=1)
    root, rot = reference.root_pos_m[:steps + 2], reference.local_quat_wxyz[:steps + 2]
    qpos, qvel = reference_qpos_qvel(sim.model, sim.layout, root, rot, CONTROL_HZ)
    base = sim.actuators.ctrl_from_pose(rot[1:steps + 1])
    sim.close()
    return steps, qpos, qvel, base


def test_the_planner_is_deterministic_per_seed_and_the_same_on_one_and_two_threads(walk_2s):
    one = _plan(walk_2s, threads=1).sim_clip
    two = _plan(walk_2s, threads=2).sim_clip
    other = _plan(walk_2s, threads=2, seed=1).sim_clip
    np.testing.assert_array_equal(one.root_pos_m, two.root_pos_m)
    np.testing.assert_array_equal(one.local_quat_wxyz, two.local_quat_wxyz)
    assert not np.array_equal(one.root_pos_m, other.root_pos_m)


@pytest.mark.parametrize("config, push_n", [
    (_one_plan(samples=30, key_retries=0), 0.0),
    (_one_plan(samples=30, key_retries=2, key_tolerance_m=0.0), 0.0),
    # every key missed "far" too: 1 + 2 replans each
    (_one_plan(samples=30, key_retries=1, key_tolerance_m=0.0, key_far_m=0.0,
                   key_far_retries=2), 0.0),
    (_one_plan(samples=30, key_retries=2, key_tolerance_m=0.0), 900.0),  # and dead ends
    (_one_plan(samples=30, key_retries=0, contact_timeconst_s=0.0085), 0.0),
    (_one_plan(samples=30, key_retries=0, refine_samples=30), 0.0),  # a second pass
    (_one_plan(samples=30, key_retries=0, refine_samples=30), 900.0),
])
def test_the_committed_motion_is_exactly_what_mujoco_simulates_from_its_controls(walk_2s, config,
                                                                               push_n):
    planner = SamplingPlanner(default_humanoid(), config)
    steps, qpos, qvel, base = _planner_inputs(walk_2s)
    xfrc, spec = None, mujoco.mjtState.mjSTATE_CTRL
    if push_n:
        sub, chest = planner.substeps, planner.model.body("Chest").id
        xfrc = np.zeros((steps * sub, planner.model.nbody, 6))
        xfrc[12 * sub:18 * sub, chest, 0] = push_n  # 0.4-0.6 s, forwards
        xfrc = xfrc.reshape(len(xfrc), -1)
        spec |= mujoco.mjtState.mjSTATE_XFRC_APPLIED
    *_, plan = planner.plan(qpos[0], qvel[0], base, qpos[1:steps + 1], qvel[1:steps + 1],
                            np.array([29, 59]), xfrc)
    start = planner.start_state(qpos[0], qvel[0])
    state, _ = mujoco.rollout.rollout(planner.model, mujoco.MjData(planner.model), start[None],
                                      plan.ctrl[None], control_spec=spec)
    replayed = state[0, planner.substeps - 1::planner.substeps, 1:1 + planner.model.nq]
    assert plan.ctrl.shape[0] == steps * planner.substeps
    far = config.key_far_retries if config.key_far_m == 0.0 else 0
    # tolerance 0: both keys, each time
    assert plan.stats.key_retries == 2 * (config.key_retries + far) * (config.key_retries > 0)
    if push_n:  # the push ends every candidate: the replay goes through dead ends too
        assert plan.stats.backtracks > 0
    if push_n and config.refine_samples:  # the second pass gave up at its first dead end
        assert not plan.stats.refined
        assert len(plan.stats.dead_ends_s) == plan.stats.backtracks + 1
    np.testing.assert_array_equal(replayed, plan.qpos[1:])


def test_the_plan_reports_the_offsets_its_controls_carry_over_the_base(walk_2s):
    config = _one_plan(samples=30, key_retries=0, smooth_targets=False)
    planner = SamplingPlanner(default_humanoid(), config)
    steps, qpos, qvel, base = _planner_inputs(walk_2s)
    *_, plan = planner.plan(qpos[0], qvel[0], base, qpos[1:steps + 1], qvel[1:steps + 1],
                            np.array([29, 59]))
    nu, per_segment = base.shape[1], config.segment_steps * planner.substeps
    assert plan.offsets.shape == (steps // config.segment_steps, nu)
    # held targets, a step ramp: every physics step of a segment is the base + its offset
    carried = plan.ctrl[:, :nu] - np.repeat(base, planner.substeps, axis=0)
    np.testing.assert_allclose(carried, np.repeat(plan.offsets, per_segment, axis=0),
                               rtol=0, atol=1e-12)
    assert np.all(plan.offsets[:, planner.sigma == 0] == 0)  # the arms follow the reference
    assert np.abs(plan.offsets[:, planner.sigma > 0]).max() > 0.05


def test_a_second_pass_smooths_the_motion_and_is_dropped_when_it_costs_more(walk_2s):
    keys, reference = walk_2s

    def plan(**kwargs):
        planner = SamplingPlanner(default_humanoid(), _one_plan(
            samples=30, key_retries=0, refine_jerk=0.0, **kwargs))
        progress = []
        res = inbetween(keys, controller=planner, humanoid=default_humanoid(),
                        reference=reference, progress=progress.append)
        return res, res.report.to_dict()["planner"], progress

    def roughness(res):  # the rotations' third difference: jerk's proxy
        return np.abs(np.diff(res.sim_clip.local_quat_wxyz, n=3, axis=0)).mean()

    one, one_stats, _ = plan()
    two, two_stats, progress = plan(refine_samples=60)
    assert two_stats["refined"] and not two.report.fell
    # kept: it tracks no worse and misses the keys by no more than the first plan (+ 1 cm)
    assert two_stats["pass_costs"][1] <= two_stats["pass_costs"][0]
    assert two_stats["pass_key_root_m"][1] <= two_stats["pass_key_root_m"][0] + 0.01
    strict, strict_stats, _ = plan(refine_samples=60, refine_key_slack_m=-1.0)  # never close enough
    assert not strict_stats["refined"] and strict_stats["pass_costs"] == two_stats["pass_costs"]
    np.testing.assert_array_equal(strict.sim_clip.local_quat_wxyz, one.sim_clip.local_quat_wxyz)
    assert roughness(two) < 0.8 * roughness(one)
    assert two_stats["physics_steps"] > 2 * one_stats["physics_steps"]  # both passes counted
    assert progress == sorted(progress) and progress[-1] == 1.0
    # at this budget the second pass falls (its dead ends cost far more): the first plan stays
    kept, kept_stats, _ = plan(refine_samples=30)
    assert not kept_stats["refined"] and kept_stats["physics_steps"] > one_stats["physics_steps"]
    np.testing.assert_array_equal(kept.sim_clip.local_quat_wxyz, one.sim_clip.local_quat_wxyz)


def test_the_second_pass_offset_memory_acts_in_the_second_pass_only(walk_2s):
    keys, reference = walk_2s

    def plan(**kwargs):
        planner = SamplingPlanner(default_humanoid(), _one_plan(samples=30, key_retries=0,
                                                                    **kwargs))
        res = inbetween(keys, controller=planner, humanoid=default_humanoid(),
                        reference=reference)
        return res.sim_clip.local_quat_wxyz, res.report.to_dict()["planner"]

    one, _ = plan()
    np.testing.assert_array_equal(plan(refine_offset_memory=0.5)[0], one)  # no second pass
    _, fresh = plan(refine_samples=60)
    _, held = plan(refine_samples=60, refine_offset_memory=0.5)
    # another second pass (at this budget its plan costs more and the first one stays)
    assert (held["physics_steps"], held["refined"]) != (fresh["physics_steps"], fresh["refined"])


def test_stiffer_contacts_let_the_feet_sink_less_into_the_floor(walk_2s):
    keys, reference = walk_2s
    depth = []
    for timeconst_s in (0.015, 0.0085):
        config = _one_plan(samples=30, key_retries=0, contact_timeconst_s=timeconst_s)
        planner = SamplingPlanner(default_humanoid(), config)
        assert np.all(planner.model.geom_solref[:, 0] == timeconst_s)
        res = inbetween(keys, controller=planner, humanoid=default_humanoid(),
                        reference=reference)
        assert not res.report.fell
        depth.append(res.report.max_penetration_m)
    assert depth[1] < 0.6 * depth[0], depth


def test_replanning_missed_keys_brings_the_root_closer_to_them(walk_2s):
    keys, reference = walk_2s

    def key_root_m(**kwargs):
        planner = SamplingPlanner(default_humanoid(), _one_plan(samples=30, **kwargs))
        report = inbetween(keys, controller=planner, humanoid=default_humanoid(),
                           reference=reference).report.to_dict()
        return report["mean_key_root_error_m"], report["planner"]["key_retries"]

    plain, none = key_root_m(key_retries=0)
    retried, count = key_root_m(key_retries=3, key_tolerance_m=0.02)
    assert none == 0 and count > 0
    assert retried < plain


def test_the_planner_stays_up_where_pd_on_the_same_reference_falls():
    keys = _keys(3)
    reference, _, _ = engine_reference(keys, "kinematic", KinematicModel(DEFAULT_KINEMATIC_FILE))
    from blender_addon.core.controllers import KeyTracker

    tracker = KeyTracker()
    tracker.velocity_lead_s = SamplingPlanner.velocity_lead_s  # the planner's own base targets
    pd = inbetween(keys, controller=tracker, humanoid=default_humanoid(), reference=reference)
    assert pd.report.fell
    planned = _plan((keys, reference), samples=200)
    assert not planned.report.fell
    assert planned.report.to_dict()["mean_key_mpjpe_m"] < 0.25
    stats = planned.report.to_dict()["planner"]
    assert stats["samples"] >= 100 * stats["segments"]
    assert stats["physics_steps"] == stats["samples"] * 3 * 8 or stats["redone_segments"] or \
        stats["backtracks"]


def test_a_push_moves_the_planned_character(walk_2s):
    calm = _plan(walk_2s).sim_clip.root_pos_m
    push = [Push("Hips", 0.5, 0.2, (0.0, 1.0, 0.0), 300.0)]
    pushed = _plan(walk_2s, pushes=push).sim_clip.root_pos_m
    after = int(0.8 * CONTROL_HZ)  # 0.3 s after the push began
    moved = pushed[after, :2] - calm[after, :2]
    assert moved[1] > 0.03  # along the push, by centimetres


def test_every_candidate_blowing_up_is_a_simulation_blow_up(walk_2s):
    with pytest.raises(SimulationBlowUp, match="every one of"):
        _plan(walk_2s, pushes=[Push("Chest", 0.4, 0.2, (1.0, 0.0, 0.0), 1e7)])


@pytest.mark.parametrize("kwargs, message", [
    (dict(assist=0.5), "the planner is fully physical"),
    (dict(budget=5), "at least 20"),
    (dict(controller="tracker", budget=100), "applies to the planner only"),
    (dict(policy_file="x.onnx", guided_plan=False), "applies only to the policy controller"),
    (dict(controller="tracker", policy_file="x.onnx"), "applies only to the policy controller"),
    (dict(controller="tracker", guided_plan=False), "guides the planner only"),
    (dict(controller="tracker", guide=True), "guides the planner only"),
    (dict(controller="tracker", planner_config=PlannerConfig()),
     "configuration applies to the planner only"),
    (dict(controller="teleport"), "not one of planner, policy, tracker"),
    (dict(controller="tracker", restarts=2), "restarts .* apply to the planner only"),
    (dict(restarts=0), "restarts .*1-8"),
    (dict(controller="tracker", fall_restarts=1), "fall restarts .* apply to the planner only"),
    (dict(fall_restarts=9), "fall restarts .*0-8"),
])
def test_a_request_the_planner_cannot_take_is_refused_before_anything_runs(walk_2s, kwargs,
                                                                           message):
    with pytest.raises(UserError, match=message):
        next(run(InbetweenRequest(walk_2s[0], **kwargs)))


def test_the_request_plans_by_default_on_the_learned_reference(walk_2s):
    # the unguided plans' budget (the guided first plan's, half of it, is tested below)
    *_, result = run(InbetweenRequest(walk_2s[0], budget=30, guided_plan=False))
    report = result.report.to_dict()
    assert report["controller"] == SamplingPlanner.name
    assert report["reference"] == "kinematic"
    assert report["planner"]["samples_per_segment"] == 30
    assert report["planner"]["kept_states"] == 3
    *_, tuned = run(InbetweenRequest(walk_2s[0], budget=30, guided_plan=False,
                                     planner_config=_one_plan(samples=99, key_retries=0)))
    assert tuned.report.to_dict()["planner"]["samples_per_segment"] == 30  # the budget wins
    assert tuned.report.to_dict()["planner"]["key_retries"] == 0
    costs = report["planner"]["cost_per_key"]
    assert len(costs) == len(report["keys"]) - 1 and all(0.0 <= c < 1e4 for c in costs)


def test_a_partial_key_aims_only_at_the_joints_it_sets(walk_2s):
    from blender_addon.core.features import reference_qpos_qvel
    from blender_addon.core.planner_cost import reference_readings
    from blender_addon.core.skeleton import JOINT_INDEX

    _, reference = walk_2s
    planner = SamplingPlanner(default_humanoid(), _one_plan(samples=30))
    qpos, qvel = reference_qpos_qvel(planner.model, planner.layout, reference.root_pos_m[:3],
                                     reference.local_quat_wxyz[:3], CONTROL_HZ)
    ref = reference_readings(planner.model, qpos, qvel)
    bent = qpos.copy()
    bent[:, planner.layout.qpos_adr["LowerLeg_L"]] += 0.3
    sim = reference_readings(planner.model, bent, qvel)
    at_key = np.array([False, False, True])
    every = np.ones((3, len(JOINT_INDEX)), dtype=bool)
    no_knee = every.copy()
    no_knee[:, JOINT_INDEX["LowerLeg_L"]] = False
    between = planner.cost(sim, ref, np.zeros(3, dtype=bool))
    full = planner.cost(sim, ref, at_key, every)
    assert full[2] > between[2]  # a full key pulls the knee back
    assert planner.cost(sim, ref, at_key, no_knee)[2] == pytest.approx(between[2], rel=1e-12)
    np.testing.assert_allclose(planner.cost(sim, ref, at_key), full, rtol=1e-12)
    no_hips = every.copy()
    no_hips[:, 0] = False  # a key that does not set the hips does not aim the root
    moved = qpos.copy()
    moved[:, planner.layout.qpos_adr["Hips"]] += 0.2
    far = reference_readings(planner.model, moved, qvel)
    assert planner.cost(far, ref, at_key, no_hips)[2] < planner.cost(far, ref, at_key, every)[2]


def test_the_knee_noise_option_sets_the_knees_sampling_only():
    humanoid = default_humanoid()
    plain = SamplingPlanner(humanoid, _one_plan(samples=30))
    narrow = SamplingPlanner(humanoid, _one_plan(samples=30, knee_noise_rad=0.15))
    knees = [first for name, first in zip(plain.actuators.joints, plain.actuators.first)
             if name in ("LowerLeg_L", "LowerLeg_R")]
    assert len(knees) == 2
    np.testing.assert_allclose(plain.sigma[knees], 0.25)
    np.testing.assert_allclose(narrow.sigma[knees], 0.15)
    rest = np.ones(len(plain.sigma), dtype=bool)
    rest[knees] = False
    np.testing.assert_array_equal(plain.sigma[rest], narrow.sigma[rest])


def test_the_jerk_cost_reads_the_third_difference_and_needs_three_steps_of_history():
    fps, n_joints = 30.0, 22
    t = np.arange(6)[:, None] / fps
    rng = np.random.default_rng(0)
    a, v, c = (rng.normal(size=(1, 3 * n_joints)) for _ in range(3))
    smooth = a * t**2 + v * t + c  # constant acceleration: no jerk
    assert np.allclose(jerk_cost(smooth[None, :3], smooth[None, 3:], 1.0, 100.0), 0.0, atol=1e-6)
    j = 200.0  # m/s³ along x of every joint
    cubic = smooth + np.tile([1.0, 0.0, 0.0], n_joints) * j * t**3 / 6
    cost = jerk_cost(cubic[None, :3], cubic[None, 3:], 0.5, 100.0)
    assert cost.shape == (1, 3)
    assert np.allclose(cost, 0.5 * (j / 100.0) ** 2, rtol=1e-6)
    assert np.allclose(jerk_cost(cubic[None, :3], cubic[None, 3:], 0.5, 400.0),
                       0.5 * (j / 400.0) ** 2, rtol=1e-6)
    tail = cubic[None, :3].copy()
    tail[:, 0] = np.nan  # the first step's difference reaches before the clip's start
    assert np.allclose(jerk_cost(tail, cubic[None, 3:], 0.5, 100.0), [[0.0, 2.0, 2.0]],
                       rtol=1e-6)
    assert rms_jerk_m_s3(cubic) == pytest.approx(j, rel=1e-6)
    assert rms_jerk_m_s3(smooth) == pytest.approx(0.0, abs=1e-3)


def test_the_jerk_cost_keeps_smoother_states_and_a_share_chosen_on_tracking_alone(walk_2s):
    from mujoco import rollout

    from blender_addon.core.planner import _Runner
    from blender_addon.core.planner_cost import reference_readings

    steps, qpos, qvel, base = _planner_inputs(walk_2s)
    ref_q, ref_v = qpos[1:steps + 1], qvel[1:steps + 1]
    at_key = np.zeros(steps, bool)

    def second_segment(share, jerk_weight):
        planner = SamplingPlanner(default_humanoid(), PlannerConfig(
            samples=200, refine_jerk_kept_share=share))
        ref = reference_readings(planner.model, ref_q, ref_v)
        runner = _Runner(planner, rollout, base, ref, at_key, None, None, jerk=jerk_weight)
        try:
            root = planner._root_beam(planner.start_state(qpos[0], qvel[0]), qpos[0], qvel[0],
                                      planner.actuators.nu)
            first = runner.segment(root, 0, 3, 200, np.random.default_rng(0), PlanStats())
            beam = runner._search(first, 3, 6, 200, np.random.default_rng(1), PlanStats())
            return beam, runner.jerk_scale, first
        finally:
            runner.close()

    plain, scale, first = second_segment(1.0, 0.0)
    smooth, _, _ = second_segment(1.0, 2.0)
    half, _, _ = second_segment(0.5, 2.0)

    def jerk_of(beam):  # each kept state's jerk cost over the segment (its 3 steps), weight 1
        return jerk_cost(first.tail[beam.parent], beam.tail, 1.0, scale).sum(axis=1)

    assert jerk_of(smooth).mean() < 0.8 * jerk_of(plain).mean()
    # the same 200 candidates (the cost draws nothing): half kept as `smooth` keeps them, the
    # rest as `plain` keeps them among the others
    def ids(beam):  # a candidate is its parent and its offset
        return np.column_stack([beam.parent, beam.offset])

    k = len(half.cost) // 2
    np.testing.assert_array_equal(ids(half)[:k], ids(smooth)[:k])
    rest = [row for row in ids(plain) if not any(np.array_equal(row, h) for h in ids(half)[:k])]
    np.testing.assert_array_equal(ids(half)[k:], np.array(rest)[:len(half.cost) - k])


def test_restarts_keep_the_plan_of_the_seed_closest_to_the_keys(walk_2s):
    """Two whole plans from seeds 3 and 4: the result is, bit for bit, the one-plan run of the
    seed whose poses hit the keys closer, and the report lists both plans."""
    from blender_addon.core.metrics import key_errors

    keys, reference = walk_2s

    def plan(seed, restarts=1, restart_above_m=0.0):
        config = PlannerConfig(samples=30, key_retries=0, restarts=restarts,
                               restart_above_m=restart_above_m)
        return inbetween(keys, controller=SamplingPlanner(default_humanoid(), config),
                         humanoid=default_humanoid(), reference=reference, seed=seed)

    singles = [plan(3), plan(4)]
    misses = [float(np.mean(key_errors(r.clip, keys)["key_mpjpe_m"][1:])) for r in singles]
    assert misses[0] != misses[1]  # two seeds, two plans
    both = plan(3, restarts=2)
    kept = int(np.argmin(misses))
    np.testing.assert_array_equal(both.sim_qpos, singles[kept].sim_qpos)
    report = both.report.to_dict()
    planner = report["planner"]
    assert report["seed"] == 3 + kept and planner["restart_kept"] == kept
    assert [r["seed"] for r in planner["restarts"]] == [3, 4]
    assert [r["key_mpjpe_m"] for r in planner["restarts"]] == pytest.approx(misses, abs=1e-5)
    steps = [r.report.to_dict()["planner"]["physics_steps"] for r in singles]
    assert planner["physics_steps"] == sum(steps)  # the bake's whole cost
    # a first plan within reach of the keys is kept alone
    near = plan(3, restarts=2, restart_above_m=misses[0] + 1e-6)
    np.testing.assert_array_equal(near.sim_qpos, singles[0].sim_qpos)
    assert "restarts" not in near.report.to_dict()["planner"]
    far = plan(3, restarts=2, restart_above_m=misses[0] - 1e-6)
    assert len(far.report.to_dict()["planner"]["restarts"]) == 2


def test_a_fall_loses_to_any_standing_plan_whatever_its_key_error(walk_2s, monkeypatch):
    """A plan that fell is never kept over one that stood, even if its poses at the keys were
    closer (a fall at the last key can still land near it)."""
    from blender_addon.core import engine

    keys, reference = walk_2s
    config = PlannerConfig(samples=30, key_retries=0, restarts=2, restart_above_m=0.0,
                           max_backtracks=0)
    planner = SamplingPlanner(default_humanoid(), config)
    real = engine._planned

    def first_falls(run, planner, seed):
        motion = yield from real(run, planner, seed)
        if seed == 0:
            motion.fall_times_s.append(1.0)  # as if this plan had fallen
        return motion

    monkeypatch.setattr(engine, "_planned", first_falls)
    result = inbetween(keys, controller=planner, humanoid=default_humanoid(),
                       reference=reference, seed=0)
    planner_report = result.report.to_dict()["planner"]
    assert [r["fell"] for r in planner_report["restarts"]] == [True, False]
    assert planner_report["restart_kept"] == 1 and not result.report.fell


@pytest.mark.parametrize("restarts, fall_restarts, falling, seeds", [
    (1, 2, 2, [0, 1, 2]), (1, 1, 2, [0, 1]), (1, 0, 2, [0]), (2, 1, 9, [0, 1, 2])])
def test_plans_after_falls_go_on_while_every_plan_fell(walk_2s, monkeypatch, restarts,
                                                       fall_restarts, falling, seeds):
    """After the ``restarts`` plans, plans that all fell are planned again from the next seed,
    up to ``fall_restarts`` more; the first that stands ends it, whatever its key error. The
    progress bar never goes back and ends at 1."""
    from blender_addon.core import engine

    keys, reference = walk_2s
    config = PlannerConfig(samples=30, key_retries=0, restarts=restarts, restart_above_m=0.0,
                           fall_restarts=fall_restarts, max_backtracks=0)
    real = engine._planned

    def seeds_below_falling_fall(run, planner, seed):
        motion = yield from real(run, planner, seed)
        if seed < falling:
            motion.fall_times_s.append(1.0)  # as if this plan had fallen
        return motion

    monkeypatch.setattr(engine, "_planned", seeds_below_falling_fall)
    progress = []
    result = inbetween(keys, controller=SamplingPlanner(default_humanoid(), config),
                       humanoid=default_humanoid(), reference=reference, seed=0,
                       progress=progress.append)
    report = result.report.to_dict()
    tried = report["planner"].get("restarts", [{"seed": 0, "fell": True}])
    assert [r["seed"] for r in tried] == seeds
    assert result.report.fell == (seeds[-1] < falling)
    if not result.report.fell:
        assert report["seed"] == seeds[-1]
    assert progress == sorted(progress) and progress[-1] == 1.0 and max(progress[:-1]) < 1.0


def test_a_guided_first_plan_is_kept_where_it_is_close_enough_else_the_closest_of_all(walk_2s):
    """The guided first plan is, bit for bit, the guided planner's one-plan run at its own
    noise; it is kept alone within ``restart_above_m`` of the keys, else the unguided plans
    follow and the plan closest to the keys of all is kept, every plan in the report."""
    from blender_addon.core.metrics import key_errors
    from blender_addon.core.request import load_policy

    keys, reference = walk_2s
    policy = load_policy(None)

    def plan(above_m, first=True, guide=None, samples=30, noise_scale=1.0):
        config = PlannerConfig(samples=samples, key_retries=0, restarts=1, fall_restarts=0,
                               restart_above_m=above_m, guided_share=20 / 30,
                               noise_scale=noise_scale, guided_noise_scale=0.5)
        planner = SamplingPlanner(default_humanoid(), config, guide,
                                  policy if first else None)
        return inbetween(keys, controller=planner, humanoid=default_humanoid(),
                         reference=reference, seed=2)

    guided = plan(0.0, first=False, guide=policy, samples=20, noise_scale=0.5)
    unguided = plan(0.0, first=False)
    misses = [float(np.mean(key_errors(r.clip, keys)["key_mpjpe_m"][1:]))
              for r in (guided, unguided)]
    assert misses[0] != misses[1]
    near = plan(10.0)
    np.testing.assert_array_equal(near.sim_qpos, guided.sim_qpos)
    assert "restarts" not in near.report.to_dict()["planner"]
    both = plan(0.0)
    kept = int(np.argmin(misses))
    np.testing.assert_array_equal(both.sim_qpos, (guided, unguided)[kept].sim_qpos)
    report = both.report.to_dict()["planner"]
    assert report["restart_kept"] == kept
    assert [(r["seed"], r.get("guided", False)) for r in report["restarts"]] == [(2, True),
                                                                                  (2, False)]
    assert report["physics_steps"] == sum(r.report.to_dict()["planner"]["physics_steps"]
                                          for r in (guided, unguided))
