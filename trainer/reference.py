"""The dense reference the reward compares with: every training frame's MuJoCo state and
features, computed once, clips end to end (global frame index).

Features go through the core's ``features_from_datas`` (the function the simulated characters
use), batched over many MjData at once, so a reference frame scored against itself is 1.0.
No torch here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blender_addon.core.features import Features, features_from_datas, reference_qpos_qvel
from blender_addon.core.skeleton import JOINT_NAMES

from .data import CONTROL_FPS, ClipSet

CHUNK = 256


def batched_reference_features(model, layout, qpos: np.ndarray, qvel: np.ndarray) -> Features:
    """Features of states ``qpos`` [T, nq], ``qvel`` [T, nv] (kinematics only, no dynamics)."""
    import mujoco

    body_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
                         for n in JOINT_NAMES])
    datas = [mujoco.MjData(model) for _ in range(min(CHUNK, len(qpos)))]
    parts = []
    for start in range(0, len(qpos), CHUNK):
        chunk = datas[:min(CHUNK, len(qpos) - start)]
        for d, q, v in zip(chunk, qpos[start:start + CHUNK], qvel[start:start + CHUNK]):
            d.qpos[:] = q
            d.qvel[:] = v
            mujoco.mj_kinematics(model, d)
            mujoco.mj_comPos(model, d)
            mujoco.mj_comVel(model, d)
        parts.append(features_from_datas(model, chunk, layout, body_ids))
    return Features(*(np.concatenate([getattr(p, k) for p in parts])
                      for k in Features.__dataclass_fields__))


@dataclass(frozen=True)
class ReferenceBank:
    """All frames of all clips. ``start[c]``: global index of clip c's first frame."""

    names: tuple[str, ...]
    start: np.ndarray  # [C]
    length: np.ndarray  # [C]
    root_pos_m: np.ndarray  # [F, 3]
    local_quat_wxyz: np.ndarray  # [F, J, 4]
    qpos: np.ndarray  # [F, nq]
    qvel: np.ndarray  # [F, nv]
    features: Features  # [F]

    @staticmethod
    def build(clips: ClipSet, model, layout) -> ReferenceBank:
        qpos, qvel = [], []
        for root, rot in zip(clips.root_pos_m, clips.local_quat_wxyz):
            q, v = reference_qpos_qvel(model, layout, root, rot, CONTROL_FPS)
            qpos.append(q)
            qvel.append(v)
        length = np.array([len(r) for r in clips.root_pos_m])
        start = np.concatenate([[0], np.cumsum(length)[:-1]])
        qpos_all, qvel_all = np.concatenate(qpos), np.concatenate(qvel)
        return ReferenceBank(clips.names, start, length, np.concatenate(clips.root_pos_m),
                             np.concatenate(clips.local_quat_wxyz), qpos_all, qvel_all,
                             batched_reference_features(model, layout, qpos_all, qvel_all))

    @property
    def num_frames(self) -> int:
        return len(self.qpos)
