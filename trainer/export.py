"""Export a checkpoint's actor to the ONNX file the add-on loads.

The graph is ``obs`` [batch, OBS_DIM] -> ``actions`` [batch, nu]: rsl_rl's export wrapper
(empirical normaliser + encoder-decoder + the Gaussian's mean, i.e. the deterministic action)
followed by the training environment's action clip. The ``PolicySpec`` (humanoid hash,
observation layout, action mode and scale, key intervals, ...) goes into the metadata under
``METADATA_KEY``. Before anything is written, ``onnx.checker`` runs and ONNX Runtime must match
torch within ``PARITY_TOL`` on a batch of real observations (the checkpoint's own).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from torch import nn

from blender_addon.core.contract import INPUT_NAME, METADATA_KEY, OUTPUT_NAME, PolicySpec
from blender_addon.core.defaults import default_humanoid, expected_spec
from blender_addon.core.observation import OBS_DIM
from blender_addon.core.sim import ActuatorLayout

from .checkpoint import load_checkpoint
from .config import TrainConfig, config_from_dict
from .errors import CheckpointError
from .model import rsl_rl_models

PARITY_TOL = 1e-4


class ExportedActor(nn.Module):
    """Deterministic actor: normaliser -> encoder-decoder -> mean -> clip."""

    def __init__(self, actor, action_clip: float):
        super().__init__()
        self.inner = actor.as_onnx(verbose=False)
        self.action_clip = float(action_clip)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.clamp(self.inner(obs), -self.action_clip, self.action_clip)


def build_actor(cfg: TrainConfig, num_actions: int):
    actor_cfg, _ = rsl_rl_models(cfg.policy)
    cls = actor_cfg.pop("class_name")
    obs = TensorDict({"policy": torch.zeros(1, OBS_DIM)}, batch_size=[1])
    return cls(obs, {"actor": ["policy"]}, "actor", num_actions, **actor_cfg)


def spec_for(cfg: TrainConfig, iteration: int) -> PolicySpec:
    e = cfg.env
    interval = (1 / 30, 1 / 30) if e.observation == "tracking" else tuple(e.key_interval_s)
    return expected_spec(default_humanoid(), action_mode=e.action_mode,
                         action_scale=float(e.action_scale), observation=e.observation,
                         velocity_lead_s=float(e.velocity_lead_s),
                         key_interval_s=interval,
                         # trained on the dense mocap: the add-on has only the keys' slerp
                         reference="kinematic" if e.reference == "kinematic" else "slerp",
                         notes=f"trainer checkpoint after {iteration} PPO iterations, trained "
                               f"on the {e.reference} reference")


def actor_from_checkpoint(state: dict) -> tuple[TrainConfig, nn.Module]:
    cfg = config_from_dict(state["config"])
    nu = ActuatorLayout.of(default_humanoid()).nu
    actor = build_actor(cfg, nu)
    try:
        actor.load_state_dict(state["actor"])
    except (RuntimeError, KeyError) as exc:
        raise CheckpointError(f"the checkpoint's actor does not fit its config: "
                              f"{' '.join(str(exc).split())[:200]}") from exc
    actor.eval()
    return cfg, ExportedActor(actor, cfg.env.action_clip).eval()


def _onnx_session(path: str):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    return ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])


def _export_correction(cfg: TrainConfig, actor, obs: np.ndarray, out) -> dict:
    """A correction run's export: its base policy's file plus the actor as one more fit."""
    from .correction_export import export_corrected
    from .residual import correction_fit, planner_sigma

    sigma = planner_sigma(default_humanoid())
    fit = correction_fit(actor, sigma, obs)
    r = export_corrected(Path(cfg.env.base_policy), [(cfg.env.action_scale, fit)], sigma,
                         Path(out), obs)
    return {**r, "batch": int(len(obs))}


def export_checkpoint(ckpt: str | Path, out: str | Path) -> dict:
    """Write ``out``; returns the spec and the measured parity."""
    import onnx

    state = load_checkpoint(ckpt)
    cfg, model = actor_from_checkpoint(state)
    obs = state["env"]["obs_policy"].float()
    if obs.ndim != 2 or obs.shape[1] != OBS_DIM:
        raise CheckpointError(f"checkpoint {ckpt} holds observations of shape "
                              f"{tuple(obs.shape)}, expected [N, {OBS_DIM}]")
    if cfg.env.base_policy:
        return _export_correction(cfg, model.inner, obs.numpy(), out)
    spec = spec_for(cfg, int(state["iteration"]))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        raw = os.path.join(tmp, "raw.onnx")
        with torch.no_grad():
            torch.onnx.export(model, (obs[:1],), raw, input_names=[INPUT_NAME],
                              output_names=[OUTPUT_NAME], opset_version=17, dynamo=False,
                              dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}})
            expected = model(obs).numpy()
        proto = onnx.load(raw)
        onnx.helper.set_model_props(proto, {METADATA_KEY: spec.to_json()})
        onnx.checker.check_model(proto, full_check=True)
        final = os.path.join(tmp, "policy.onnx")
        onnx.save(proto, final)
        got = _onnx_session(final).run([OUTPUT_NAME], {INPUT_NAME: obs.numpy()})[0]
        parity = float(np.max(np.abs(got - expected)))
        if not parity <= PARITY_TOL:
            raise RuntimeError(f"ONNX Runtime differs from torch by {parity:.3g} (> "
                               f"{PARITY_TOL}); nothing was written")
        os.replace(final, out)
    return {"path": str(out), "spec": spec, "parity_max_abs": parity, "batch": int(len(obs))}
