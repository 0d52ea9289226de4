"""PPO on top of an exported policy: the base policy's PD targets, plus a correction the PPO
actor (``model.CorrectionActor``) learns in units of the planner's sampling noise σ, on the
coordinates the planner samples. The same form as DAgger's fits (``trainer.correction``), so
``trainer export`` folds it into the base file as one more fit, and the add-on runs the result
as any other policy file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .config import EnvConfig
from .correction import CorrectionFit, probe_states
from .errors import ConfigError


def planner_sigma(humanoid) -> np.ndarray:
    """[nu] rad: the default planner's sampling noise (0 on coordinates it does not sample)."""
    from blender_addon.core.planner import PlannerConfig, sampling_noise_rad

    return sampling_noise_rad(humanoid, PlannerConfig())


def load_base_policy(cfg: EnvConfig, humanoid):
    """The ``cfg.base_policy`` file as a controller, refused unless its spec observes and
    follows what the environment gives it."""
    from blender_addon.core.controllers import OnnxPolicy
    from blender_addon.core.defaults import expected_spec

    from .config import TrainConfig
    from .export import spec_for

    policy = OnnxPolicy(Path(cfg.base_policy), expected_spec(humanoid))
    trained = spec_for(TrainConfig(env=cfg), 0)  # what a policy trained on cfg would say
    fields = ("observation", "reference", "velocity_lead_s", "action_mode")
    wrong = [f"{k} {getattr(policy.spec, k)!r} (config: {getattr(trained, k)!r})"
             for k in fields if getattr(policy.spec, k) != getattr(trained, k)]
    if wrong:
        raise ConfigError(f"env.base_policy {cfg.base_policy}: its spec has " + ", ".join(wrong))
    return policy


def correction_fit(actor, sigma: np.ndarray, obs: np.ndarray) -> CorrectionFit:
    """The PPO actor's mean (normaliser, ELU MLP) as a ``CorrectionFit`` on the sampled
    coordinates; ``obs``: a few real observations, kept as the fit's probes."""
    norm = actor.obs_normalizer
    linears = [m for m in actor.mlp if hasattr(m, "weight")]
    sampled = np.asarray(sigma) > 0
    layers = [(m.weight.detach().double().numpy().T, m.bias.detach().double().numpy())
              for m in linears]
    w, b = layers[-1]
    layers[-1] = (w[:, sampled], b[sampled])
    mean = norm._mean.detach().double().numpy().reshape(-1)
    scale = norm._std.detach().double().numpy().reshape(-1) + norm.eps
    return CorrectionFit(mean, scale, tuple(layers), probe_states(np.asarray(obs)))


def save_checkpoint_fit(ckpt, out) -> float:
    """Write a correction run's actor as a fit file; returns the gain it is added with."""
    from blender_addon.core.defaults import default_humanoid

    from .checkpoint import load_checkpoint
    from .correction import save_fit
    from .export import actor_from_checkpoint

    state = load_checkpoint(ckpt)
    cfg, model = actor_from_checkpoint(state)
    if not cfg.env.base_policy:
        raise ConfigError(f"{ckpt} is not a correction run (its config has no env.base_policy)")
    obs = state["env"]["obs_policy"].numpy()
    save_fit(correction_fit(model.inner, planner_sigma(default_humanoid()), obs), Path(out))
    return float(cfg.env.action_scale)
