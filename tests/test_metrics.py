"""Metrics on real mocap: the mocap against itself, slerp against the mocap, a sinking clip."""

from __future__ import annotations

from dataclasses import replace

from blender_addon.core.keyframes import keys_every
from blender_addon.core.metrics import motion_metrics
from blender_addon.core.reference import slerp_reference


def _slerp_clip(clip, keys):
    return slerp_reference(keys, clip.fps)


def test_mocap_against_itself_has_zero_error_and_little_skate(bandai_walk, default_humanoid):
    clip = bandai_walk.clip
    keys = keys_every(clip, 1.0)
    m = motion_metrics(clip, default_humanoid, keys=keys, truth=clip)
    assert m["key_mpjpe_m"] < 1e-9 and m["inbetween_mpjpe_m"] < 1e-9
    assert m["key_heading_error_deg"] < 1e-6
    assert m["skate_mm_per_frame"] < 10.0 and 0.2 < m["contact_share"] < 1.0
    assert m["penetration_mm_mean"] < 10.0


def test_slerp_of_keys_is_worse_than_the_mocap_between_keys(bandai_walk, default_humanoid):
    clip = bandai_walk.clip
    keys = keys_every(clip, 1.0)
    mocap = motion_metrics(clip, default_humanoid, keys=keys, truth=clip)
    slerp = motion_metrics(_slerp_clip(clip, keys), default_humanoid, keys=keys, truth=clip)
    assert slerp["key_mpjpe_m"] < 1e-6  # slerp passes through the keys
    assert slerp["inbetween_mpjpe_m"] > 0.03
    assert slerp["skate_mm_per_frame"] > 1.5 * mocap["skate_mm_per_frame"]


def test_a_sunken_clip_shows_penetration_and_a_lifted_one_floats(bandai_walk, default_humanoid):
    clip = bandai_walk.clip
    sunk = replace(clip, root_pos_m=clip.root_pos_m - [0.0, 0.0, 0.05])
    lifted = replace(clip, root_pos_m=clip.root_pos_m + [0.0, 0.0, 0.2])
    base = motion_metrics(clip, default_humanoid)
    assert motion_metrics(sunk, default_humanoid)["penetration_mm_mean"] > base[
        "penetration_mm_mean"] + 30
    assert motion_metrics(lifted, default_humanoid)["float_share"] > 0.95


def test_jerk_per_joint_is_each_joints_third_derivative_and_jerk_their_mean():
    import numpy as np

    from blender_addon.core.metrics import jerk, jerk_per_joint

    fps = 30.0
    t = np.arange(20) / fps
    pos = np.zeros((20, 3, 3))
    pos[:, 1, 0] = t**3  # constant jerk 6 m/s³ on joint 1 only
    pos[:, 2, 2] = 0.5 * t**2  # constant acceleration: no jerk
    np.testing.assert_allclose(jerk_per_joint(pos, fps), [0.0, 6.0, 0.0], atol=1e-6)
    assert abs(jerk(pos, fps) - 2.0) < 1e-6
