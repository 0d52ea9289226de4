"""The command line with the planner (the physics default): its report, its refusals, exit codes
for a blow-up and a bug, and nothing written when anything fails."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from fixture_paths import BANDAI_10S

from blender_addon.cli import main
from blender_addon.core.bvh import read_bvh, write_bvh
from blender_addon.core.planner import DEFAULT_SAMPLES, PlannerConfig

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def clip_2s(tmp_path_factory) -> Path:
    """The first 2 s of a held-out-style walk, as a BVH file."""
    motion = read_bvh(BANDAI_10S)
    short = motion.__class__(motion.joints, motion.frame_time_s, motion.channel_values[:61])
    path = tmp_path_factory.mktemp("clips") / "walk_2s.bvh"
    write_bvh(short, path)
    return path


def test_the_planner_is_the_default_and_reports_its_search(clip_2s, tmp_path, capsys):
    out, report = tmp_path / "o.bvh", tmp_path / "r.json"
    assert main(["inbetween", str(clip_2s), "--out", str(out), "--report", str(report),
                 "--budget", "40", "--no-guided-plan"]) == 0
    rep = json.loads(report.read_text())
    assert rep["controller"].startswith("planner") and rep["reference"] == "kinematic"
    planner = rep["planner"]
    assert planner["samples_per_segment"] == 40 and planner["kept_states"] == 4
    assert planner["segments"] == 20 and planner["physics_steps"] >= 40 * 20 * 24
    assert read_bvh(out).num_frames == 61
    assert "planner (sampling, physical) (kinematic reference)" in capsys.readouterr().out


def test_by_default_the_planner_plans_first_guided_by_the_bundled_policy(clip_2s, tmp_path):
    out, report = tmp_path / "o.bvh", tmp_path / "r.json"
    assert main(["inbetween", str(clip_2s), "--out", str(out), "--report", str(report),
                 "--budget", "40", "--restarts", "1", "--fall-restarts", "0"]) == 0
    planner = json.loads(report.read_text())["planner"]
    plans = planner.get("restarts")
    if plans is None:  # the guided plan was close enough and is the report
        assert planner["samples_per_segment"] == 20 and planner["guide"].startswith("policy")
    else:  # it missed: the unguided plan followed
        assert [(p["seed"], p.get("guided", False)) for p in plans] == [(0, True), (0, False)]
        assert plans[0]["fell"] or plans[0]["key_mpjpe_m"] > 0.10


def test_refine_plans_twice_and_reports_the_second_pass(clip_2s, tmp_path, capsys):
    out, report = tmp_path / "o.bvh", tmp_path / "r.json"
    assert main(["inbetween", str(clip_2s), "--out", str(out), "--report", str(report),
                 "--budget", "20", "--refine"]) == 0
    planner = json.loads(report.read_text())["planner"]
    assert planner["samples_per_segment"] == 20 and planner["refine_samples_per_segment"] == 20
    assert planner["physics_steps"] >= 2 * 20 * 20 * 24  # both passes
    assert isinstance(planner["refined"], bool) and read_bvh(out).num_frames == 61


def test_restarts_plan_again_while_the_keys_are_missed_and_report_every_plan(clip_2s, tmp_path):
    out, report = tmp_path / "o.bvh", tmp_path / "r.json"
    assert main(["inbetween", str(clip_2s), "--out", str(out), "--report", str(report),
                 "--budget", "20", "--restarts", "3", "--seed", "3", "--no-guided-plan"]) == 0
    rep = json.loads(report.read_text())
    plans = rep["planner"]["restarts"]
    # at 20 samples seed 3 misses these keys by more than 10 cm and seed 4 does not: two plans
    assert [p["seed"] for p in plans] == [3, 4] and plans[1]["key_mpjpe_m"] <= 0.10
    # another plan only after plans that fell or missed by more than 10 cm
    assert all(p["fell"] or p["key_mpjpe_m"] > 0.10 for p in plans[:-1])
    kept = rep["planner"]["restart_kept"]
    assert rep["seed"] == plans[kept]["seed"]
    assert plans[kept] == min(plans, key=lambda p: (p["fell"], p["key_mpjpe_m"]))
    assert rep["planner"]["physics_steps"] == sum(p["physics_steps"] for p in plans)
    assert read_bvh(out).num_frames == 61


@pytest.mark.parametrize("extra, needle", [
    (["--assist", "0.5"], "the planner is fully physical"),
    (["--budget", "3"], "at least 20"),
    (["--controller", "tracker", "--budget", "50"], "applies to the planner only"),
    (["--controller", "policy", "--policy", "none"], "contradicts"),
    (["--controller", "tracker", "--refine"], "(refine) applies to the planner only"),
    (["--mode", "kinematic", "--refine"], "--refine only apply to --mode physics"),
    (["--controller", "tracker", "--restarts", "2"], "apply to the planner only"),
    (["--restarts", "9"], "restarts (whole plans, 1-8)"),
    (["--mode", "kinematic", "--restarts", "2"], "--restarts only apply to --mode physics"),
    (["--controller", "tracker", "--fall-restarts", "1"], "after falls, 0-8) apply to the planner"),
    (["--fall-restarts", "-1"], "whole plans after falls, 0-8"),
    (["--mode", "kinematic", "--fall-restarts", "0"],
     "--fall-restarts only apply to --mode physics"),
])
def test_options_the_planner_cannot_take_exit_2_and_write_nothing(clip_2s, tmp_path, capsys,
                                                                  extra, needle):
    out = tmp_path / "o.bvh"
    assert main(["inbetween", str(clip_2s), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())


def test_a_blow_up_exits_3_and_writes_nothing(clip_2s, tmp_path, capsys):
    out, report = tmp_path / "o.bvh", tmp_path / "r.json"
    assert main(["inbetween", str(clip_2s), "--out", str(out), "--report", str(report),
                 "--budget", "20", "--push", "0.5:Chest:1,0,0:10000000"]) == 3
    assert "blew up" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_a_report_into_a_missing_folder_fails_before_the_run_and_leaves_no_output(
        clip_2s, tmp_path, capsys):
    out = tmp_path / "o.bvh"
    assert main(["inbetween", str(clip_2s), "--out", str(out), "--controller", "tracker",
                 "--report", str(tmp_path / "nowhere" / "r.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_a_bug_is_a_traceback_and_exit_1_not_bad_input(clip_2s, tmp_path):
    """A ValueError from inside the run (here: numpy, planted) is no user error."""
    code = (
        "import sys, numpy as np\n"
        "import blender_addon.core.engine as engine\n"
        "def broken(*a, **k):\n"
        "    np.zeros(2).reshape(3)\n"
        "engine.run_inbetween = broken\n"
        "from blender_addon.cli import main\n"
        f"sys.exit(main(['inbetween', {str(clip_2s)!r}, '--out', {str(tmp_path / 'o.bvh')!r},"
        " '--controller', 'tracker']))\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 1
    assert "Traceback" in done.stderr and "cannot reshape" in done.stderr
    assert not (tmp_path / "o.bvh").exists()


def test_mujoco_leaves_no_log_in_the_working_folder(clip_2s, tmp_path):
    done = subprocess.run([sys.executable, "-m", "blender_addon", "inbetween", str(clip_2s),
                           "--out", str(tmp_path / "o.bvh"), "--budget", "20", "--push",
                           "0.5:Chest:1,0,0:10000000"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300, env={"PYTHONPATH": str(ROOT)})
    assert done.returncode == 3, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_bench_reports_the_planner_beside_the_raw_rollout_rate(capsys):
    assert main(["bench", "--json", "--seconds", "0.3", "--planner-seconds", "2",
                 "--planner-budgets", "20"]) == 0
    figures = json.loads(capsys.readouterr().out)
    samples = figures["planner_samples_per_segment"]
    # each segment simulates samples // kept candidates from each of its kept states (270 of 275)
    kept = PlannerConfig(samples=samples).kept_states()
    assert figures["planner_physics_steps_per_motion_s"] >= samples // kept * kept * 240
    # A rate, not a timing gate: the share is the raw rate over the planner's, both measured.
    raw_us = figures["rollout_us_per_physics_step_2threads"]
    planner_us = figures["planner_us_per_physics_step"]
    assert raw_us > 0 and planner_us > 0
    assert figures["planner_share_of_rollout_rate"] == pytest.approx(raw_us / planner_us, rel=0.02)
    assert figures["planner_motion_s"] == 2.0 and figures["planner_plans"] >= 1
    assert figures["seconds_to_parse_demo_bvh"] > 0
    assert figures["seconds_to_inbetween_10s_clip_kinematic"] > 0
    # A second budget in the same sitting carries its samples in its figures' names.
    # (its guided first plan has half its samples; kept, it is the report's plan)
    assert figures["planner_samples_per_segment_20samples"] in (10, 20)
    steps_20 = figures["planner_physics_steps_per_motion_s_20samples"]
    # the default budget without the guided plan, the same sitting's baseline
    assert figures["planner_samples_per_segment_unguided"] == DEFAULT_SAMPLES
    assert not figures["planner_guided_plan_kept_unguided"]
    assert 10 * 240 <= steps_20 < figures["planner_physics_steps_per_motion_s_unguided"]
