"""The kinematic in-betweener in torch, with the differentiable pose maths its loss needs.

An MLP maps the (normalised) key features of a gap to the coefficients of a few sine modes per
output channel (the root offset in the facing frame, an axis-angle residual per joint) and of a
few cosine modes for the foot-contact logits; the graph evaluates them at the requested ``tau``.
Because sin(k·pi·tau) vanishes at tau = 0 and 1, the output is the keys' interpolation at both
keys, and the last layer starts at zero, so an untrained model is exactly slerp.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from blender_addon.core.kinematic_model import CONTACT_JOINTS, FEATURE_DIM
from blender_addon.core.skeleton import NUM_JOINTS, PARENTS

from .config import ModelConfig

CHANNELS = 3 + 3 * NUM_JOINTS  # root offset + one axis-angle residual per joint


class KinematicNet(nn.Module):
    def __init__(self, cfg: ModelConfig, feat_mean: torch.Tensor, feat_std: torch.Tensor):
        super().__init__()
        self.cfg = cfg
        self.register_buffer("feat_mean", feat_mean.float().reshape(1, FEATURE_DIM))
        self.register_buffer("feat_std", feat_std.float().reshape(1, FEATURE_DIM))
        self.register_buffer("k_sin", torch.arange(1, cfg.modes + 1).float() * math.pi)
        self.register_buffer("k_cos", torch.arange(cfg.contact_modes).float() * math.pi)
        layers, width = [], FEATURE_DIM
        for _ in range(cfg.layers):
            layers += [nn.Linear(width, cfg.hidden), nn.SiLU()]
            if cfg.dropout > 0:  # only then: the shipped layout's parameter names stay
                layers.append(nn.Dropout(cfg.dropout))
            width = cfg.hidden
        self.body = nn.Sequential(*layers)
        self.head = nn.Linear(width, cfg.modes * CHANNELS + cfg.contact_modes * len(CONTACT_JOINTS))
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, keys: torch.Tensor, tau: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``keys`` [B, F], ``tau`` [B, N] -> rot residual [B, N, J, 3] (axis-angle, rad), root
        residual [B, N, 3] (m, facing frame), contact logits [B, N, C]."""
        b, n = tau.shape
        x = (keys - self.feat_mean) / self.feat_std
        if self.cfg.input_clip > 0:
            x = x.clamp(-self.cfg.input_clip, self.cfg.input_clip)
        coef = self.head(self.body(x))
        split = self.cfg.modes * CHANNELS
        c_res = coef[:, :split].reshape(b, self.cfg.modes, CHANNELS)
        c_con = coef[:, split:].reshape(b, self.cfg.contact_modes, len(CONTACT_JOINTS))
        res = torch.bmm(torch.sin(tau.unsqueeze(-1) * self.k_sin), c_res)  # [B, N, CHANNELS]
        logits = torch.bmm(torch.cos(tau.unsqueeze(-1) * self.k_cos), c_con)
        return res[..., 3:].reshape(b, n, NUM_JOINTS, 3), res[..., :3], logits


class ExportWrapper(nn.Module):
    """The exported graph: contact probabilities instead of logits."""

    def __init__(self, net: KinematicNet):
        super().__init__()
        self.net = net

    def forward(self, keys: torch.Tensor, tau: torch.Tensor):
        rot, root, logits = self.net(keys, tau)
        return rot, root, torch.sigmoid(logits)


# -- differentiable pose maths (quaternions w, x, y, z) -----------------------------------------
def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz,
                        aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx,
                        aw * bz + ax * by - ay * bx + az * bw], dim=-1)


def quat_exp(rotvec: torch.Tensor) -> torch.Tensor:
    """Axis-angle [..., 3] to unit quaternions, smooth through zero."""
    angle = torch.sqrt((rotvec * rotvec).sum(-1, keepdim=True) + 1e-12)
    return torch.cat([torch.cos(0.5 * angle), rotvec * (torch.sin(0.5 * angle) / angle)], dim=-1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    u, w = q[..., 1:], q[..., :1]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def forward_kinematics(offsets_m: torch.Tensor, root: torch.Tensor, rot: torch.Tensor
                       ) -> torch.Tensor:
    """Global joint positions [..., J, 3] from the root [..., 3] and local rotations
    [..., J, 4]; ``offsets_m`` [J, 3] (as the core's ``forward_kinematics``)."""
    grot, gpos = [], []
    for k in range(NUM_JOINTS):
        p = int(PARENTS[k])
        if p < 0:
            grot.append(rot[..., k, :])
            gpos.append(root)
        else:
            grot.append(quat_mul(grot[p], rot[..., k, :]))
            gpos.append(gpos[p] + quat_rotate(grot[p], offsets_m[k].expand_as(root)))
    return torch.stack(gpos, dim=-2)


def compose(base_root: torch.Tensor, base_rot: torch.Tensor, root_res: torch.Tensor,
            rot_res: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The model's pose in the facing frame (the core's ``compose`` with yaw 0)."""
    return base_root + root_res, quat_mul(base_rot, quat_exp(rot_res))
