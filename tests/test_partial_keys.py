"""Partial keys: a key that sets only some joints; the rest follow the keys that do set them."""

from __future__ import annotations

import numpy as np
import pytest
from fixture_paths import BANDAI_WALK, DATA

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.keyframes import KeyframeError, keys_at_frames, partial_keys
from blender_addon.core.kinematic_model import KinematicModel
from blender_addon.core.retarget import rotation_error_deg
from blender_addon.core.rotations import quat_from_yaw, quat_slerp
from blender_addon.core.skeleton import JOINT_INDEX

FEET = [JOINT_INDEX["Foot_L"], JOINT_INDEX["Foot_R"]]


@pytest.fixture(scope="module")
def walk_keys():
    """Keys at 0, 1, 1.5 and 2 s of a real walk; the 1.5 s key sets only the feet."""
    keys = keys_at_frames(load_bvh_clip(BANDAI_WALK).clip, np.array([0, 30, 45, 60]))
    mask = np.ones(keys.local_quat_wxyz.shape[:2], dtype=bool)
    mask[2] = False
    mask[2, FEET] = True
    return keys, mask


def test_unset_joints_take_the_slerp_between_the_keys_that_set_them(walk_keys):
    keys, mask = walk_keys
    got = partial_keys(keys.times_s, keys.root_pos_m, keys.local_quat_wxyz, keys.skeleton, mask)
    assert got.partial and np.array_equal(got.joint_set, mask)
    knee = JOINT_INDEX["LowerLeg_L"]
    want = quat_slerp(keys.local_quat_wxyz[1, knee], keys.local_quat_wxyz[3, knee], 0.5)
    assert rotation_error_deg(got.local_quat_wxyz[2, knee], want) < 1e-9
    # the walk's own knee at 1.5 s is not the slerp: filling changed it
    assert rotation_error_deg(keys.local_quat_wxyz[2, knee], want) > 1.0
    np.testing.assert_allclose(got.root_pos_m[2], 0.5 * (keys.root_pos_m[1] + keys.root_pos_m[3]))
    # what the key sets stays exactly as given, and so do the full keys
    np.testing.assert_array_equal(got.local_quat_wxyz[2, FEET], keys.local_quat_wxyz[2, FEET])
    np.testing.assert_array_equal(got.local_quat_wxyz[[0, 1, 3]], keys.local_quat_wxyz[[0, 1, 3]])


def test_a_joint_set_only_before_or_after_holds_the_nearest_key(walk_keys):
    keys, _ = walk_keys
    mask = np.ones(keys.local_quat_wxyz.shape[:2], dtype=bool)
    head = JOINT_INDEX["Head"]
    mask[[0, 1], head] = False  # the head first set at 1.5 s
    got = partial_keys(keys.times_s, keys.root_pos_m, keys.local_quat_wxyz, keys.skeleton, mask)
    for k in (0, 1):
        assert rotation_error_deg(got.local_quat_wxyz[k, head], keys.local_quat_wxyz[2, head]) \
            < 1e-9
    with pytest.raises(KeyframeError, match="joint_set has shape"):
        partial_keys(keys.times_s, keys.root_pos_m, keys.local_quat_wxyz, keys.skeleton,
                     mask[:, :3])


def test_the_kinematic_preview_hits_a_partial_key_on_the_joints_it_sets(walk_keys):
    keys, mask = walk_keys
    turned = keys.local_quat_wxyz.copy()
    turned[2, FEET] = quat_from_yaw(np.array([0.4, -0.4]))  # feet keyed off the walk's pose
    partial = partial_keys(keys.times_s, keys.root_pos_m, turned, keys.skeleton, mask)
    out = KinematicModel(DATA / "kinematic" / "tiny_kinematic.onnx").inbetween(partial).clip
    frame = 45
    assert rotation_error_deg(out.local_quat_wxyz[frame, FEET], turned[2, FEET]).max() < 1e-6
    knee = JOINT_INDEX["LowerLeg_L"]
    assert rotation_error_deg(out.local_quat_wxyz[frame, knee],
                              partial.local_quat_wxyz[2, knee]) < 1e-6
