"""An exported bind pose at a clip's start (CMU's FBX exports open with the T-pose, then the
capture) is found and dropped for evaluation; real captures without one lose nothing."""

from __future__ import annotations

import numpy as np
from fixture_paths import BANDAI_WALK, CMU_CGSPEED, CMU_FBX

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.motion import Motion, without_bind_pose
from blender_addon.core.rotations import quat_identity


def test_the_fbx_exports_t_pose_frame_is_found_and_dropped():
    clip = load_bvh_clip(CMU_FBX).clip
    assert clip.bind_pose_frames() == 1
    trimmed = without_bind_pose(clip)
    assert trimmed.num_frames == clip.num_frames - 1
    np.testing.assert_array_equal(trimmed.local_quat_wxyz, clip.local_quat_wxyz[1:])
    assert trimmed.bind_pose_frames() == 0


def test_captures_that_start_moving_keep_every_frame():
    for path in (BANDAI_WALK, CMU_CGSPEED):
        clip = load_bvh_clip(path).clip
        assert clip.bind_pose_frames() == 0 and without_bind_pose(clip) is clip


def test_a_rest_pose_put_before_a_real_walk_is_found():
    walk = load_bvh_clip(BANDAI_WALK).clip
    rest = quat_identity((1, walk.local_quat_wxyz.shape[1]))
    posed = Motion.at_rate(np.concatenate([walk.root_pos_m[:1], walk.root_pos_m]),
                           np.concatenate([rest, walk.local_quat_wxyz]), walk.fps, walk.skeleton)
    assert posed.bind_pose_frames() == 1
