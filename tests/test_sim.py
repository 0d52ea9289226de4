"""The humanoid and batched simulation: standing, pushes, determinism, falls, blow-ups."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from blender_addon.core.humanoid import HINGE_AXES, build_humanoid
from blender_addon.core.kinematics import pose_to_qpos, standing_pose
from blender_addon.core.rotations import quat_from_axis_angle
from blender_addon.core.sim import ActuatorLayout, BatchSim, Push, SimulationBlowUp, random_pushes
from blender_addon.core.skeleton import JOINT_INDEX, JOINT_NAMES


def _standing_sim(humanoid, n=1, threads=1, lift_m=0.0):
    sim = BatchSim(humanoid, n, threads=threads)
    root, rot = standing_pose(humanoid.skeleton)
    root = root + np.array([0.0, 0.0, lift_m])
    qpos = pose_to_qpos(sim.layout, root, rot)[0]
    for i in range(n):
        sim.reset(i, qpos)
    return sim, np.tile(sim.actuators.ctrl_from_pose(rot), (n, 1))


def test_humanoid_is_human_sized_and_compiles(default_humanoid):
    model = default_humanoid.compile()
    assert 55.0 <= model.body_subtreemass[1] <= 80.0
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.nu == 42 and model.nv == 48
    assert np.all(model.dof_armature[6:] > 0)


def test_model_hash_is_stable_and_changes_with_the_body(default_humanoid):
    again = build_humanoid(default_humanoid.skeleton)
    assert again.model_hash == default_humanoid.model_hash
    taller = build_humanoid(default_humanoid.skeleton.scaled(1.1))
    assert taller.model_hash != default_humanoid.model_hash
    assert taller.compile().body_subtreemass[1] > default_humanoid.compile().body_subtreemass[1]


def test_humanoid_stands_still_for_ten_seconds_under_pd(default_humanoid):
    sim, ctrl = _standing_sim(default_humanoid)
    start = sim.datas[0].xpos[1].copy()
    for _ in range(300):
        sim.step(ctrl)
        assert not sim.fallen(0.5, 1.0)[0]
    assert np.linalg.norm(sim.datas[0].xpos[1] - start) < 0.05


def test_push_changes_momentum_by_the_applied_impulse(default_humanoid):
    # in the air, so the floor's friction cannot take momentum away
    sim, ctrl = _standing_sim(default_humanoid, lift_m=5.0)
    model, data = sim.model, sim.datas[0]
    mass = model.body_subtreemass[1]

    def momentum():
        mujoco.mj_subtreeVel(model, data)
        return mass * data.subtree_linvel[1, :2].copy()

    before = momentum()
    sim.pushes[0] = [Push("Hips", 0.0, 0.2, (1.0, 0.5, 0.0), 200.0)]
    for _ in range(9):  # 0.3 s: the whole push and a bit
        sim.step(ctrl)
    impulse = np.array([1.0, 0.5]) / np.linalg.norm([1.0, 0.5]) * 200.0 * 0.2
    change = momentum() - before
    assert np.linalg.norm(change - impulse) < 0.1 * np.linalg.norm(impulse)


def test_two_threads_step_exactly_like_one(default_humanoid):
    results = []
    for threads in (1, 2):
        sim, ctrl = _standing_sim(default_humanoid, n=4, threads=threads)
        for i in range(4):
            sim.pushes[i] = random_pushes(i, 2.0, start_s=0.0, interval_s=(0.3, 0.6))
        for _ in range(30):
            sim.step(ctrl)
        results.append(sim.qpos())
        sim.close()
    assert np.array_equal(results[0], results[1])
    assert not np.allclose(results[0][0], results[0][1])  # different pushes, different motion


def test_random_pushes_depend_on_the_seed():
    a, b = random_pushes(1, 20.0), random_pushes(1, 20.0)
    assert a == b and len(a) >= 4
    assert random_pushes(2, 20.0) != a
    assert all(150.0 <= p.magnitude_n <= 300.0 and p.duration_s == 0.2 for p in a)


def test_lying_on_the_floor_counts_as_a_fall(default_humanoid):
    sim, ctrl = _standing_sim(default_humanoid)
    sim.datas[0].qvel[0] = 3.0  # shove it over
    fell = False
    for _ in range(90):
        sim.step(ctrl * 0.0)
        fell = fell or bool(sim.fallen(0.45, 0.8)[0])
    assert fell


def test_a_body_on_the_floor_flags_that_character_alone(default_humanoid):
    sim, ctrl = _standing_sim(default_humanoid, n=4)
    sim.datas[2].qvel[0] = 3.0  # shove one over
    ever = np.zeros(4, dtype=bool)
    for _ in range(90):
        sim.step(ctrl)
        ever |= sim.fallen(-1.0, -1.0)  # no height test: contacts alone
    assert ever.tolist() == [False, False, True, False]


def test_absurd_velocities_raise_a_blow_up_naming_the_character(default_humanoid):
    sim, ctrl = _standing_sim(default_humanoid, n=2)
    sim.datas[1].qvel[:] = 1e6
    with pytest.raises(SimulationBlowUp, match="character 1"):
        sim.step(ctrl)


def test_non_finite_targets_raise_a_blow_up(default_humanoid):
    sim, ctrl = _standing_sim(default_humanoid)
    ctrl[0, 3] = np.nan
    with pytest.raises(SimulationBlowUp, match="non-finite"):
        sim.step(ctrl)


def test_pd_targets_put_each_joints_rotation_in_its_own_actuators(default_humanoid):
    layout = ActuatorLayout.of(default_humanoid)
    rng = np.random.default_rng(3)
    rot = np.tile([1.0, 0.0, 0.0, 0.0], (2, len(JOINT_NAMES), 1))
    want = np.zeros((2, layout.nu))
    for name, a in zip(layout.joints, layout.first):
        k = JOINT_INDEX[name]
        if name in HINGE_AXES:
            axis = np.asarray(HINGE_AXES[name], dtype=float)
            angle = rng.uniform(-1.5, 1.5, 2)
            rot[:, k] = quat_from_axis_angle(axis[None] / np.linalg.norm(axis) * angle[:, None])
            want[:, a] = angle
        else:
            vec = rng.uniform(-0.8, 0.8, (2, 3))
            rot[:, k] = quat_from_axis_angle(vec)
            want[:, a:a + 3] = vec
    got = layout.ctrl_from_pose(rot)
    assert np.allclose(got, want, atol=1e-9)
    # Frames stacked in any batch shape give each frame's own targets.
    assert np.array_equal(layout.ctrl_from_pose(rot[None])[0], got)
    assert np.array_equal(layout.ctrl_from_pose(rot[1]), got[1])


def test_pose_and_joint_velocities_read_from_qpos_qvel_joint_by_joint(default_humanoid):
    from blender_addon.core.features import _local_ang_vel
    from blender_addon.core.humanoid import HINGE_AXES
    from blender_addon.core.kinematics import QposLayout, qpos_to_pose
    from blender_addon.core.rotations import quat_from_axis_angle, quat_normalize
    from blender_addon.core.skeleton import JOINT_INDEX

    layout = QposLayout.of(default_humanoid)
    rng = np.random.default_rng(4)
    qpos, qvel = rng.normal(size=(5, layout.nq)), rng.normal(size=(5, layout.nv))
    root, local = qpos_to_pose(layout, qpos)
    ang = _local_ang_vel(layout, qvel)
    seen = set()
    for name, adr in layout.qpos_adr.items():
        k, v = JOINT_INDEX[name], layout.qvel_adr[name]
        kind = layout.kind[name]
        seen.add(kind)
        if kind == "free":
            assert np.array_equal(root, qpos[:, adr:adr + 3])
            want, want_w = qpos[:, adr + 3:adr + 7], qvel[:, v + 3:v + 6]
        elif kind == "ball":
            want, want_w = qpos[:, adr:adr + 4], qvel[:, v:v + 3]
        else:
            axis = np.asarray(HINGE_AXES[name]) / np.linalg.norm(HINGE_AXES[name])
            want = quat_from_axis_angle(qpos[:, adr:adr + 1] * axis)
            want_w = qvel[:, v:v + 1] * axis
        assert np.array_equal(local[:, k], quat_normalize(want)), name
        assert np.array_equal(ang[:, k], want_w), name
    assert seen == {"free", "ball", "hinge"}
