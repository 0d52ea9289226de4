"""PPO on top of an exported policy (``env.base_policy``): what the environment simulates is
what the exported file does in the add-on, and configs that cannot train it are refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from trainer_helpers import tiny_config, train_tiny

from blender_addon.core.controllers import OnnxPolicy
from blender_addon.core.defaults import default_humanoid, expected_spec

CORRECTION = {"policy": {"actor": "mlp", "actor_dims": [32, 32], "output_gain": 1.0}}


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """An exported tiny policy: the base the correction trains on."""
    from trainer.export import export_checkpoint

    out = tmp_path_factory.mktemp("base")
    train_tiny(out, 1)
    export_checkpoint(out / "last.pt", out / "base.onnx")
    return out / "base.onnx"


@pytest.fixture(scope="module")
def corrected(base, tmp_path_factory):
    """2 PPO iterations of a correction on ``base``, its checkpoint and its export."""
    from trainer.export import export_checkpoint

    out = tmp_path_factory.mktemp("corrected")
    train_tiny(out, 2, env={"base_policy": str(base)}, **CORRECTION)
    info = export_checkpoint(out / "last.pt", out / "policy.onnx")
    return out, info


def test_the_export_does_what_the_environment_simulated(base, corrected):
    from trainer.checkpoint import load_checkpoint
    from trainer.config import config_from_dict
    from trainer.export import actor_from_checkpoint
    from trainer.runner import make_env

    out, info = corrected
    assert info["parity_max_abs"] <= 1e-4
    state = load_checkpoint(out / "last.pt")
    cfg = config_from_dict(state["config"])
    env = make_env(cfg)
    try:
        env.load_state_dict(state["env"])
        obs = env.obs["policy"].numpy()
        _, actor = actor_from_checkpoint(state)
        with torch.no_grad():
            mean = actor(torch.from_numpy(obs)).numpy().astype(np.float64)
        simulated = env.ctrl_from_actions(mean)
        base_ctrl = env.base_ctrl()
    finally:
        env.close()
    spec = expected_spec(default_humanoid())
    exported = OnnxPolicy(out / "policy.onnx", spec).act(obs, base_ctrl)
    uncorrected = OnnxPolicy(base, spec).act(obs, base_ctrl)
    assert np.max(np.abs(exported - simulated)) <= 1e-4
    sampled = env.sigma > 0
    change = np.abs(exported - uncorrected)
    assert change[:, sampled].max() > 1e-3  # the correction is there ...
    assert change[:, ~sampled].max() <= 1e-6  # ... only where the planner samples


def test_a_base_policy_needs_the_mlp_actor(base, tmp_path):
    from trainer.errors import ConfigError

    with pytest.raises(ConfigError, match='policy.actor = "mlp"'):
        tiny_config(tmp_path / "c.toml", env={"base_policy": str(base)})


def test_a_base_policy_needs_the_activation_its_exported_fit_has(base, tmp_path):
    from trainer.errors import ConfigError

    policy = {**CORRECTION["policy"], "activation": "tanh"}
    with pytest.raises(ConfigError, match='policy.activation = "elu"'):
        tiny_config(tmp_path / "c.toml", env={"base_policy": str(base)}, policy=policy)


def test_a_base_policy_that_observes_something_else_is_refused(base, tmp_path):
    from trainer.config import load_config
    from trainer.errors import ConfigError
    from trainer.runner import make_env

    path = tiny_config(tmp_path / "c.toml", env={"base_policy": str(base),
                                                 "observation": "tracking"}, **CORRECTION)
    with pytest.raises(ConfigError, match="its spec has observation 'keys' "
                                          "\\(config: 'tracking'\\)"):
        make_env(load_config(path))


def test_the_actor_as_a_fit_adds_to_the_base_as_the_export_does(base, corrected, tmp_path):
    """``trainer export --as-fit``, then ``scripts/planner_labels.py --correct FIT:GAIN`` on
    the base: the same policy file as ``trainer export`` (how the shipped file is made)."""
    import subprocess
    import sys

    from trainer_helpers import ROOT, run_cli

    from trainer.correction import load_fit

    out, _ = corrected
    r = run_cli("export", str(out / "last.pt"), "--as-fit", "--out", str(tmp_path / "fit.npz"))
    assert r.returncode == 0, r.stderr
    assert f"--correct {tmp_path / 'fit.npz'}:1" in r.stdout
    made = tmp_path / "made.onnx"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "planner_labels.py"), "--policy",
                        str(base), "--correct", f"{tmp_path / 'fit.npz'}:1", "--export",
                        str(made)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    spec = expected_spec(default_humanoid())
    obs = load_fit(tmp_path / "fit.npz").probe_obs.astype(np.float64)
    zero = np.zeros((len(obs), spec.action_dim))
    want = OnnxPolicy(out / "policy.onnx", spec).act(obs, zero)
    assert np.max(np.abs(OnnxPolicy(made, spec).act(obs, zero) - want)) <= 1e-4


def test_as_fit_on_a_run_without_a_base_policy_is_a_clear_error(base, tmp_path):
    from trainer_helpers import run_cli

    run = base.parent / "last.pt"
    r = run_cli("export", str(run), "--as-fit", "--out", str(tmp_path / "fit.npz"))
    assert r.returncode != 0 and "is not a correction run" in r.stderr
    assert not (tmp_path / "fit.npz").exists()
