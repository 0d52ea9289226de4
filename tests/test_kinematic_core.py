"""The core's kinematic runner (no torch): contract checks, frame counts, keys hit, speed, CLI.

Uses the tiny exported model in tests/data/kinematic/ (see its README) and, where it is there,
the shipped blender_addon/assets/kinematic.onnx.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnx
import pytest
from fixture_paths import BANDAI_10S, BANDAI_WALK, DATA

from blender_addon.cli import main
from blender_addon.core.bvh import read_bvh
from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.keyframes import keys_every
from blender_addon.core.kinematic_model import (
    DEFAULT_KINEMATIC_FILE,
    KINEMATIC_METADATA_KEY,
    KinematicModel,
    KinematicModelError,
    KinematicSpec,
    key_windows,
)
from blender_addon.core.kinematics import forward_kinematics
from blender_addon.core.motion import Motion
from blender_addon.core.rotations import quat_from_yaw, quat_mul, quat_rotate

TINY = DATA / "kinematic" / "tiny_kinematic.onnx"
HELD_OUT_STYLE_WALKS = sorted((DATA / "bandai").glob("dataset-2_walk_elderly_*.bvh"))
shipped = pytest.mark.skipif(not DEFAULT_KINEMATIC_FILE.is_file(),
                             reason="no shipped kinematic model yet")


@pytest.fixture(scope="module")
def tiny():
    return KinematicModel(TINY)


@pytest.fixture(scope="module")
def ten_s():
    return load_bvh_clip(BANDAI_10S)


def _with_spec(tmp_path: Path, **changes) -> Path:
    model = onnx.load(str(TINY))
    props = {p.key: p.value for p in model.metadata_props}
    raw = json.loads(props[KINEMATIC_METADATA_KEY])
    raw.update(changes)
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, {**props, KINEMATIC_METADATA_KEY: json.dumps(raw)})
    path = tmp_path / "changed.onnx"
    onnx.save(model, str(path))
    return path


def test_runner_gives_one_frame_per_output_step_from_first_to_last_key(tiny, ten_s):
    keys = keys_every(ten_s.clip, 1.0)
    last = int(round(keys.times_s[-1] * 30))
    for fps in (30.0, 24.0):
        res = tiny.inbetween(keys, out_fps=fps)
        assert res.clip.num_frames == int(np.floor(keys.times_s[-1] * fps + 1e-6)) + 1
        assert res.clip.fps == fps and res.clip.skeleton is keys.skeleton
        assert res.contact.shape == (res.clip.num_frames, 4)
        assert np.all(np.isfinite(res.clip.root_pos_m)) and np.all(np.isfinite(res.contact))
        assert np.allclose(np.linalg.norm(res.clip.local_quat_wxyz, axis=-1), 1.0)
    assert tiny.inbetween(keys).clip.num_frames == last + 1


def test_runner_hits_the_keys_to_1e_12_and_departs_from_slerp_between_them(tiny, ten_s):
    keys = keys_every(ten_s.clip, 1.0)
    res = tiny.inbetween(keys)
    frames = np.round(keys.times_s * 30).astype(int)
    assert np.array_equal(res.clip.root_pos_m[frames], keys.root_pos_m)
    np.testing.assert_allclose(res.clip.local_quat_wxyz[frames], keys.local_quat_wxyz,
                               rtol=0, atol=1e-12)  # the keys, renormalised
    root, rot = keys.sample(np.arange(res.clip.num_frames) / 30.0)
    between = np.setdiff1d(np.arange(res.clip.num_frames), frames)
    _, p_model = forward_kinematics(keys.skeleton, res.clip.root_pos_m, res.clip.local_quat_wxyz)
    _, p_slerp = forward_kinematics(keys.skeleton, root, rot)
    assert np.abs(p_model[between] - p_slerp[between]).max() > 0.01  # the residual is applied
    # and just next to a key the motion is continuous: within a few cm of the key's pose
    assert np.abs(p_model[frames[1] + 1] - p_model[frames[1]]).max() < 0.1


def test_features_do_not_change_when_the_whole_motion_turns_and_moves(ten_s):
    keys = keys_every(ten_s.clip, 1.0)
    turn = quat_from_yaw(np.array(1.1))
    moved = replace(keys, root_pos_m=quat_rotate(turn, keys.root_pos_m) + [3.0, -2.0, 0.0],
                    local_quat_wxyz=keys.local_quat_wxyz.copy())
    moved.local_quat_wxyz[:, 0] = quat_mul(np.broadcast_to(turn, (keys.num_frames, 4)),
                                           keys.local_quat_wxyz[:, 0])
    a, yaw_a, _ = key_windows(keys)
    b, yaw_b, _ = key_windows(moved)
    assert np.abs(a - b).max() < 1e-4
    assert np.allclose(np.angle(np.exp(1j * (yaw_b - yaw_a))), 1.1)


def test_runner_warns_when_keys_are_further_apart_than_trained_for(tiny, ten_s):
    res = tiny.inbetween(keys_every(ten_s.clip, 3.0))
    assert res.warnings and "3.00" in res.warnings[0]
    assert not tiny.inbetween(keys_every(ten_s.clip, 1.0)).warnings


def test_contract_rejects_another_feature_layout_and_skeleton_in_one_error(tmp_path):
    path = _with_spec(tmp_path, feature_version=99, joint_names=["Pelvis"] * 21)
    with pytest.raises(KinematicModelError) as err:
        KinematicModel(path)
    assert "features v99" in str(err.value) and "Pelvis" in str(err.value)


def test_contract_rejects_a_newer_spec_version_and_other_conventions(tmp_path):
    path = _with_spec(tmp_path, spec_version=2, conventions={"quaternion": "xyzw"})
    with pytest.raises(KinematicModelError, match="spec version 2.*conventions"):
        KinematicModel(path)


def test_rejects_a_physics_policy_naming_what_it_is(tmp_path):
    from policy_fixtures import linear_policy

    from blender_addon.core.defaults import default_humanoid, expected_spec

    path = tmp_path / "policy.onnx"
    linear_policy(path, expected_spec(default_humanoid()))
    with pytest.raises(KinematicModelError, match="physics policy"):
        KinematicModel(path)


@pytest.mark.parametrize("make, needle", [
    (lambda p: None, "does not exist"),
    (lambda p: p.write_bytes(b"not onnx"), "not a readable ONNX model"),
])
def test_rejects_missing_and_corrupt_files(tmp_path, make, needle):
    path = tmp_path / "model.onnx"
    make(path)
    with pytest.raises(KinematicModelError, match=needle):
        KinematicModel(path)


def test_spec_round_trips_through_json():
    spec = KinematicModel(TINY).spec
    assert KinematicSpec.from_json(spec.to_json()) == spec
    with pytest.raises(KinematicModelError, match="malformed"):
        KinematicSpec.from_json('{"kind": "kinematic"}')


def test_cli_kinematic_mode_writes_the_inputs_skeleton_and_frame_count(tmp_path):
    out, report = tmp_path / "k.bvh", tmp_path / "k.json"
    assert main(["inbetween", str(BANDAI_WALK), "--out", str(out), "--mode", "kinematic",
                 "--kinematic-model", str(TINY), "--report", str(report)]) == 0
    src, res = read_bvh(BANDAI_WALK), read_bvh(out)
    assert res.joint_names == src.joint_names
    assert res.num_frames == (src.num_frames - 1) // 30 * 30 + 1
    assert json.loads(report.read_text())["mode"] == "kinematic"


def test_cli_kinematic_mode_without_a_model_names_the_missing_file(tmp_path, monkeypatch,
                                                                   capsys):
    import blender_addon.core.kinematic_model as km

    monkeypatch.setattr(km, "DEFAULT_KINEMATIC_FILE", tmp_path / "kinematic.onnx")
    out = tmp_path / "k.bvh"
    assert main(["inbetween", str(BANDAI_WALK), "--out", str(out), "--mode", "kinematic"]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "kinematic.onnx") in err and "--kinematic-model" in err
    assert not out.exists()
    assert main(["inbetween", str(BANDAI_WALK), "--out", str(out), "--mode", "kinematic",
                 "--kinematic-model", str(TINY), "--push", "1:Chest:1,0,0:100"]) == 2
    assert "--push" in capsys.readouterr().err


@shipped
def test_shipped_model_in_betweens_every_frame_of_ten_seconds(ten_s):
    model = KinematicModel(DEFAULT_KINEMATIC_FILE)
    part = Motion.at_rate(ten_s.clip.root_pos_m[:301], ten_s.clip.local_quat_wxyz[:301], 30.0,
                         ten_s.clip.skeleton)
    res = model.inbetween(keys_every(part, 1.0))
    assert res.clip.num_frames == 301 and np.isfinite(res.clip.local_quat_wxyz).all()


def _errors_vs_mocap(model: KinematicModel, clip) -> tuple[float, float]:
    """Mean global joint position error (m) of the model and of slerp, keys every 1 s."""
    keys = keys_every(clip, 1.0)
    res = model.inbetween(keys)
    n = res.clip.num_frames
    _, truth = forward_kinematics(keys.skeleton, clip.root_pos_m[:n], clip.local_quat_wxyz[:n])
    _, pred = forward_kinematics(keys.skeleton, res.clip.root_pos_m, res.clip.local_quat_wxyz)
    _, slerp = forward_kinematics(keys.skeleton, *keys.sample(np.arange(n) / 30.0))
    err = lambda p: float(np.linalg.norm(p - truth, axis=-1).mean())  # noqa: E731
    return err(pred), err(slerp)


@shipped
@pytest.mark.parametrize("path", HELD_OUT_STYLE_WALKS, ids=lambda p: p.stem)
def test_the_shipped_model_beats_slerp_on_walks_of_a_style_it_never_saw(path):
    """Generalisation: the shipped model was trained on the style split's training set, which
    has no clip of the elderly style (held out whole, with masculine); keys every 1 s."""
    assert len(HELD_OUT_STYLE_WALKS) == 3
    model, slerp = _errors_vs_mocap(KinematicModel(DEFAULT_KINEMATIC_FILE),
                                    load_bvh_clip(path).clip)
    assert model < 0.7 * slerp
