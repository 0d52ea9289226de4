"""One motion type: keys, references, clips and results are all a ``Motion``."""

import numpy as np
import pytest

from blender_addon.core.defaults import default_humanoid
from blender_addon.core.engine import inbetween
from blender_addon.core.keyframes import keys_every, partial_keys
from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE, KinematicModel
from blender_addon.core.motion import KeyframeError, Motion
from blender_addon.core.reference import slerp_reference


def test_keys_reference_clip_and_result_are_one_type_that_samples_alike(bandai_walk):
    clip = bandai_walk.clip.cut(0, 61)
    keys = keys_every(clip, 1.0)
    learned = KinematicModel(DEFAULT_KINEMATIC_FILE).inbetween(keys).clip
    result = inbetween(keys).clip
    for motion in (clip, keys, slerp_reference(keys), learned):
        assert type(motion) is Motion
        root, rot = motion.sample(keys.times_s)  # every one of them passes through the keys
        np.testing.assert_allclose(root, keys.root_pos_m, atol=1e-6)
        np.testing.assert_allclose(np.abs(np.sum(rot * keys.local_quat_wxyz, -1)), 1.0, atol=1e-6)
    assert type(result) is Motion and result.fps == 30.0
    assert (result.times_s[0], result.times_s[-1]) == pytest.approx((0.0, keys.times_s[-1]))


def test_a_dense_motion_from_a_later_key_keeps_its_times(bandai_walk):
    keys = keys_every(bandai_walk.clip.cut(0, 91), 1.0)
    later = keys.cut(1)  # times from 0 again
    assert later.times_s[0] == 0.0 and later.num_frames == keys.num_frames - 1
    shifted = Motion(keys.times_s + 2.5, keys.root_pos_m, keys.local_quat_wxyz, keys.skeleton)
    learned = KinematicModel(DEFAULT_KINEMATIC_FILE).inbetween(shifted).clip
    assert learned.times_s[0] == pytest.approx(2.5) and learned.fps == pytest.approx(30.0)
    dense = shifted.resampled(10.0)
    assert dense.times_s[0] == pytest.approx(2.5) and dense.fps == pytest.approx(10.0)
    np.testing.assert_allclose(dense.sample(shifted.times_s)[0], shifted.root_pos_m, atol=1e-9)


def test_a_motion_played_slower_passes_the_same_poses_later_at_its_own_rate(bandai_walk):
    clip = bandai_walk.clip.cut(0, 61)
    slow = clip.played_at(0.5)
    assert slow.fps == pytest.approx(clip.fps) and slow.num_frames == 2 * clip.num_frames - 1
    assert slow.duration_s == pytest.approx(2 * clip.duration_s)
    np.testing.assert_allclose(slow.root_pos_m[::2], clip.root_pos_m, atol=1e-6)
    np.testing.assert_allclose(np.abs(np.sum(slow.local_quat_wxyz[::2] * clip.local_quat_wxyz,
                                             -1)), 1.0, atol=1e-6)
    with pytest.raises(ValueError, match="positive"):
        clip.played_at(0.0)


def test_uneven_keys_have_no_frame_rate_and_a_cut_keeps_what_each_key_sets(bandai_walk):
    clip = bandai_walk.clip
    frames = np.array([0, 20, 50, 90])
    mask = np.ones((4, clip.local_quat_wxyz.shape[1]), dtype=bool)
    mask[1, 5:] = False
    keys = partial_keys(clip.times_s[frames], clip.root_pos_m[frames],
                        clip.local_quat_wxyz[frames], clip.skeleton, mask)
    with pytest.raises(ValueError, match="not evenly spaced"):
        _ = keys.fps
    assert np.array_equal(keys.cut(1, 3).joint_set, mask[1:3])
    assert keys.on_skeleton(default_humanoid().skeleton).partial


@pytest.mark.parametrize("n_times, n_poses, message", [(3, 2, "3 times but 2"),
                                                       (1, 1, "at least 2")])
def test_mismatched_or_single_poses_are_refused(bandai_walk, n_times, n_poses, message):
    clip = bandai_walk.clip
    with pytest.raises(KeyframeError, match=message):
        Motion(np.arange(n_times) / 30.0, clip.root_pos_m[:n_poses],
               clip.local_quat_wxyz[:n_poses], clip.skeleton)
