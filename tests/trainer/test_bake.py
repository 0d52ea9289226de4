"""``trainer bake``: the planner's motion of clips, one file per clip, resumable, checked."""

from __future__ import annotations

import json

import numpy as np
import pytest
from trainer_helpers import WALK, run_cli

from blender_addon.core.defaults import default_humanoid
from blender_addon.core.features import reference_qpos_qvel
from blender_addon.core.kinematics import QposLayout, qpos_to_pose
from trainer.bake import clip_interval, run_bake
from trainer.data import ClipSet, load_clips


@pytest.fixture(scope="module")
def two_clips():
    walk = load_clips(WALK)
    root, rot = walk.root_pos_m[0], walk.local_quat_wxyz[0]
    return ClipSet(("a", "b"), (root[:61], root[60:121]), (rot[:61], rot[60:121]))


def test_a_bake_writes_the_planned_states_and_resumes_without_redoing_a_clip(two_clips,
                                                                            tmp_path):
    first = run_bake(two_clips, tmp_path, budget=20, max_clips=1)
    assert list(first["clips"]) == ["a"]
    stamp = (tmp_path / "a.npz").stat().st_mtime_ns
    again = run_bake(two_clips, tmp_path, budget=20)
    assert sorted(again["clips"]) == ["a", "b"]
    assert (tmp_path / "a.npz").stat().st_mtime_ns == stamp  # not baked twice
    assert json.loads((tmp_path / "manifest.json").read_text()) == again
    with np.load(tmp_path / "a.npz") as z:
        qpos, qvel, keys = z["qpos"], z["qvel"], z["key_frames"]
    assert qpos.shape == (61, 61) and qvel.shape == (61, 48) and keys.tolist() == [0, 30, 60]
    humanoid = default_humanoid()
    model = humanoid.compile()
    start, _ = reference_qpos_qvel(model, QposLayout.of(humanoid, model),
                                   two_clips.root_pos_m[0][:2], two_clips.local_quat_wxyz[0][:2],
                                   30.0)
    np.testing.assert_allclose(qpos[0], start[0], atol=1e-6)  # it starts on the first key
    assert np.abs(np.diff(qpos[:, 0])).max() < 0.1  # and moves as a body does, frame to frame


def test_a_bake_folder_made_otherwise_is_refused(two_clips, tmp_path):
    run_bake(two_clips, tmp_path, budget=20, max_clips=1)
    with pytest.raises(ValueError, match="bake into another folder"):
        run_bake(two_clips, tmp_path, budget=40)


def test_without_a_budget_a_bake_is_made_at_the_planners_default(two_clips, tmp_path):
    from blender_addon.core.planner import DEFAULT_SAMPLES

    run_bake(two_clips, tmp_path, budget=20, max_clips=1)
    # refused before anything is baked: the folder's 20 against the default's
    with pytest.raises(ValueError, match=f"'budget': {DEFAULT_SAMPLES}, .*bake into another"):
        run_bake(two_clips, tmp_path)


def test_a_bake_made_before_an_option_resumes_only_with_the_option_off(two_clips, tmp_path):
    run_bake(two_clips, tmp_path, budget=20, max_clips=1)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    # as bakes before them were written
    for option in ("lock_feet", "contact_timeconst_s", "restarts", "fall_restarts"):
        del manifest["made_with"]["planner"][option]
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="bake into another folder"):
        run_bake(two_clips, tmp_path, budget=20, lock_feet=True)
    assert sorted(run_bake(two_clips, tmp_path, budget=20)["clips"]) == ["a", "b"]


def test_a_bake_made_with_other_sampling_noise_or_without_its_record_is_refused(two_clips,
                                                                              tmp_path):
    run_bake(two_clips, tmp_path, budget=20, max_clips=1)
    path = tmp_path / "manifest.json"
    manifest = json.loads(path.read_text())
    noise = manifest["made_with"]["noise_rad"]
    assert max(noise) > 0 and min(noise) == 0  # legs and trunk sampled, arms not
    manifest["made_with"]["noise_rad"] = [0.6 * x for x in noise]  # e.g. another knees' table
    path.write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="bake into another folder"):
        run_bake(two_clips, tmp_path, budget=20)
    del manifest["made_with"]["noise_rad"]
    path.write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="does not record the planner's sampling noise"):
        run_bake(two_clips, tmp_path, budget=20)
    assert list(json.loads(path.read_text())["clips"]) == ["a"]  # nothing baked on top


def test_drawn_intervals_are_in_range_and_the_same_on_every_run():
    drawn = [clip_interval(f"clip_{i}", (0.5, 2.0), 3) for i in range(50)]
    assert all(0.5 <= d <= 2.0 for d in drawn) and np.std(drawn) > 0.2
    assert drawn == [clip_interval(f"clip_{i}", (0.5, 2.0), 3) for i in range(50)]
    assert clip_interval("x", (1.0, 1.0), 0) == 1.0


def test_the_cli_bakes_and_reports(tmp_path):
    r = run_cli("bake", "--data", str(WALK), "--out", str(tmp_path / "bake"), "--budget", "20",
                "--interval", "2.0")
    assert r.returncode == 0, r.stderr
    assert "1 of 1 clips baked" in r.stdout
    assert (tmp_path / "bake" / "dataset-2_walk_normal_001.npz").is_file()


def test_a_bake_becomes_the_training_reference_cut_before_a_fall(two_clips, tmp_path):
    from trainer.errors import DataError
    from trainer.reference import ReferenceBank, baked_states

    run_bake(two_clips, tmp_path, budget=40)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    unbaked = ClipSet(two_clips.names + ("c",), two_clips.root_pos_m + (two_clips.root_pos_m[0],),
                      two_clips.local_quat_wxyz + (two_clips.local_quat_wxyz[0],))
    clips, (qpos, qvel) = baked_states(tmp_path, unbaked)
    assert "c" not in clips.names and set(clips.names) <= {"a", "b"}
    for i, name in enumerate(clips.names):
        with np.load(tmp_path / f"{name}.npz") as z:
            n = len(qpos[i])
            np.testing.assert_array_equal(qpos[i], z["qpos"][:n].astype(np.float64))
        falls = manifest["clips"][name]["fall_times_s"]
        assert n == (round(falls[0] * 30) if falls else 61) and len(clips.root_pos_m[i]) == n
    humanoid = default_humanoid()
    model = humanoid.compile()
    bank = ReferenceBank.build(clips, model, QposLayout.of(humanoid, model), None, (qpos, qvel))
    np.testing.assert_array_equal(bank.qpos, np.concatenate(qpos))  # starts: the bake's states
    mocap = ReferenceBank.build(clips, model, QposLayout.of(humanoid, model))
    assert not np.allclose(bank.features.body_pos_m, mocap.features.body_pos_m, atol=1e-3)
    with pytest.raises(DataError, match="none of the"):
        baked_states(tmp_path, ClipSet(("c",), two_clips.root_pos_m[:1],
                                       two_clips.local_quat_wxyz[:1]))


def test_the_reward_scores_a_smoothed_bake_and_episodes_start_from_its_exact_states(two_clips):
    from trainer.reference import ReferenceBank, smoothed_states

    humanoid = default_humanoid()
    model = humanoid.compile()
    layout = QposLayout.of(humanoid, model)
    clips = ClipSet(("a",), two_clips.root_pos_m[:1], two_clips.local_quat_wxyz[:1])
    q, v = reference_qpos_qvel(model, layout, clips.root_pos_m[0], clips.local_quat_wxyz[0], 30)
    hinges = [a for n, a in layout.qpos_adr.items() if layout.kind[n] == "hinge"]
    assert len(hinges) >= 4
    jittery = q.copy()
    jittery[:, hinges] += 0.05 * np.random.default_rng(0).standard_normal((len(q), len(hinges)))
    sq, sv = smoothed_states(model, layout, jittery, 1.0)
    assert sq.shape == q.shape and sv.shape == v.shape
    # the jitter's velocities are mostly gone, the motion is kept
    _, jv = reference_qpos_qvel(model, layout, *qpos_to_pose(layout, jittery), 30)
    dofs = [layout.qvel_adr[n] for n in layout.kind if layout.kind[n] == "hinge"]
    assert (np.abs(sv[:, dofs] - v[:, dofs]).mean()
            < 0.4 * np.abs(jv[:, dofs] - v[:, dofs]).mean())
    assert (np.abs(sq[:, hinges] - q[:, hinges]).mean()
            < 0.7 * np.abs(jittery[:, hinges] - q[:, hinges]).mean())
    assert np.linalg.norm(sq[:, :3] - q[:, :3], axis=1).mean() < 0.005
    bank = ReferenceBank.build(clips, model, layout, None, ([jittery], [v]), ([sq], [sv]))
    np.testing.assert_array_equal(bank.qpos, jittery)
    plain = ReferenceBank.build(clips, model, layout, None, ([sq], [sv]))
    np.testing.assert_array_equal(bank.features.local_quat_wxyz, plain.features.local_quat_wxyz)
