"""Dense references: the keys' slerp and the learned kinematic motion, fed to tracking
controllers by the engine; reports stay against the user's keys."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from fixture_paths import DATA
from policy_fixtures import linear_policy

from blender_addon.core.controllers import OnnxPolicy
from blender_addon.core.defaults import expected_spec
from blender_addon.core.engine import inbetween
from blender_addon.core.kinematic_model import KinematicModel
from blender_addon.core.reference import dense_reference, kinematic_reference, slerp_reference

TINY_KINEMATIC = DATA / "kinematic" / "tiny_kinematic.onnx"


@pytest.fixture(scope="module")
def keys_3s(bandai_walk):
    from blender_addon.core.keyframes import keys_every

    clip = bandai_walk.clip
    return keys_every(clip.cut(0, 91), 1.0)


def test_slerp_reference_has_every_frame_and_passes_through_the_keys(keys_3s):
    ref = slerp_reference(keys_3s)
    assert ref.num_frames == 91 and np.allclose(np.diff(ref.times_s), 1 / 30)
    at_keys = np.round((keys_3s.times_s - keys_3s.times_s[0]) * 30).astype(int)
    np.testing.assert_allclose(ref.root_pos_m[at_keys], keys_3s.root_pos_m, atol=1e-9)


def test_kinematic_reference_differs_from_slerp_between_the_keys_only(keys_3s):
    learned = kinematic_reference(keys_3s, KinematicModel(TINY_KINEMATIC))
    slerp = slerp_reference(keys_3s)
    assert learned.num_frames == slerp.num_frames
    gap = np.abs(learned.local_quat_wxyz - slerp.local_quat_wxyz).max(axis=(1, 2))
    np.testing.assert_allclose(gap[[0, 30, 60, 90]], 0.0, atol=1e-6)
    assert gap[10:20].max() > 1e-4


def test_a_tracking_policy_gets_the_slerp_unless_given_a_reference(tmp_path, keys_3s,
                                                                  default_humanoid):
    spec = replace(expected_spec(default_humanoid), observation="tracking")
    path = tmp_path / "tracking.onnx"
    linear_policy(path, spec, scale=0.05)  # actions read the observation: it matters
    policy = OnnxPolicy(path, spec)
    auto = inbetween(keys_3s, controller=policy, humanoid=default_humanoid)
    given = inbetween(keys_3s, controller=policy, humanoid=default_humanoid,
                      reference=slerp_reference(keys_3s))
    np.testing.assert_array_equal(auto.sim_clip.root_pos_m, given.sim_clip.root_pos_m)
    learned = inbetween(keys_3s, controller=policy, humanoid=default_humanoid,
                        reference=kinematic_reference(keys_3s, KinematicModel(TINY_KINEMATIC)))
    assert not np.allclose(learned.sim_clip.local_quat_wxyz, auto.sim_clip.local_quat_wxyz)
    assert len(learned.report.keys) == keys_3s.num_frames  # reported against the user's keys


def test_a_keys_policy_ignores_a_reference(tmp_path, keys_3s, default_humanoid):
    spec = expected_spec(default_humanoid)
    path = tmp_path / "keys.onnx"
    linear_policy(path, spec, scale=0.05)
    policy = OnnxPolicy(path, spec)
    plain = inbetween(keys_3s, controller=policy, humanoid=default_humanoid)
    learned = inbetween(keys_3s, controller=policy, humanoid=default_humanoid,
                        reference=kinematic_reference(keys_3s, KinematicModel(TINY_KINEMATIC)))
    np.testing.assert_array_equal(plain.sim_clip.root_pos_m, learned.sim_clip.root_pos_m)


def test_unknown_reference_kind_is_a_clear_error(keys_3s):
    with pytest.raises(ValueError, match="slerp, kinematic"):
        dense_reference(keys_3s, "spline")
    with pytest.raises(ValueError, match="needs a kinematic model"):
        dense_reference(keys_3s, "kinematic")


def test_a_learned_motion_no_body_could_make_falls_back_to_the_slerp(keys_3s):
    """Keys whose last one is 12 m away (no body covers that in a second): the model's motion
    through them is no body's, so the physics follows the keys' slerp and says why, where on the
    real walk it follows the learned motion."""
    from dataclasses import replace

    from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE
    from blender_addon.core.reference import engine_reference

    model = KinematicModel(DEFAULT_KINEMATIC_FILE)
    root = keys_3s.root_pos_m.copy()
    root[-1, 0] += 12.0
    far = replace(keys_3s, root_pos_m=root)
    assert "no body's" in model.inbetween(far).implausible
    reference, kind, notes = engine_reference(far, "kinematic", model)
    assert reference is None and kind == "slerp"
    assert len(notes) == 1 and "followed the keys' slerp instead" in notes[0]
    reference, kind, notes = engine_reference(keys_3s, "kinematic", model)
    assert kind == "kinematic" and notes == [] and len(reference.times_s) == 91
    assert engine_reference(keys_3s, "slerp") == (None, "slerp", [])
