"""The in-between engine, keyframes, the policy contract and the ONNX controller."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from fixture_paths import BANDAI_10S
from policy_fixtures import linear_policy

from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.contract import PolicyError, PolicySpec
from blender_addon.core.controllers import OnnxPolicy
from blender_addon.core.defaults import expected_spec
from blender_addon.core.engine import Cancelled, inbetween
from blender_addon.core.keyframes import KeyframeError, keys_at_times, keys_every
from blender_addon.core.motion import Motion
from blender_addon.core.sim import Push


@pytest.fixture(scope="module")
def keys_3s(bandai_walk):
    clip = bandai_walk.clip
    short = clip.cut(0, 91)
    return keys_every(short, 1.0)


def test_keys_every_second_land_on_the_clip_frames(bandai_walk):
    keys = keys_every(bandai_walk.clip, 1.0)
    assert np.allclose(np.diff(keys.times_s), 1.0, atol=1e-3)
    np.testing.assert_allclose(keys.root_pos_m[2], bandai_walk.clip.root_pos_m[60])
    root, rot = keys.sample(keys.times_s)
    np.testing.assert_allclose(root, keys.root_pos_m, atol=1e-9)


@pytest.mark.parametrize("times, message", [([0.0], "at least 2"), ([0.0, 1.0, 1.0], "increase"),
                                            ([0.0, np.nan], "NaN")])
def test_bad_keys_are_rejected_with_a_reason(bandai_walk, times, message):
    keys = keys_at_times(bandai_walk.clip, np.array([0.0, 1.0, 2.0]))
    n = len(times)
    with pytest.raises(KeyframeError, match=message):
        Motion(np.array(times), keys.root_pos_m[:n], keys.local_quat_wxyz[:n], keys.skeleton)


def test_same_inputs_and_seed_give_identical_output():
    keys = keys_every(load_bvh_clip(BANDAI_10S).clip, 1.0)
    a = inbetween(keys, random_push_seed=5, seed=1)
    b = inbetween(keys, random_push_seed=5, seed=1)
    assert np.array_equal(a.clip.local_quat_wxyz, b.clip.local_quat_wxyz)
    c = inbetween(keys, random_push_seed=6, seed=1)
    assert a.report.pushes != c.report.pushes
    assert not np.allclose(a.clip.root_pos_m, c.clip.root_pos_m)


def test_a_push_moves_the_character(keys_3s):
    calm = inbetween(keys_3s)
    pushed = inbetween(keys_3s, pushes=[Push("Chest", 0.5, 0.2, (0.0, 1.0, 0.0), 300.0)])
    f = int(0.9 * 30)
    assert np.linalg.norm(pushed.sim_clip.root_pos_m[f] - calm.sim_clip.root_pos_m[f]) > 0.02


def test_key_tracker_falls_on_a_real_ten_second_clip_and_says_so():
    clip = load_bvh_clip(BANDAI_10S).clip
    result = inbetween(keys_every(clip, 1.0))
    assert result.report.fell and 0.0 < result.report.fall_times_s[0] < 10.0
    assert result.clip.num_frames == int(round(result.report.keys[-1].time_s * 30)) + 1
    assert np.all(np.isfinite(result.clip.local_quat_wxyz))


def test_progress_reaches_one_and_cancel_stops_with_nothing(keys_3s):
    seen = []
    inbetween(keys_3s, progress=seen.append)
    assert seen[-1] == 1.0 and np.all(np.diff(seen) > 0)
    with pytest.raises(Cancelled):
        inbetween(keys_3s, cancel=lambda: True)


def test_zero_residual_onnx_policy_reproduces_the_key_tracker(tmp_path, keys_3s,
                                                             default_humanoid):
    spec = expected_spec(default_humanoid)
    path = tmp_path / "zero.onnx"
    linear_policy(path, spec)
    policy = OnnxPolicy(path, spec)
    a = inbetween(keys_3s, controller=policy, humanoid=default_humanoid)
    b = inbetween(keys_3s, humanoid=default_humanoid)
    np.testing.assert_allclose(a.sim_clip.root_pos_m, b.sim_clip.root_pos_m, atol=1e-9)
    assert a.report.controller.startswith("policy")


def test_mismatched_policy_is_rejected_listing_every_problem(tmp_path, default_humanoid):
    spec = expected_spec(default_humanoid)
    wrong = replace(spec, humanoid_hash="0123456789abcdef",
                    obs_layout=spec.obs_layout + (("extra", 3),))
    path = tmp_path / "wrong.onnx"
    linear_policy(path, wrong)
    with pytest.raises(PolicyError) as err:
        OnnxPolicy(path, spec)
    assert "humanoid 0123456789abcdef" in str(err.value) and "observation" in str(err.value)


@pytest.mark.parametrize("kind", ["corrupt", "no-spec", "missing"])
def test_unusable_policy_files_give_a_clear_error(tmp_path, default_humanoid, kind):
    spec = expected_spec(default_humanoid)
    path = tmp_path / "p.onnx"
    if kind == "corrupt":
        path.write_bytes(b"\x08\x01this is not onnx")
    elif kind == "no-spec":
        linear_policy(path, spec, with_spec=False)
    with pytest.raises(PolicyError, match="p.onnx"):
        OnnxPolicy(path, spec)


def test_spec_round_trips_through_json(default_humanoid):
    spec = expected_spec(default_humanoid, key_interval_s=(0.5, 2.0), notes="x")
    assert PolicySpec.from_json(spec.to_json()) == spec
    assert "0.5–2 s" in spec.summary()


def test_a_spec_written_before_the_velocity_lead_existed_reads_as_no_lead(default_humanoid):
    raw = json.loads(expected_spec(default_humanoid).to_json())
    del raw["velocity_lead_s"]
    assert PolicySpec.from_json(json.dumps(raw)).velocity_lead_s == 0.0


def test_a_spec_names_its_training_reference_and_older_ones_read_as_slerp(tmp_path,
                                                                         default_humanoid):
    raw = json.loads(expected_spec(default_humanoid).to_json())
    del raw["reference"]
    assert PolicySpec.from_json(json.dumps(raw)).reference == "slerp"
    path = tmp_path / "kin.onnx"
    linear_policy(path, expected_spec(default_humanoid, observation="tracking",
                                      reference="kinematic"))
    assert OnnxPolicy(path, expected_spec(default_humanoid)).reference == "kinematic"
    linear_policy(path, expected_spec(default_humanoid, reference="spline"))
    with pytest.raises(PolicyError, match="unknown reference 'spline'"):
        OnnxPolicy(path, expected_spec(default_humanoid))


def test_a_policys_velocity_lead_moves_its_pd_targets_in_the_engine(tmp_path, keys_3s,
                                                                   default_humanoid):
    """A zero-residual policy whose spec asks for a 0.1 s lead no longer reproduces the key
    tracker: the engine leads the slerp's PD targets by the slerp's velocity."""
    spec = expected_spec(default_humanoid, velocity_lead_s=0.1)
    path = tmp_path / "zero_lead.onnx"
    linear_policy(path, spec)
    led = inbetween(keys_3s, controller=OnnxPolicy(path, expected_spec(default_humanoid)),
                    humanoid=default_humanoid)
    plain = inbetween(keys_3s, humanoid=default_humanoid)
    gap_m = np.abs(led.sim_clip.root_pos_m - plain.sim_clip.root_pos_m).max()
    assert gap_m > 0.01, gap_m
