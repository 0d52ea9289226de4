"""``trainer bench``: the training loop's rate beside the physics-only rate, in one run."""

from __future__ import annotations

import json
import re

from trainer_helpers import run_cli

from trainer.cli import CONFIGS
from trainer.config import load_config


def _bench(spincount: str | None) -> dict:
    out = run_cli("bench", "--json", "--iterations", "1", "--num-envs", "4",
                  env={"GOMP_SPINCOUNT": spincount})
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)


def test_bench_reports_the_loop_beside_physics_with_the_openmp_spin_it_ran_under():
    figures = _bench(None)
    assert figures["num_envs"] == 4
    # the full loop is the same collection plus the update
    assert 0 < figures["full_loop_steps_per_s"] < figures["collection_steps_per_s"]
    assert 0 < figures["full_loop_over_physics"] < 1
    # the CLI shortens libgomp's spin unless the user chose one
    assert figures["gomp_spincount"] == "10000"
    assert _bench("300000")["gomp_spincount"] == "300000"


def test_bench_against_a_baseline_runs_both_configs_alternately_and_means_each(tmp_path):
    # the candidate differs from default.toml in its PPO epochs only; its data path does not
    # exist here, so both run on the bundled clip
    text = (CONFIGS / "default.toml").read_text()
    epochs = load_config(CONFIGS / "default.toml").ppo.num_learning_epochs
    candidate = tmp_path / "candidate.toml"
    candidate.write_text(re.sub(r"num_learning_epochs = \d+",
                                f"num_learning_epochs = {epochs + 1}", text))
    out = run_cli("bench", "--json", "--iterations", "1", "--num-envs", "4", "--config",
                  str(candidate), "--against", "default", "--repeats", "1")
    assert out.returncode == 0, out.stderr[-2000:]
    figures = json.loads(out.stdout)
    assert figures["configs"]["candidate"] == str(candidate)
    base, cand = figures["runs"]["baseline"], figures["runs"]["candidate"]
    assert len(base) == len(cand) == 1
    assert base[0]["ppo"].startswith(f"{epochs} epochs")
    assert cand[0]["ppo"].startswith(f"{epochs + 1} epochs")
    for name, rows in figures["runs"].items():
        assert figures["mean"][name]["full_loop_over_physics"] == rows[0]["full_loop_over_physics"]


def test_bench_refuses_zero_repeats_with_one_line():
    out = run_cli("bench", "--against", "default", "--repeats", "0")
    assert out.returncode != 0 and "--repeats 0" in out.stderr


def test_the_benchs_bursts_between_iterations_leave_the_training_episodes_as_they_were(
        tmp_path):
    import numpy as np
    import torch
    from trainer_helpers import tiny_config

    from trainer.bench import _Bursts
    from trainer.runner import make_env

    cfg = load_config(tiny_config(tmp_path / "tiny.toml", env={"num_envs": 4, "threads": 1}))
    plain, bursted = make_env(cfg), make_env(cfg)
    bursts = _Bursts(bursted, seconds_each=0.05)
    actions = torch.randn(12, 4, plain.num_actions, generator=torch.Generator().manual_seed(1))
    for t, a in enumerate(actions):
        if t in (3, 8):
            bursts()
        (o1, r1, d1, _), (o2, r2, d2, _) = plain.step(a * 0.2), bursted.step(a * 0.2)
        assert torch.equal(o1["policy"], o2["policy"]) and torch.equal(r1, r2)
        assert torch.equal(d1, d2)
    assert plain.take_stats() == bursted.take_stats()
    assert bursts.physics[0] > 0 and bursts.env_only[0] > 0
    assert np.all(np.array(bursts.physics[1:] + bursts.env_only[1:]) > 0)
