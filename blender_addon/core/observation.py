"""The policy's observation: one batched builder for training, evaluation and the add-on.

``s = (s_key, s_sim)`` as in the paper: the current and next keyframe poses, the next key's
facing frame relative to the current key's, the time to arrival with its sinusoidal embedding,
and the simulated body state in the character's facing frame with its facing offset from the
current and next key. The layout (names and sizes) goes into the policy contract.
No bpy, mujoco or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .features import Features
from .rotations import (
    heading_angle,
    quat_conj,
    quat_mul,
    quat_normalize,
    wrap_angle,
    yaw_mul,
    yaw_rotate,
)  # fmt: skip
from .skeleton import NUM_JOINTS

TTA_EMBED_DIM = 16
TTA_EMBED_BASE = 10000.0  # Harvey et al. 2020: positional embedding of the frames to arrival
KEY_POSE_DIM = NUM_JOINTS * 6 + 1
OBS_LAYOUT: tuple[tuple[str, int], ...] = (
    ("key_current_pose", KEY_POSE_DIM),
    ("key_next_pose", KEY_POSE_DIM),
    ("key_next_offset", 4),
    ("time_to_arrival_s", 1),
    ("time_to_arrival_embedding", TTA_EMBED_DIM),
    ("sim_body_state", NUM_JOINTS * 15),
    ("sim_offset_from_key_current", 4),
    ("sim_offset_from_key_next", 4),
)
OBS_DIM = sum(n for _, n in OBS_LAYOUT)
OBS_VERSION = 1


def _rot6d(q_wxyz: np.ndarray) -> np.ndarray:
    """First two columns of the rotation matrix, flattened: [..., 6] (``matrix_from_quat``'s
    entries, written out so the third column is not computed)."""
    w, x, y, z = np.moveaxis(quat_normalize(q_wxyz), -1, 0)
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w),
                     2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w)], axis=-1)


def key_pose_features(root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray) -> np.ndarray:
    """A key's pose without its place and heading: [N, KEY_POSE_DIM]. The hips rotation is
    taken relative to the key's own facing frame; the root height is kept."""
    yaw = heading_angle(local_quat_wxyz[:, 0])
    local = local_quat_wxyz.copy()
    local[:, 0] = yaw_mul(-yaw, local_quat_wxyz[:, 0])
    return np.concatenate([_rot6d(local).reshape(len(local), -1), root_pos_m[:, 2:3]], axis=-1)


def frame_offset(from_pos_m: np.ndarray, from_yaw: np.ndarray, to_pos_m: np.ndarray,
                 to_yaw: np.ndarray) -> np.ndarray:
    """Facing frame ``to`` relative to facing frame ``from``: (dx, dy, cos dyaw, sin dyaw)."""
    d = (to_pos_m - from_pos_m) * np.array([1.0, 1.0, 0.0])
    local = yaw_rotate(-from_yaw, d)
    dyaw = wrap_angle(to_yaw - from_yaw)
    return np.stack([local[:, 0], local[:, 1], np.cos(dyaw), np.sin(dyaw)], axis=-1)


def tta_embedding(tta_s: np.ndarray, fps: float = 30.0) -> np.ndarray:
    frames = np.asarray(tta_s)[:, None] * fps
    i = np.arange(TTA_EMBED_DIM // 2)
    freq = 1.0 / TTA_EMBED_BASE ** (2 * i / TTA_EMBED_DIM)
    return np.concatenate([np.sin(frames * freq), np.cos(frames * freq)], axis=-1)


def sim_body_state(sim: Features) -> np.ndarray:
    """Bodies in the character's facing frame: position from the root's ground point,
    orientation (6D), linear and angular velocity: [N, J*15]."""
    yaw = sim.facing_yaw
    inv = -yaw[:, None]
    ground = sim.body_pos_m[:, :1] * np.array([1.0, 1.0, 0.0])
    pos = yaw_rotate(inv, sim.body_pos_m - ground)
    ori = _rot6d(yaw_mul(inv, sim.body_quat_wxyz))
    lin = yaw_rotate(inv, sim.body_lin_vel)
    ang = yaw_rotate(inv, sim.body_ang_vel)
    return np.concatenate([pos, ori, lin, ang], axis=-1).reshape(len(yaw), -1)


@dataclass(frozen=True)
class KeyTable:
    """The observation's parts of key frames that depend on the keys alone, computed once:
    roots [F, 3], ``key_pose_features`` [F, KEY_POSE_DIM], facing yaw [F] (rad). Training
    makes one for every frame of its reference; ``build_observation`` one for its keys."""

    root_pos_m: np.ndarray
    pose: np.ndarray
    yaw: np.ndarray

    @staticmethod
    def of(root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray,
           dtype: type = np.float64) -> KeyTable:
        return KeyTable(root_pos_m, key_pose_features(root_pos_m, local_quat_wxyz).astype(dtype),
                        heading_angle(local_quat_wxyz[:, 0]))


def build_observation(sim: Features, key_cur_root_m: np.ndarray, key_cur_quat: np.ndarray,
                      key_next_root_m: np.ndarray, key_next_quat: np.ndarray,
                      tta_s: np.ndarray) -> np.ndarray:
    """Shape [N, OBS_DIM] float32. Keys: roots [N, 3] and local rotations [N, J, 4]."""
    n = len(key_cur_root_m)
    table = KeyTable.of(np.concatenate([key_cur_root_m, key_next_root_m]),
                        np.concatenate([key_cur_quat, key_next_quat]))
    return observation_from_table(sim, table, np.arange(n), np.arange(n, 2 * n), tta_s)


def observation_from_table(sim: Features, keys: KeyTable, cur: np.ndarray, nxt: np.ndarray,
                           tta_s: np.ndarray) -> np.ndarray:
    """Shape [N, OBS_DIM] float32 with the current and next keys rows ``cur``, ``nxt`` [N] of
    ``keys``."""
    cur_root, nxt_root = keys.root_pos_m[cur], keys.root_pos_m[nxt]
    cur_yaw, nxt_yaw = keys.yaw[cur], keys.yaw[nxt]
    sim_yaw = sim.facing_yaw
    sim_root = sim.body_pos_m[:, 0]
    parts = [
        keys.pose[cur],
        keys.pose[nxt],
        frame_offset(cur_root, cur_yaw, nxt_root, nxt_yaw),
        np.asarray(tta_s)[:, None],
        tta_embedding(tta_s),
        sim_body_state(sim),
        frame_offset(cur_root, cur_yaw, sim_root, sim_yaw),
        frame_offset(nxt_root, nxt_yaw, sim_root, sim_yaw),
    ]
    obs = np.concatenate(parts, axis=-1).astype(np.float32)
    assert obs.shape[1] == OBS_DIM  # internal invariant of OBS_LAYOUT, not user input
    return obs


def observe(sim: Features, keys, t_s: np.ndarray) -> np.ndarray:
    """[N, OBS_DIM] for characters ``sim`` at times ``t_s`` [N] of ``keys`` (a ``Motion``: the
    keys, or the dense reference a tracking policy observes)."""
    # the nudge keeps a step that falls on a key in that key's window despite rounding
    # (t_next - 1/30 can land 1 ulp before it)
    cur, nxt, tta = keys.window(np.asarray(t_s, dtype=np.float64) + 1e-9)
    return build_observation(sim, keys.root_pos_m[cur], keys.local_quat_wxyz[cur],
                             keys.root_pos_m[nxt], keys.local_quat_wxyz[nxt], tta)


def relative_to(q_parent: np.ndarray, q: np.ndarray) -> np.ndarray:
    return quat_mul(quat_conj(q_parent), q)
