"""Checkpoints (weights-only, exact resume, corrupt files), the ONNX export (parity, contract,
rejection of mismatched specs) and ``evaluate`` (metrics.json fields, Figure 3)."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
import torch
from trainer_helpers import WALK, run_cli, train_tiny

from blender_addon.core.contract import INPUT_NAME, METADATA_KEY, OUTPUT_NAME, PolicyError
from blender_addon.core.controllers import OnnxPolicy
from blender_addon.core.defaults import default_humanoid, expected_spec
from blender_addon.core.observation import OBS_LAYOUT


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """3 iterations of the tiny config with a checkpoint after the 2nd."""
    out = tmp_path_factory.mktemp("run")
    trainer, history = train_tiny(out, 3, run={"save_interval": 2})
    return out, history


@pytest.fixture(scope="module")
def policy(run, tmp_path_factory):
    from trainer.export import export_checkpoint

    path = tmp_path_factory.mktemp("policy") / "policy.onnx"
    return path, export_checkpoint(run[0] / "last.pt", path)


def test_checkpoints_load_with_weights_only(run):
    state = torch.load(run[0] / "model_2.pt", weights_only=True)
    assert state["iteration"] == 2 and state["format"] == "physics_inbetween.trainer/1"
    assert "obs_normalizer._mean" in state["actor"] and state["env"]["sim_state"].ndim == 2
    assert (run[0] / "model_3.pt").is_file() and (run[0] / "last.pt").is_file()


def test_a_run_resumed_with_a_new_fixed_learning_rate_uses_it(run, tmp_path):
    from dataclasses import replace

    from trainer.config import load_config
    from trainer.runner import Trainer, make_env

    out, _ = run
    cfg = load_config(out / "tiny.toml")
    assert cfg.ppo.schedule == "fixed"
    slower = replace(cfg, ppo=replace(cfg.ppo, learning_rate=cfg.ppo.learning_rate / 3))
    env = make_env(slower)
    trainer = Trainer(env, slower, tmp_path / "resumed", quiet=True)
    trainer.resume(out / "model_2.pt")
    env.close()
    rates = [g["lr"] for g in trainer.alg.optimizer.param_groups]
    assert rates and rates == pytest.approx([cfg.ppo.learning_rate / 3] * len(rates))
    assert trainer.alg.learning_rate == pytest.approx(cfg.ppo.learning_rate / 3)


def test_resume_gives_the_same_next_iteration_losses(run, tmp_path):
    from trainer.config import load_config
    from trainer.runner import Trainer, make_env

    out, history = run
    cfg = load_config(out / "tiny.toml")
    env = make_env(cfg)
    trainer = Trainer(env, cfg, tmp_path / "resumed", quiet=True)
    assert trainer.resume(out / "model_2.pt")  # episodes in flight restored exactly
    assert trainer.current_learning_iteration == 2
    row = trainer.learn(1)[-1]
    env.close()
    want = history[2]
    assert row["iteration"] == want["iteration"] == 3
    for key in ("loss_value", "loss_surrogate", "loss_entropy", "mean_step_reward"):
        assert row[key] == pytest.approx(want[key], rel=1e-4, abs=1e-7), key


def test_corrupt_checkpoint_is_a_clear_error(tmp_path, run):
    bad = tmp_path / "bad.pt"
    bad.write_bytes((run[0] / "last.pt").read_bytes()[:5000])  # truncated
    r = run_cli("export", str(bad), "--out", str(tmp_path / "p.onnx"))
    assert r.returncode == 2 and "corrupt or not a trainer checkpoint" in r.stderr
    assert r.stderr.strip().count("\n") == 0 and not (tmp_path / "p.onnx").exists()
    r = run_cli("train", "--resume", str(bad), "--out", str(tmp_path / "r"))
    assert r.returncode == 2 and "corrupt" in r.stderr


def test_export_matches_torch_on_real_observations_and_loads_in_the_core(policy, run):
    from trainer.checkpoint import load_checkpoint
    from trainer.export import actor_from_checkpoint

    path, info = policy
    assert info["parity_max_abs"] <= 1e-4 and info["batch"] >= 8
    model = onnx.load(path)
    onnx.checker.check_model(model)
    assert [i.name for i in model.graph.input] == [INPUT_NAME]
    assert [o.name for o in model.graph.output] == [OUTPUT_NAME]
    ctrl = OnnxPolicy(path, expected_spec(default_humanoid()))  # validates the spec
    assert ctrl.spec.action_mode == "residual" and ctrl.spec.observation == "keys"
    state = load_checkpoint(run[0] / "last.pt")
    assert state["config"]["env"]["reference"] == "mocap" and ctrl.reference == "slerp"
    from trainer.config import config_from_dict
    from trainer.export import spec_for

    kin = config_from_dict({**state["config"], "env": {**state["config"]["env"],
                                                         "reference": "kinematic"}})
    assert spec_for(kin, 1).reference == "kinematic"  # the add-on feeds what it trained on
    obs = state["env"]["obs_policy"].numpy()
    _, torch_actor = actor_from_checkpoint(state)
    with torch.no_grad():
        want = torch_actor(torch.from_numpy(obs)).numpy()
    base = np.zeros((len(obs), want.shape[1]))
    assert np.max(np.abs(ctrl.act(obs, base) - want)) <= 1e-4  # action_scale 1, residual


def _with_spec(src, dst, **changes):
    from blender_addon.core.contract import PolicySpec

    model = onnx.load(src)
    meta = {p.key: p.value for p in model.metadata_props}
    spec = PolicySpec.from_json(meta[METADATA_KEY])
    raw = json.loads(spec.to_json())
    raw.update(changes)
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, {METADATA_KEY: json.dumps(raw)})
    onnx.save(model, dst)
    return dst


def test_exported_policy_with_a_mismatched_spec_is_rejected(policy, tmp_path):
    path, _ = policy
    other = _with_spec(path, tmp_path / "other_humanoid.onnx", humanoid_hash="0123456789abcdef")
    with pytest.raises(PolicyError, match="trained for humanoid 0123456789abcdef"):
        OnnxPolicy(other, expected_spec(default_humanoid()))
    bigger = expected_spec(default_humanoid(), obs_layout=OBS_LAYOUT + (("extra", 3),))
    with pytest.raises(PolicyError, match="observation v1 with 598 values, this build builds "
                                          "v1 with 601"):
        OnnxPolicy(path, bigger)


def test_evaluate_writes_metrics_and_figure3(policy, tmp_path):
    path, _ = policy
    r = run_cli("evaluate", "--policy", str(path), "--data", str(WALK), "--interval", "1.0",
                "--pushes", "random:3", "--out", str(tmp_path / "ev"))
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    fields = {"fall_rate", "key_mpjpe_m", "key_root_error_m", "inbetween_mpjpe_m",
              "mean_reward", "penetration_mean_mm", "float_mean_mm", "foot_skate_mm_per_frame",
              "jerk_m_per_s3", "wall_time_s", "mocap_foot_skate_mm_per_frame"}
    for role in ("policy", "baseline"):
        agg = m[role]["aggregate"]
        assert fields <= set(agg) and agg["clips"] == 1
        assert all(np.isfinite(agg[f]) for f in fields)
        assert len(m[role]["figure3_reward_by_phase"]) == 30
        assert 0.0 <= agg["mean_reward"] <= 1.0
    assert m["controllers"]["baseline"].startswith("key-tracker")
    png = (tmp_path / "ev" / "figure3.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_evaluate_keeps_only_clips_of_at_least_min_seconds(tmp_path):
    from trainer_helpers import BANDAI

    from trainer.data import load_clips
    from trainer.evaluate import evaluate

    every = load_clips(str(BANDAI))
    seconds = {n: (len(r) - 1) / 30.0 for n, r in zip(every.names, every.root_pos_m)}
    cut = sorted(seconds.values())[-2]  # the two longest clips
    m = evaluate("baseline", str(BANDAI), tmp_path / "ev", min_seconds=cut)
    kept = [c["clip"] for c in m["policy"]["per_clip"]]
    assert sorted(kept) == sorted(n for n, s in seconds.items() if s >= cut) and len(kept) == 2
    assert m["min_seconds"] == cut


def test_evaluate_with_no_clip_long_enough_is_a_clear_error(tmp_path):
    r = run_cli("evaluate", "--policy", "baseline", "--data", str(WALK), "--min-seconds", "60",
                "--out", str(tmp_path / "ev"))
    assert r.returncode == 2
    assert "no clips" in r.stderr and "60 s" in r.stderr
    assert not (tmp_path / "ev").exists()


def test_gates_read_the_figures_of_two_evaluations(policy, tmp_path):
    from trainer.gates import gate_rows

    path, _ = policy
    dirs = {}
    for pushes in ("none", "random:1"):
        d = dirs[pushes] = tmp_path / pushes.replace(":", "_")
        r = run_cli("evaluate", "--policy", str(path), "--data", str(WALK), "--pushes", pushes,
                    "--out", str(d))
        assert r.returncode == 0, r.stderr
    metrics = [json.loads((dirs[k] / "metrics.json").read_text()) for k in ("none", "random:1")]
    rows = {r.figure: r for r in gate_rows(*metrics)}
    agg = metrics[0]["policy"]["aggregate"]
    assert rows["fall rate, no pushes"].value == pytest.approx(100 * agg["fall_rate"])
    assert rows["key-hit MPJPE"].value == pytest.approx(100 * agg["key_mpjpe_m"])
    assert rows["key-hit MPJPE"].gate_met == (agg["key_mpjpe_m"] <= 0.10)
    ratio = agg["mean_reward"] / metrics[0]["baseline"]["aggregate"]["mean_reward"]
    assert rows["mean per-frame imitation reward / baseline's"].value == pytest.approx(ratio)
    r = run_cli("gates", str(dirs["none"]), str(dirs["random:1"]))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 2 + len(rows)  # header, separator, one line per gate
    assert all(f"| {figure} |" in r.stdout for figure in rows)


def test_sigterm_saves_a_checkpoint_that_resumes(tmp_path):
    import os
    import signal
    import subprocess
    import sys

    from trainer_helpers import ROOT, tiny_config

    cfg = tiny_config(tmp_path / "tiny.toml", run={"max_iterations": 1000, "save_interval": 500,
                                                   "tensorboard": False})
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "trainer", "train", "--config", str(cfg),
                             "--out", str(run_dir)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    for line in proc.stdout:  # wait for a finished iteration
        if line.lstrip().startswith("it "):
            break
    proc.send_signal(signal.SIGTERM)
    rest = proc.stdout.read()
    assert proc.wait(timeout=120) == 130, rest
    saved = run_dir / "interrupted.pt"
    assert saved.is_file() and "interrupted" in rest
    state = torch.load(saved, weights_only=True)
    assert state["iteration"] >= 1
    r = run_cli("train", "--resume", str(saved), "--out", str(tmp_path / "more"),
                "--iterations", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "more" / f"model_{state['iteration'] + 1}.pt").is_file()


def test_evaluate_passes_the_assist_to_the_engine(tmp_path):
    from trainer.evaluate import evaluate

    falls = {}
    for assist in (0.0, 1.0):
        m = evaluate("baseline", str(WALK), tmp_path / str(assist), assist=assist)
        assert m["assist"] == assist
        falls[assist] = m["policy"]["aggregate"]["fall_rate"]
    assert falls == {0.0: 1.0, 1.0: 0.0}  # the key tracker falls on its own, not when assisted


def test_evaluate_with_the_learned_reference(tmp_path):
    from trainer_helpers import ROOT

    from trainer.evaluate import evaluate

    tiny = ROOT / "tests" / "data" / "kinematic" / "tiny_kinematic.onnx"
    m = {ref: evaluate("baseline", str(WALK), tmp_path / ref, reference=ref,
                       kinematic_model=str(tiny) if ref == "kinematic" else None)
         for ref in ("slerp", "kinematic")}
    assert m["kinematic"]["reference"] == "kinematic"
    a, b = (m[r]["policy"]["per_clip"][0]["inbetween_mpjpe_m"] for r in ("slerp", "kinematic"))
    assert a != b
    with pytest.raises(ValueError, match="slerp or kinematic"):
        evaluate("baseline", str(WALK), tmp_path / "x", reference="spline")


def test_evaluate_runs_the_planner_through_the_add_ons_request(tmp_path):
    from trainer.evaluate import evaluate

    m = evaluate("planner", str(WALK), tmp_path / "planner", reference="kinematic",
                 baseline="tracker", budget=60)
    assert m["controllers"]["policy"].startswith("planner")
    assert m["controllers"]["baseline"].startswith("key-tracker")
    planned, tracked = (m[r]["aggregate"] for r in ("policy", "baseline"))
    assert tracked["fall_rate"] == 1.0  # PD on the reference falls within ~1 s
    # a budget this small (6 kept states) does not last the whole 9 s walk, but longer
    assert (planned["fall_time_s"] or 9.0) > tracked["fall_time_s"] + 1.0
    assert m["budget"] == 60
