"""The ScaDiver reward and the observation builder on real motion."""

from __future__ import annotations

import numpy as np

from blender_addon.core.features import reference_features
from blender_addon.core.kinematics import QposLayout
from blender_addon.core.observation import OBS_DIM, build_observation, tta_embedding
from blender_addon.core.reward import ADDITIVE_SHARES, additive_reward, imitation_reward
from blender_addon.core.rotations import quat_from_axis_angle, quat_mul


def _ref(bandai_walk, humanoid, local=None, root=None):
    model = humanoid.compile()
    layout = QposLayout.of(humanoid, model)
    clip = bandai_walk.clip.on_skeleton(humanoid.skeleton)
    return reference_features(model, layout, clip.root_pos_m if root is None else root,
                              clip.local_quat_wxyz if local is None else local, clip.fps), clip


def test_reference_scored_against_itself_is_perfect(bandai_walk, default_humanoid):
    ref, _ = _ref(bandai_walk, default_humanoid)
    r = imitation_reward(ref, ref).total
    assert r.min() >= 0.99


def test_offset_pose_scores_lower_and_more_offset_scores_lower_still(bandai_walk,
                                                                     default_humanoid):
    ref, clip = _ref(bandai_walk, default_humanoid)
    scores = []
    for angle in (0.1, 0.3):
        local = clip.local_quat_wxyz.copy()
        bend = quat_from_axis_angle(np.array([0.0, angle, 0.0]))
        local[:, 13] = quat_mul(local[:, 13], bend)  # UpperLeg_L
        local[:, 2] = quat_mul(local[:, 2], bend)  # Chest
        off, _ = _ref(bandai_walk, default_humanoid, local=local)
        scores.append(imitation_reward(off, ref).total.mean())
    assert scores[0] < 0.99 and scores[1] < scores[0]


def test_additive_reward_keeps_partial_credit_where_the_product_collapses(bandai_walk,
                                                                         default_humanoid):
    ref, clip = _ref(bandai_walk, default_humanoid)
    assert np.allclose(additive_reward(imitation_reward(ref, ref)), 1.0)
    assert sum(ADDITIVE_SHARES.values()) == 1.0
    local = clip.local_quat_wxyz.copy()
    local[:, 13] = quat_mul(local[:, 13], quat_from_axis_angle(np.array([0.0, 0.6, 0.0])))
    off, _ = _ref(bandai_walk, default_humanoid, local=local)
    terms = imitation_reward(off, ref)
    total = additive_reward(terms)
    assert np.all((total > terms.total) & (total < 1.0))
    # the pose term alone loses its share; every other term still pays
    assert total.mean() > 1.0 - ADDITIVE_SHARES["pose"] - 0.05 and terms.total.mean() < 0.3


def test_root_drift_lowers_the_reward(bandai_walk, default_humanoid):
    ref, clip = _ref(bandai_walk, default_humanoid)
    moved, _ = _ref(bandai_walk, default_humanoid, root=clip.root_pos_m + [0.3, 0.0, 0.0])
    terms = imitation_reward(moved, ref)
    assert terms.root.min() > 0.08 and terms.total.mean() < 0.9


def test_observation_has_the_contract_size_and_is_heading_invariant(bandai_walk,
                                                                    default_humanoid):
    ref, clip = _ref(bandai_walk, default_humanoid)
    idx = np.array([10, 40])
    cur, nxt = np.array([0, 30]), np.array([30, 60])
    obs = build_observation(ref.take(idx), clip.root_pos_m[cur], clip.local_quat_wxyz[cur],
                            clip.root_pos_m[nxt], clip.local_quat_wxyz[nxt],
                            np.array([0.67, 0.67]))
    assert obs.shape == (2, OBS_DIM) and obs.dtype == np.float32 and np.all(np.isfinite(obs))
    # turn and move the whole scene: the observation must not change
    turn = quat_from_axis_angle(np.array([0.0, 0.0, 1.2]))
    c, s = np.cos(1.2), np.sin(1.2)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    local = clip.local_quat_wxyz.copy()
    local[:, 0] = quat_mul(turn, local[:, 0])
    root = clip.root_pos_m @ rz.T + [2.0, -1.0, 0.0]
    ref2, _ = _ref(bandai_walk, default_humanoid, local=local, root=root)
    obs2 = build_observation(ref2.take(idx), root[cur], local[cur], root[nxt], local[nxt],
                             np.array([0.67, 0.67]))
    np.testing.assert_allclose(obs, obs2, atol=2e-3)


def test_time_to_arrival_embedding_separates_nearby_times():
    e = tta_embedding(np.array([0.0, 1 / 30, 0.5]))
    assert np.linalg.norm(e[0] - e[1]) > 0.1 and np.linalg.norm(e[0] - e[2]) > 0.5


def test_the_fast_cross_product_is_numpys_with_broadcasting():
    from blender_addon.core.rotations import cross

    rng = np.random.default_rng(7)
    a, b = rng.normal(size=(5, 21, 3)), rng.normal(size=(21, 3))
    assert np.allclose(cross(a, b), np.cross(a, b))
    assert np.allclose(cross(a[0, 0], b), np.cross(a[0, 0], b))


def test_the_fast_sums_and_yaw_rotations_give_numpys_and_the_general_functions_bits():
    from blender_addon.core.rotations import (
        norm_last,
        quat_from_yaw,
        quat_rotate,
        sum_last,
        yaw_mul,
        yaw_rotate,
    )

    rng = np.random.default_rng(11)
    for shape in [(64, 22, 4), (64, 22, 3), (7, 3), (4,)]:
        a = rng.normal(size=shape) * rng.choice([1e-6, 1.0, 1e6], size=shape)
        assert np.array_equal(sum_last(a), np.sum(a, axis=-1))
        assert np.array_equal(norm_last(a), np.linalg.norm(a, axis=-1))
    yaw = rng.uniform(-7.0, 7.0, 64)
    v, q = rng.normal(size=(64, 22, 3)), rng.normal(size=(64, 22, 4))
    inv = quat_from_yaw(-yaw)[:, None]
    assert np.array_equal(yaw_rotate(-yaw[:, None], v), quat_rotate(inv, v))
    assert np.array_equal(yaw_mul(-yaw[:, None], q), quat_mul(inv, q))
    assert np.array_equal(yaw_rotate(yaw, v[:, 0]), quat_rotate(quat_from_yaw(yaw), v[:, 0]))


def test_taken_rows_carry_the_derived_values_and_replaced_rows_recompute_them(bandai_walk,
                                                                            default_humanoid):
    f = _ref(bandai_walk, default_humanoid)[0].derive()
    rows = np.array([3, 17, 17, 39])
    part = f.take(rows)
    assert "facing_yaw" in part.__dict__  # handed over, not recomputed
    assert np.array_equal(part.end_effectors_facing_m, f.end_effectors_facing_m[rows])
    mixed = part.with_rows(np.array([1]), f.take(np.array([0])))
    assert "facing_yaw" not in mixed.__dict__
    assert np.array_equal(mixed.facing_yaw, f.facing_yaw[[3, 0, 17, 39]])
    assert np.array_equal(part.facing_yaw, f.facing_yaw[rows])  # the source is left alone
