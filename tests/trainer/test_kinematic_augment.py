"""The kinematic trainer's augmentation on a real clip: left/right mirroring with the skeleton's
symmetry, playback-speed copies, and the facing frame that makes a random heading a no-op."""

from __future__ import annotations

import numpy as np
import pytest
from fixture_paths import BANDAI_WALK

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.defaults import default_humanoid
from blender_addon.core.kinematics import forward_kinematics
from blender_addon.core.rotations import quat_from_yaw, quat_mul, quat_rotate
from blender_addon.core.skeleton import JOINT_NAMES
from trainer.data import ClipSet
from trainer.kinematic.train import parse_weights, reversed_copies, speed_copies
from trainer.kinematic.windows import (
    MIRROR_CONTACTS,
    MIRROR_JOINTS,
    WindowSampler,
    contact_labels,
    mirror,
    planted_heights_m,
)

SK = default_humanoid().skeleton


@pytest.fixture(scope="module")
def walk():
    c = load_bvh_clip(BANDAI_WALK).clip.on_skeleton(SK).resampled(30.0)
    return c.root_pos_m, c.local_quat_wxyz


def test_the_mirror_map_swaps_left_and_right_joints_and_the_skeleton_is_symmetric():
    for i, j in enumerate(MIRROR_JOINTS):
        a, b = JOINT_NAMES[i], JOINT_NAMES[j]
        if a.endswith("_L"):
            assert b == a[:-2] + "_R"
        elif a.endswith("_R"):
            assert b == a[:-2] + "_L"
        else:
            assert a == b
    assert np.array_equal(MIRROR_JOINTS[MIRROR_JOINTS], np.arange(len(JOINT_NAMES)))
    # symmetric to the 6-decimal rounding of the skeleton file (3 µm on the arms)
    assert np.abs(SK.offsets_m[MIRROR_JOINTS] * [1, -1, 1] - SK.offsets_m).max() < 1e-5
    assert np.abs(SK.end_offsets_m[MIRROR_JOINTS] * [1, -1, 1] - SK.end_offsets_m).max() < 1e-5


def test_mirroring_a_real_walk_twice_is_the_identity(walk):
    root, rot = walk
    r2, q2 = mirror(*mirror(root, rot))
    assert np.array_equal(r2, root) and np.array_equal(q2, rot)


def test_a_mirrored_walk_is_the_walk_reflected_through_the_sagittal_plane(walk):
    root, rot = walk
    m_root, m_rot = mirror(root, rot)
    _, pos = forward_kinematics(SK, root, rot)
    _, m_pos = forward_kinematics(SK, m_root, m_rot)
    # every joint of the mirrored motion is its other-side twin reflected (y -> -y), to the
    # skeleton's few-µm asymmetry
    assert np.abs(m_pos[:, MIRROR_JOINTS] - pos * [1, -1, 1]).max() < 1e-4
    speed = np.linalg.norm(np.diff(root[:, :2], axis=0), axis=1)
    m_speed = np.linalg.norm(np.diff(m_root[:, :2], axis=0), axis=1)
    assert np.allclose(speed, m_speed, atol=1e-12) and speed.mean() * 30 > 0.5  # it walks
    planted = planted_heights_m(SK)
    assert np.array_equal(contact_labels(m_pos, planted),
                          contact_labels(pos, planted)[:, MIRROR_CONTACTS])


def test_a_turned_walk_gives_the_same_training_window(walk):
    """A random root heading needs no augmentation: the window is in the gap's facing frame."""
    root, rot = walk
    turn = quat_from_yaw(np.array(1.3))
    t_root = quat_rotate(np.broadcast_to(turn, (len(root), 4)), root) + [2.0, -1.0, 0.0]
    t_rot = rot.copy()
    t_rot[:, 0] = quat_mul(np.broadcast_to(turn, (len(root), 4)), rot[:, 0])
    a, b = (WindowSampler(ClipSet(("w",), (r,), (q,)), SK) for r, q in ((root, rot),
                                                                       (t_root, t_rot)))
    args = (np.array([0, 0]), np.array([40, 100]), 30, np.array([[30, 30], [30, 0]]))
    wa, wb = a.batch(*args), b.batch(*args)
    assert np.abs(wa.features - wb.features).max() < 1e-5
    assert np.abs(wa.gt_pos - wb.gt_pos).max() < 1e-9


def test_speed_copies_replay_the_clip_20_percent_slower_and_faster(walk):
    root, rot = walk
    clips = speed_copies(ClipSet(("dataset-2_walk_normal_001",), (root,), (rot,)), 0.2, 4)
    assert clips.names[1:] == tuple(f"dataset-2_walk_normal_001@x{v}" for v in
                                    ("0.80", "0.90", "1.10", "1.20"))
    n = len(root) - 1
    for v, r in zip((0.8, 0.9, 1.1, 1.2), clips.root_pos_m[1:]):
        assert abs((len(r) - 1) - n / v) <= 1.0
        path = np.linalg.norm(np.diff(r[:, :2], axis=0), axis=1).sum()
        assert path == pytest.approx(np.linalg.norm(np.diff(root[:, :2], axis=0), axis=1).sum(),
                                     rel=0.03)  # the same path, walked in less or more time
    assert speed_copies(clips, 0.0, 4) is clips


def test_draw_weights_by_dataset_prefix(walk):
    root, rot = walk
    clips = ClipSet(("dataset-1_walk_normal_001", "dataset-2_walk_normal_001"),
                    (root, root), (rot, rot))
    s = WindowSampler(clips, SK, parse_weights("dataset-1=3"))
    clip, _, _ = s.draw(np.random.default_rng(0), 4000, 30, (15, 60), 0.7, 0.1)
    assert np.mean(clip == 0) == pytest.approx(0.75, abs=0.03)
    with pytest.raises(ValueError, match="PREFIX=WEIGHT"):
        parse_weights("dataset-1")


def test_an_input_clip_bounds_what_out_of_range_features_do():
    import torch

    from blender_addon.core.kinematic_model import FEATURE_DIM
    from trainer.kinematic.config import ModelConfig
    from trainer.kinematic.net import KinematicNet

    torch.manual_seed(0)
    net = KinematicNet(ModelConfig(hidden=16, layers=1, input_clip=4.0),
                       torch.zeros(FEATURE_DIM), torch.ones(FEATURE_DIM))
    torch.nn.init.normal_(net.head.weight)
    tau = torch.linspace(0, 1, 7)[None]
    far, farther = torch.full((1, FEATURE_DIM), 10.0), torch.full((1, FEATURE_DIM), 1000.0)
    with torch.no_grad():
        assert torch.equal(net(far, tau)[0], net(farther, tau)[0])
        assert not torch.equal(net(far, tau)[0], net(far * 0.1, tau)[0])


def test_reversed_copies_walk_the_listed_contents_backwards(walk):
    root, rot = walk
    names = ("dataset-2_walk_normal_001", "dataset-2_run_normal_001")
    clips = reversed_copies(ClipSet(names, (root, root), (rot, rot)), "walk, walk-back")
    assert clips.names == (*names, "dataset-2_walk_normal_001@reversed")  # runs stay as they are
    back_root, back_rot = clips.root_pos_m[2], clips.local_quat_wxyz[2]
    np.testing.assert_array_equal(back_root, root[::-1])
    np.testing.assert_array_equal(back_rot, rot[::-1])
    # the walk goes the way its feet point, its reversal the other way
    _, pos = forward_kinematics(SK, root, rot)
    facing = (pos[:, JOINT_NAMES.index("Toes_L")] - pos[:, JOINT_NAMES.index("Foot_L")]).mean(0)
    step = lambda r: r[-1, :2] - r[0, :2]  # noqa: E731
    assert np.dot(step(root), facing[:2]) > 0 > np.dot(step(back_root), facing[:2])
    assert reversed_copies(clips, "") is clips
