"""Reports name the stretches where the body is carried by the assist or leaning like a plank,
not only falls."""

from __future__ import annotations

import numpy as np
from fixture_paths import BANDAI_10S

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.engine import inbetween
from blender_addon.core.keyframes import keys_every
from blender_addon.core.support import chest_tilt_deg, stretches


def test_stretches_are_runs_long_enough_in_seconds():
    mask = np.array([0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 1, 1, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
                    dtype=bool)
    assert stretches(mask, 30.0) == [(0.033, 0.367), (0.5, 0.833)]  # the 2-frame run is short
    assert stretches(np.ones(9, bool), 30.0) == [(0.0, 0.3)]
    assert stretches(np.zeros(40, bool), 30.0) == []


def test_the_mocap_walk_stands_upright_and_a_lying_body_does_not():
    clip = load_bvh_clip(BANDAI_10S).clip
    tilt = chest_tilt_deg(clip.skeleton, clip.root_pos_m, clip.local_quat_wxyz)
    assert tilt.max() < 30.0
    lying = clip.local_quat_wxyz.copy()
    lying[:, 0] = (np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0)  # pelvis pitched 90°
    assert chest_tilt_deg(clip.skeleton, clip.root_pos_m, lying).min() > 60.0


def test_a_key_tracker_held_up_by_the_assist_is_reported_carried_though_it_never_falls():
    clip = load_bvh_clip(BANDAI_10S).clip
    n = 4 * 30 + 1
    keys = keys_every(clip.cut(0, n), 1.0)
    carried = inbetween(keys, assist=1.0).report.to_dict()
    assert carried["fall_times_s"] == []
    assert carried["carried_by_assist_s"] and carried["carried_by_assist_s"][-1][1] == 4.0
    alone = inbetween(keys).report.to_dict()  # assist 0: it falls, and nothing carries it
    assert alone["fall_times_s"] and alone["carried_by_assist_s"] == []
