"""scripts/planner_labels.py: the planner's labels on a policy's own states, resumable."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from fixture_paths import BANDAI_10S, BANDAI_WALK

from blender_addon.core.defaults import default_humanoid
from blender_addon.core.observation import OBS_DIM
from blender_addon.core.planner import PlannerConfig, sampling_noise_rad

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "planner_labels.py"


def _script():
    spec = importlib.util.spec_from_file_location("planner_labels", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_labels_are_the_planners_offsets_on_the_policys_states_and_a_run_resumes(tmp_path,
                                                                                  capsys):
    labels = _script()
    args = ["--out", str(tmp_path), "--samples", "20", "--seconds", "2", "--every", "0.3"]
    assert labels.main([str(BANDAI_WALK), str(BANDAI_10S), *args]) == 0
    sampled = int((sampling_noise_rad(default_humanoid(), PlannerConfig()) > 0).sum())
    for clip in (BANDAI_WALK, BANDAI_10S):
        got = np.load(tmp_path / f"{clip.stem}.npz")
        n = len(got["t_s"])
        fall = float(got["policy_fall_s"])
        # probes every 0.3 s up to 0.4 s before the bundled policy's fall (or the last segment)
        end = int((fall - 0.4) * 30) if fall > 0 else 60 - 3
        assert n == len(range(9, end, 9))
        assert n > 0
        assert got["labels"].shape == (n, 2, sampled) and got["obs"].shape == (n, OBS_DIM)
        assert np.all(np.isfinite(got["labels"])) and np.abs(got["labels"]).max() > 0.1
        assert not np.array_equal(got["labels"][:, 0], got["labels"][:, 1])  # two seeds
    first = (tmp_path / f"{BANDAI_WALK.stem}.npz").stat().st_mtime_ns
    capsys.readouterr()
    assert labels.main([str(BANDAI_WALK), *args]) == 0  # done already: skipped
    assert capsys.readouterr().out == ""
    assert (tmp_path / f"{BANDAI_WALK.stem}.npz").stat().st_mtime_ns == first
    labels.main(["--fit", str(tmp_path)])
    report = capsys.readouterr().out
    assert "shared by two seeds" in report and report.count("held-out clips: R²") == 4


def test_a_clip_too_short_for_two_keys_is_skipped_with_its_reason(tmp_path, capsys):
    lines = BANDAI_WALK.read_text().splitlines()
    at = lines.index("MOTION")
    short = tmp_path / "short.bvh"  # 20 frames at 30 fps: one key
    short.write_text("\n".join([*lines[:at + 1], "Frames:\t20", *lines[at + 2:at + 23]]) + "\n")
    assert _script().main([str(short), "--out", str(tmp_path / "out"), "--samples", "20"]) == 0
    assert "short: skipped (need at least 2 keys" in capsys.readouterr().out
    assert not (tmp_path / "out" / "short.npz").exists()


def test_the_improvement_label_is_the_cost_weighted_offset_of_each_state(tmp_path):
    args = ["--out", str(tmp_path), "--label", "improvement", "--candidates", "16",
            "--seconds", "2", "--every", "0.3", "--horizon", "0.4"]
    assert _script().main([str(BANDAI_10S), *args]) == 0
    got = np.load(tmp_path / f"{BANDAI_10S.stem}.npz")
    assert str(got["label"]) == "improvement" and got["labels"].shape[1] == 2
    assert float(got["horizon_s"]) == 0.4  # each file says how far its candidates were scored
    assert np.all(np.isfinite(got["labels"])) and np.abs(got["labels"]).max() > 0
    assert np.all(got["dead_ends"] == 0)


def test_evaluate_runs_the_corrected_policy_and_reports_its_time_to_the_fall(tmp_path, capsys):
    labels = _script()
    folder = tmp_path / "round1"
    assert labels.main([str(BANDAI_WALK), "--out", str(folder), "--label", "improvement",
                        "--candidates", "16", "--seconds", "2", "--every", "0.3"]) == 0
    capsys.readouterr()
    assert labels.main([str(BANDAI_WALK), "--evaluate", "--seconds", "2"]) == 0
    plain = capsys.readouterr().out
    assert labels.main([str(BANDAI_WALK), "--evaluate", "--seconds", "2",
                        "--correct", f"{folder}:40"]) == 0
    corrected = capsys.readouterr().out
    assert "falls 1/1" in plain and "fell at 1.77 s" in plain  # the bundled policy, as labelled
    assert corrected.startswith(BANDAI_WALK.stem) and "mean time to the fall" in corrected
    assert corrected != plain


def test_pushed_labels_follow_each_clips_own_schedule_and_record_its_seed(tmp_path,
                                                                         monkeypatch):
    labels = _script()
    felt = []  # the pushes the labels' windows are given (the real function still runs)
    real = labels.planner_inputs
    monkeypatch.setattr(labels, "planner_inputs",
                        lambda *a, **k: felt.append(a[4]) or real(*a, **k))
    # a driver that stands longer than the base policy, made of committed fits that no later
    # round changes (the shipped file does): rounds 1-8, standing to 3.1 s on this clip
    labels_dir = SCRIPT.parent.parent / "trainer" / "labels"
    rounds = ["improvement_round1:10", "improvement_round2:3", "fits/round3_mlp64.npz:3",
              "fits/round4_mlp64.npz:2", "fits/round5_mlp64.npz:2", "fits/round6_mlp64.npz:1",
              "fits/round7_mlp64.npz:1", "fits/round8_mlp64.npz:1"]
    driver = [a for r in rounds for a in ("--correct", str(labels_dir / r))] + ["--z-clip", "3"]
    args = ["--label", "improvement", "--candidates", "16", "--seconds", "6", "--every", "0.3",
            *driver]
    # seed 1 pushes this clip first at 2.04 s, before that driver falls
    assert labels.main([str(BANDAI_WALK), "--out", str(tmp_path / "plain"), *args]) == 0
    assert labels.main([str(BANDAI_WALK), "--out", str(tmp_path / "pushed"), *args,
                        "--random-pushes", "1"]) == 0
    plain = np.load(tmp_path / "plain" / f"{BANDAI_WALK.stem}.npz")
    pushed = np.load(tmp_path / "pushed" / f"{BANDAI_WALK.stem}.npz")
    assert int(plain["push_seed"]) == -1 and int(pushed["push_seed"]) >= 0
    assert len(plain["push_start_s"]) == 0 and len(pushed["push_start_s"]) > 0
    assert felt[0] == [] and [p.start_s for p in felt[1]] == list(pushed["push_start_s"])
    first = float(pushed["push_start_s"][0])
    n = min(len(plain["t_s"]), len(pushed["t_s"]))
    before = pushed["t_s"][:n] <= first
    assert before.any() and (~before).any()
    # the same states until the first push, other states after it
    np.testing.assert_array_equal(pushed["obs"][:n][before], plain["obs"][:n][before])
    assert not np.allclose(pushed["obs"][:n][~before], plain["obs"][:n][~before])
    namespace = labels.argparse.Namespace(random_pushes=1)
    assert labels._clip_push_seed(BANDAI_10S, namespace) != int(pushed["push_seed"])


def test_speed_plays_each_clip_at_its_own_speed_in_the_range_the_same_on_every_run(tmp_path):
    labels = _script()
    args = labels.argparse.Namespace(speed=(0.55, 0.85))
    speeds = [labels._clip_speed(Path(f"clip_{i}.bvh"), args) for i in range(20)]
    assert all(0.55 <= v <= 0.85 for v in speeds) and np.ptp(speeds) > 0.1
    assert labels._clip_speed(Path("clip_3.bvh"), args) == speeds[3]
    assert labels._clip_speed(BANDAI_WALK, labels.argparse.Namespace(speed=None)) == 1.0
    own, slow = labels._keys(BANDAI_WALK, 2.0), labels._keys(BANDAI_WALK, 2.0, 0.5)
    assert slow.duration_s == own.duration_s  # the same seconds of keys, less of the motion
    np.testing.assert_allclose(slow.root_pos_m[0], own.root_pos_m[0], atol=1e-6)
    own_m = np.linalg.norm(own.root_pos_m[-1, :2] - own.root_pos_m[0, :2])
    slow_m = np.linalg.norm(slow.root_pos_m[-1, :2] - slow.root_pos_m[0, :2])
    assert slow_m < 0.7 * own_m
    args = ["--out", str(tmp_path), "--samples", "20", "--seconds", "2", "--every", "0.3"]
    assert labels.main([str(BANDAI_WALK), *args, "--speed", "0.5", "0.5"]) == 0
    assert float(np.load(tmp_path / f"{BANDAI_WALK.stem}.npz")["speed"]) == 0.5  # recorded


def test_a_speed_range_that_is_not_positive_and_rising_is_refused(capsys):
    with pytest.raises(SystemExit):
        _script().main([str(BANDAI_WALK), "--evaluate", "--speed", "0.9", "0.5"])
    assert "--speed needs 0 < LO <= HI" in capsys.readouterr().err
