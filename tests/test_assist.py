"""The assist dial and the key feasibility report, on real 10 s+ Bandai walks."""

from __future__ import annotations

import numpy as np
import pytest
from fixture_paths import BANDAI_10S, DATA

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.engine import inbetween
from blender_addon.core.keyframes import keys_every
from blender_addon.core.motion import Motion
from blender_addon.core.rotations import axis_angle_from_quat, quat_conj, quat_mul
from blender_addon.core.sim import Push

BANDAI_DIR = DATA / "bandai"

LONG_WALKS = [BANDAI_10S, DATA / "bandai" / "dataset-2_walk_elderly_001.bvh",
              DATA / "bandai" / "dataset-2_walk_elderly_016.bvh"]


@pytest.fixture(scope="module")
def keys_10s():
    return keys_every(load_bvh_clip(BANDAI_10S).clip, 1.0)


@pytest.mark.parametrize("path", LONG_WALKS, ids=lambda p: p.stem)
def test_full_assist_carries_the_key_tracker_through_a_long_walk(path):
    keys = keys_every(load_bvh_clip(path).clip, 1.0)
    assert keys.duration_s >= 10.0
    unassisted = inbetween(keys)
    assisted = inbetween(keys, assist=1.0)
    assert unassisted.report.fell  # it really needs the help
    assert not assisted.report.fell
    cost = assisted.report.to_dict()
    assert 0.0 < cost["assist_mean_bw"] <= cost["assist_peak_bw"] <= 1.0 + 1e-9
    # upright, not merely "not fallen": a crouch held up by the assist (hips at 0.7 and head at
    # 0.6 of the mocap's, which the fall detector does not flag) must not pass for walking
    head, hips = _heights_over_mocap(assisted.sim_clip, load_bvh_clip(path).clip)
    assert head.min() >= 0.75 and hips.min() >= 0.85


def _heights_over_mocap(sim, mocap):
    """Simulated head and hips heights over the mocap's own on the same skeleton, per frame."""
    from blender_addon.core.kinematics import forward_kinematics
    from blender_addon.core.skeleton import JOINT_NAMES

    clip = mocap.on_skeleton(sim.skeleton)
    n = sim.num_frames
    _, pos = forward_kinematics(sim.skeleton, sim.root_pos_m, sim.local_quat_wxyz)
    _, ref = forward_kinematics(sim.skeleton, clip.root_pos_m[:n], clip.local_quat_wxyz[:n])
    head, hips = JOINT_NAMES.index("Head"), JOINT_NAMES.index("Hips")
    return pos[:, head, 2] / ref[:, head, 2], pos[:, hips, 2] / ref[:, hips, 2]


def _root_speed(clip) -> np.ndarray:
    """The root's angular speed between consecutive frames (rad/s)."""
    q = clip.local_quat_wxyz[:, 0]
    return np.linalg.norm(axis_angle_from_quat(quat_mul(quat_conj(q[:-1]), q[1:])), -1) * clip.fps


def test_the_assist_does_not_make_the_pelvis_ring(keys_10s):
    """Held over a whole control step, the assist's damping rang on the light pelvis (its
    angular speed at 5.4 rad/s in 5 % of frames, the mocap's 0.5); per physics substep it damps."""
    mocap = load_bvh_clip(BANDAI_10S).clip
    assisted = inbetween(keys_10s, assist=1.0)
    assert np.percentile(_root_speed(assisted.sim_clip), 95) < 2 * np.percentile(
        _root_speed(mocap), 95)


def test_the_assists_scalar_rotation_error_is_the_quaternion_log():
    from blender_addon.core.assist import _rotation_error
    from blender_addon.core.rotations import quat_normalize

    rng = np.random.default_rng(3)
    for ref, q in quat_normalize(rng.normal(size=(200, 2, 4))):
        want = axis_angle_from_quat(quat_mul(ref, quat_conj(q)))
        assert np.allclose(_rotation_error(ref, q), want, atol=1e-9)
    assert np.allclose(_rotation_error(ref, ref), 0.0)


def test_zero_assist_is_identical_to_no_assist(keys_10s):
    a, b = inbetween(keys_10s), inbetween(keys_10s, assist=0.0)
    assert np.array_equal(a.sim_clip.root_pos_m, b.sim_clip.root_pos_m)
    assert np.array_equal(a.sim_clip.local_quat_wxyz, b.sim_clip.local_quat_wxyz)
    assert b.report.to_dict()["assist_peak_bw"] == 0.0


def test_a_push_still_moves_the_fully_assisted_character(keys_10s):
    push = [Push("Hips", 0.5, 0.2, (0.0, 1.0, 0.0), 300.0)]
    window = slice(int(0.7 * 30), int(1.0 * 30) + 1)  # the 0.3 s after the push
    moved = {}
    for assist in (0.0, 1.0):
        calm = inbetween(keys_10s, assist=assist).sim_clip.root_pos_m
        pushed = inbetween(keys_10s, assist=assist, pushes=push).sim_clip.root_pos_m
        moved[assist] = np.linalg.norm((pushed - calm)[window], axis=1).max()
    assert moved[0.0] > 0.05
    assert moved[1.0] >= 0.5 * moved[0.0]


def test_feasibility_flags_a_key_moved_far_away_and_not_the_real_keys(keys_10s):
    clean = inbetween(keys_10s, assist=1.0).report.to_dict()
    assert clean["infeasible_key_frames"] == []
    root = keys_10s.root_pos_m.copy()
    root[5] += (0.0, 1.5, 0.0)  # the key at frame 150, 1.5 m to the side
    edited = Motion(keys_10s.times_s, root, keys_10s.local_quat_wxyz, keys_10s.skeleton)
    report = inbetween(edited, assist=1.0).report.to_dict()
    assert 150 in report["infeasible_key_frames"]
    text = next(f["suggestion"] for f in report["feasibility"] if f["end_frame"] == 150)
    assert "frame 150" in text


def test_a_key_too_far_for_a_run_gets_a_later_frame_suggested(keys_10s):
    root = keys_10s.root_pos_m.copy()
    root[3:] += (6.0, 0.0, 0.0)  # everything from frame 90 on, 6 m further: no run covers it
    edited = Motion(keys_10s.times_s, root, keys_10s.local_quat_wxyz, keys_10s.skeleton)
    item = next(f for f in inbetween(edited).report.to_dict()["feasibility"]
                if f["end_frame"] == 90)
    assert "farther than a run covers" in item["suggestion"] and "≥ frame" in item["suggestion"]
    later = int(item["suggestion"].split("≥ frame ")[1].split()[0].rstrip(":"))
    assert later > 90


def test_assist_outside_zero_to_one_is_rejected(keys_10s):
    with pytest.raises(ValueError, match="between 0 and 1"):
        inbetween(keys_10s, assist=1.5)


@pytest.mark.parametrize("name", sorted(p.name for p in BANDAI_DIR.glob("*.bvh")))
def test_ordinary_mocap_keys_get_no_feasibility_suggestion_even_when_the_controller_fails(name):
    """Keys of real walks, turns and runs never exceed what the data shows; a controller that
    missed every key by a metre is the controller's failure, not the keys'."""
    from blender_addon.core.assist import feasibility

    keys = keys_every(load_bvh_clip(BANDAI_DIR / name).clip, 1.0)
    k = len(keys.times_s)
    frames = np.round(keys.times_s * 30).astype(int)
    missed = np.full(k, 1.0)
    for assist_bw in (np.zeros(frames[-1]), np.full(frames[-1], 0.4)):
        out = feasibility(frames, keys.times_s, keys.root_pos_m, missed, missed, assist_bw,
                          30.0, float(keys.skeleton.offsets_m[0, 2]))
        assert [f.suggestion for f in out if f.suggestion] == []
        assert not any(f.reached for f in out)
