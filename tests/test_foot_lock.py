"""Foot locking holds each predicted stance foot still by leg IK and touches nothing else: the
planted joint stops sliding over a whole contact, keys and the upper body stay bit for bit,
knees still bend about their own axis (the simulated knee is a hinge)."""

from __future__ import annotations

import numpy as np
from fixture_paths import BANDAI_WALK

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.foot_lock import lock_feet, pin_offsets_xy
from blender_addon.core.keyframes import keys_every
from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE, KinematicModel
from blender_addon.core.metrics import joint_positions
from blender_addon.core.rotations import axis_angle_from_quat
from blender_addon.core.skeleton import JOINT_INDEX, JOINT_NAMES


def _walk_keys(frames: int):
    """Keys every 1 s on the first ``frames`` (30 fps) of a real walk."""
    clip = load_bvh_clip(BANDAI_WALK).clip.resampled(30.0)
    return keys_every(clip.cut(0, frames), 1.0)


def test_a_sliding_point_is_held_at_its_median_and_faded_in_and_out():
    xy = np.stack([np.linspace(0.0, 0.9, 10), np.zeros(10)], axis=1)
    contact = np.zeros(10, dtype=bool)
    contact[2:7] = True
    offset, weight = pin_offsets_xy(xy, contact, np.zeros(10, dtype=bool), taper=1,
                                    max_hold_m=1.0)
    held = xy + weight[:, None] * offset
    np.testing.assert_allclose(held[3:6, 0], 0.4)  # the median of frames 2-6
    assert weight[2] == weight[6] == 0.5 and weight[:2].sum() == weight[7:].sum() == 0.0
    fixed = np.zeros(10, dtype=bool)
    fixed[5] = True  # a key inside the contact: held where the key has it
    offset, weight = pin_offsets_xy(xy, contact, fixed, taper=1, max_hold_m=1.0)
    np.testing.assert_allclose((xy + weight[:, None] * offset)[3:6, 0], 0.5)
    offset, weight = pin_offsets_xy(xy, contact, np.zeros(10, dtype=bool), taper=1,
                                    max_hold_m=0.15)  # 0.2 m from the median at the ends
    assert not offset.any() and not weight.any()


def test_the_learned_references_stance_feet_stop_sliding_and_nothing_else_moves():
    keys = _walk_keys(121)
    result = KinematicModel(DEFAULT_KINEMATIC_FILE).inbetween(keys)
    fixed = np.zeros(result.clip.num_frames, dtype=bool)
    fixed[::30] = True
    locked = lock_feet(result.clip, result.contact, result.contact_joints, fixed)
    before, after = joint_positions(result.clip), joint_positions(locked)
    heel = result.contact[:, result.contact_joints.index("Foot_L")] > 0.5
    _, weight = pin_offsets_xy(before[:, JOINT_INDEX["Foot_L"], :2], heel, fixed)
    full = (weight == 1.0) & np.roll(weight == 1.0, 1)
    full[0] = False
    assert full.sum() >= 5  # a walk plants the left heel for several frames
    slide = np.linalg.norm(np.diff(after[:, JOINT_INDEX["Foot_L"], :2], axis=0), axis=1)
    old = np.linalg.norm(np.diff(before[:, JOINT_INDEX["Foot_L"], :2], axis=0), axis=1)
    assert slide[full[1:]].max() < 1e-6 < old[full[1:]].max()
    legs = [JOINT_INDEX[f"{n}_{s}"] for n in ("UpperLeg", "LowerLeg", "Foot") for s in "LR"]
    others = [j for j in range(len(JOINT_NAMES)) if j not in legs]
    assert np.array_equal(locked.local_quat_wxyz[:, others], result.clip.local_quat_wxyz[:, others])
    assert np.array_equal(locked.root_pos_m, result.clip.root_pos_m)
    assert np.array_equal(locked.local_quat_wxyz[fixed], result.clip.local_quat_wxyz[fixed])
    for side in "LR":
        knee = JOINT_INDEX[f"LowerLeg_{side}"]
        old_q, new_q = result.clip.local_quat_wxyz[:, knee], locked.local_quat_wxyz[:, knee]
        changed = np.any(new_q != old_q, axis=1)
        assert changed.any()
        a, b = axis_angle_from_quat(old_q[changed]), axis_angle_from_quat(new_q[changed])
        cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        assert np.abs(cos).min() > 1 - 1e-9


def test_the_planner_can_follow_the_learned_motion_with_its_stance_feet_held():
    from blender_addon.core.planner import PlannerConfig
    from blender_addon.core.request import InbetweenRequest, prepare

    keys = _walk_keys(91)
    held = prepare(InbetweenRequest(keys, planner_config=PlannerConfig(lock_feet=True))).reference
    free = prepare(InbetweenRequest(keys)).reference  # the planner's default
    fast = prepare(InbetweenRequest(keys, planner_config=PlannerConfig(
        lock_feet=True, lock_max_speed_m_s=0.1))).reference  # the walk is faster: nothing held
    assert np.array_equal(fast.local_quat_wxyz, free.local_quat_wxyz)
    legs = [JOINT_INDEX[f"{n}_{s}"] for n in ("UpperLeg", "LowerLeg", "Foot") for s in "LR"]
    assert not np.array_equal(held.local_quat_wxyz[:, legs], free.local_quat_wxyz[:, legs])
    at_key = np.isin(np.round(held.times_s * 30), np.round(keys.times_s * 30))
    assert at_key.sum() == keys.num_frames
    assert np.array_equal(held.local_quat_wxyz[at_key], free.local_quat_wxyz[at_key])


def test_the_kinematic_preview_holds_the_feet_as_the_planners_reference_does():
    keys = _walk_keys(91)
    model = KinematicModel(DEFAULT_KINEMATIC_FILE)
    free, held = model.inbetween(keys), model.inbetween(keys, lock_feet=True)
    fixed = np.zeros(free.clip.num_frames, dtype=bool)
    fixed[::30] = True
    expected = lock_feet(free.clip, free.contact, free.contact_joints, fixed)
    assert np.array_equal(held.clip.local_quat_wxyz, expected.local_quat_wxyz)
    assert not np.array_equal(held.clip.local_quat_wxyz, free.clip.local_quat_wxyz)


def test_slow_frames_are_where_the_root_is_no_faster_than_the_limit_over_half_a_second():
    from blender_addon.core.foot_lock import slow_frames

    times = np.arange(120) / 30.0
    speed = np.where(times < 2.0, 1.0, 3.0)  # a walk that breaks into a run at 2 s
    root = np.zeros((120, 3))
    root[1:, 0] = np.cumsum(speed[1:]) / 30.0
    slow = slow_frames(root, times, 2.0)
    assert slow[:50].all() and not slow[70:].any()
    assert slow_frames(root, times, None).all()
