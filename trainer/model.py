"""The paper's encoder-decoder actor as an rsl_rl model class, a plain MLP actor for a
correction on a base policy, and the rsl_rl model configs.

The keyframe part of the observation (the OBS_LAYOUT fields named in ``KEY_FIELDS``) goes
through the encoder to a latent z; z concatenated with the simulated part (``SIM_FIELDS``) goes
through the decoder to the action mean. Everything else (empirical normaliser, Gaussian with
a learned state-independent std, log-probabilities, ONNX export wrapper) is rsl_rl's
``MLPModel`` machinery: only its ``mlp`` is replaced. The critic is rsl_rl's plain MLP.
"""

from __future__ import annotations

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import MLP
from tensordict import TensorDict
from torch import nn

from blender_addon.core.observation import OBS_DIM, OBS_LAYOUT

from .config import PolicyConfig

KEY_FIELDS = ("key_current_pose", "key_next_pose", "key_next_offset", "time_to_arrival_s",
              "time_to_arrival_embedding")
SIM_FIELDS = ("sim_body_state", "sim_offset_from_key_current", "sim_offset_from_key_next")


def layout_indices(names: tuple[str, ...]) -> list[int]:
    """Observation columns of the named OBS_LAYOUT fields, in layout order."""
    out, start = [], 0
    known = [n for n, _ in OBS_LAYOUT]
    for bad in set(names) - set(known):
        raise ValueError(f"observation field {bad!r} is not in OBS_LAYOUT: {', '.join(known)}")
    for name, size in OBS_LAYOUT:
        if name in names:
            out.extend(range(start, start + size))
        start += size
    return out


def quiet_output(mlp: nn.Sequential, gain: float) -> None:
    """Scale ``mlp``'s last layer by ``gain`` and zero its bias: an untrained residual actor
    then adds next to nothing to its base."""
    with torch.no_grad():
        mlp[-1].weight.mul_(gain)
        mlp[-1].bias.zero_()


class KeyframeEncoderDecoder(nn.Module):
    """``x`` [B, OBS_DIM] (normalised) -> action mean [B, num_actions]."""

    def __init__(self, num_actions: int, encoder_dims, latent_dim: int, decoder_dims,
                 activation: str, output_gain: float):
        super().__init__()
        key_idx, sim_idx = layout_indices(KEY_FIELDS), layout_indices(SIM_FIELDS)
        self.register_buffer("key_idx", torch.tensor(key_idx, dtype=torch.long))
        self.register_buffer("sim_idx", torch.tensor(sim_idx, dtype=torch.long))
        self.encoder = MLP(len(key_idx), latent_dim, list(encoder_dims), activation)
        self.decoder = MLP(latent_dim + len(sim_idx), num_actions, list(decoder_dims), activation)
        quiet_output(self.decoder, output_gain)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        return self.encoder(x.index_select(-1, self.key_idx))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = self.encode(x)
        return self.decoder(torch.cat([z, x.index_select(-1, self.sim_idx)], dim=-1))


class EncoderDecoderActor(MLPModel):
    """rsl_rl ``MLPModel`` whose MLP is the keyframe encoder-decoder."""

    def __init__(self, obs: TensorDict, obs_groups: dict, obs_set: str, output_dim: int,
                 encoder_dims=(256, 256), latent_dim: int = 64, decoder_dims=(512, 256),
                 activation: str = "elu", obs_normalization: bool = True,
                 distribution_cfg: dict | None = None, output_gain: float = 0.01):
        super().__init__(obs, obs_groups, obs_set, output_dim, hidden_dims=(8,),
                         activation=activation, obs_normalization=obs_normalization,
                         distribution_cfg=distribution_cfg)
        if self.obs_dim != OBS_DIM:
            raise ValueError(f"the actor reads groups {self.obs_groups} with {self.obs_dim} "
                             f"values; the encoder-decoder needs the {OBS_DIM} of OBS_LAYOUT")
        self.mlp = KeyframeEncoderDecoder(output_dim, encoder_dims, latent_dim, decoder_dims,
                                          activation, output_gain)


class CorrectionActor(MLPModel):
    """rsl_rl ``MLPModel`` (normaliser, ELU MLP, Gaussian) whose last layer starts near zero:
    a correction on a base policy that starts as the base policy itself."""

    def __init__(self, obs: TensorDict, obs_groups: dict, obs_set: str, output_dim: int,
                 hidden_dims=(256, 256), output_gain: float = 0.01, **kwargs):
        super().__init__(obs, obs_groups, obs_set, output_dim, hidden_dims=hidden_dims,
                         **kwargs)
        quiet_output(self.mlp, output_gain)


OBS_GROUPS = {"actor": ["policy"], "critic": ["policy", "critic"]}


def rsl_rl_models(p: PolicyConfig) -> tuple[dict, dict]:
    """(actor cfg, critic cfg) for rsl_rl's ``construct_algorithm``."""
    if p.actor == "mlp":
        shape = {"class_name": CorrectionActor, "hidden_dims": list(p.actor_dims)}
    else:
        shape = {"class_name": EncoderDecoderActor, "encoder_dims": list(p.encoder_dims),
                 "latent_dim": p.latent_dim, "decoder_dims": list(p.decoder_dims)}
    actor = {**shape, "activation": p.activation, "obs_normalization": p.obs_normalization,
             "output_gain": p.output_gain,
             "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": p.init_std,
                                  "std_type": "log", "std_range": list(p.std_range)}}
    critic = {"class_name": "MLPModel", "hidden_dims": list(p.critic_dims),
              "activation": p.activation, "obs_normalization": p.obs_normalization}
    return actor, critic
