"""Feet that stay where they land: a motion's sliding stance feet pinned by two-bone leg IK.

The kinematic in-betweener predicts, per frame, the probability that each foot joint touches
the floor, but its feet still slide while they do (about 1.7 × the mocap's skate), and a
physical body cannot follow a foot that slides under it. Over each contact the planted point
(the ankle while the heel is down, else the ball of the foot) is held at its median ground
position; the knee bends about its own axis to the new hip-ankle distance, the thigh swings to
the target and the foot keeps its orientation in the world. Corrections fade in and out over a
few frames, and frames that must stay exact (the keys) are left as they are. No bpy here.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .kinematics import forward_kinematics
from .rotations import (
    axis_angle_from_quat,
    quat_between,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    quat_rotate,
)
from .skeleton import JOINT_INDEX, PARENTS
from .support import true_runs

TAPER_FRAMES = 1
# A contact whose foot would have to move further than this to hold still is no stance the
# motion makes (a shuffle, a slide the model predicts as contact): it is left as it is.
MAX_HOLD_M = 0.15


def pin_offsets_xy(point_xy: np.ndarray, contact: np.ndarray, fixed: np.ndarray,
                   taper: int = TAPER_FRAMES, max_hold_m: float = MAX_HOLD_M
                   ) -> tuple[np.ndarray, np.ndarray]:
    """For one point [T, 2] and its contact mask [T]: the horizontal offset [T, 2] that holds it
    still over each contact and its weight [T] in [0, 1] (0 on ``fixed`` frames and outside
    contacts, fading in and out over ``taper`` frames). A contact holding a fixed frame is held
    where that frame has it, so the fixed frame needs no offset; one that would move the point
    more than ``max_hold_m`` is left alone."""
    offset = np.zeros_like(point_xy)
    weight = np.zeros(len(point_xy))
    fixed_at = np.flatnonzero(fixed)
    for a, stop in true_runs(contact):
        b = stop - 1  # the contact's last frame
        if b - a < 1:
            continue
        t = np.arange(a, b + 1)
        inside = fixed_at[(fixed_at >= a) & (fixed_at <= b)]
        anchor = point_xy[inside[0]] if len(inside) else np.median(point_xy[a:b + 1], axis=0)
        if np.linalg.norm(anchor - point_xy[a:b + 1], axis=1).max() > max_hold_m:
            continue
        w = np.minimum(1.0, np.minimum(t - a + 1, b - t + 1) / (taper + 1.0))
        for k in inside[1:]:  # held where the first has it: fade out around the others
            w = w * np.minimum(1.0, np.abs(t - k) / float(taper))
        offset[a:b + 1] = anchor - point_xy[a:b + 1]
        weight[a:b + 1] = w
    return offset, weight


def _knee_angle(o1: np.ndarray, o2: np.ndarray, axis: np.ndarray, dist: np.ndarray,
                current: np.ndarray) -> np.ndarray:
    """Knee angles [N] about ``axis`` [N, 3] (thigh frame) putting the ankle ``dist`` [N] from
    the hip, for thigh and shin offsets ``o1``, ``o2`` [3]; of the two, the one nearer
    ``current`` [N]; clamped where the distance cannot be reached."""
    along = (axis @ o2)[:, None] * axis
    perp = o2 - along
    a = along @ o1
    b = perp @ o1
    c = np.cross(axis, o2) @ o1
    e = 0.5 * (dist**2 - o1 @ o1 - o2 @ o2)
    r = np.maximum(np.hypot(b, c), 1e-12)
    phi = np.arctan2(c, b)
    spread = np.arccos(np.clip((e - a) / r, -1.0, 1.0))
    cands = np.stack([phi + spread, phi - spread], axis=1)
    wrapped = np.angle(np.exp(1j * (cands - current[:, None])))
    return current + wrapped[np.arange(len(current)), np.argmin(np.abs(wrapped), axis=1)]


def _reach(skeleton, rot_g: np.ndarray, pos: np.ndarray, local: np.ndarray, side: str,
           target: np.ndarray, frames: np.ndarray) -> None:
    """Two-bone IK of one leg on ``frames``: the ankle to ``target`` [N, 3], in place on
    ``local`` [T, J, 4]."""
    hip, knee, foot = (JOINT_INDEX[f"{n}_{side}"] for n in ("UpperLeg", "LowerLeg", "Foot"))
    o1, o2 = skeleton.offsets_m[knee], skeleton.offsets_m[foot]
    q_knee = local[frames, knee]
    rotvec = axis_angle_from_quat(q_knee)
    angle = np.linalg.norm(rotvec, axis=1)
    axis = np.where(angle[:, None] > 1e-6, rotvec / np.maximum(angle, 1e-12)[:, None],
                    np.array([0.0, 1.0, 0.0]))
    dist = np.linalg.norm(target - pos[frames, hip], axis=1)
    new_angle = _knee_angle(o1, o2, axis, dist, angle)
    knee_q = quat_from_axis_angle(axis * new_angle[:, None])
    thigh_g = rot_g[frames, hip]
    ankle = pos[frames, hip] + quat_rotate(thigh_g, o1 + quat_rotate(knee_q, o2))
    swing = quat_between(ankle - pos[frames, hip], target - pos[frames, hip])
    thigh_new = quat_mul(swing, thigh_g)
    parent_g = rot_g[frames, PARENTS[hip]]
    local[frames, hip] = quat_mul(quat_conj(parent_g), thigh_new)
    local[frames, knee] = knee_q
    local[frames, foot] = quat_mul(quat_conj(quat_mul(thigh_new, knee_q)), rot_g[frames, foot])


def slow_frames(root_pos_m: np.ndarray, times_s: np.ndarray, max_speed_m_s: float | None,
                window_s: float = 0.5) -> np.ndarray:
    """[T] bool: frames whose root moves no faster than ``max_speed_m_s`` horizontally,
    averaged over ``window_s`` (all frames when None)."""
    if max_speed_m_s is None or len(times_s) < 2:
        return np.ones(len(times_s), dtype=bool)
    speed = np.linalg.norm(np.gradient(root_pos_m[:, :2], times_s, axis=0), axis=1)
    n = max(1, int(round(window_s / np.median(np.diff(times_s)))))
    smooth = np.convolve(np.pad(speed, (n // 2, n - 1 - n // 2), mode="edge"),
                         np.ones(n) / n, mode="valid")
    return smooth <= max_speed_m_s


def lock_feet(clip, contact: np.ndarray, contact_joints: tuple[str, ...], fixed: np.ndarray,
              threshold: float = 0.5, max_speed_m_s: float | None = None):
    """``clip`` (a ``Motion``) with each foot held still while ``contact`` [T, C] (the
    probability of each of ``contact_joints``, e.g. Foot_L, Toes_L, Foot_R, Toes_R) exceeds
    ``threshold``; ``fixed`` [T] bool: frames left exactly as they are; ``max_speed_m_s``:
    only where the root is no faster than this (None: everywhere)."""
    local = np.array(clip.local_quat_wxyz, dtype=np.float64, copy=True)
    rot_g, pos = forward_kinematics(clip.skeleton, clip.root_pos_m, local)
    fixed = np.asarray(fixed, dtype=bool)
    slow = slow_frames(np.asarray(clip.root_pos_m), np.asarray(clip.times_s), max_speed_m_s)
    for side in ("L", "R"):
        ankle, toes = JOINT_INDEX[f"Foot_{side}"], JOINT_INDEX[f"Toes_{side}"]
        heel_down = slow & (contact[:, contact_joints.index(f"Foot_{side}")] > threshold)
        ball_down = slow & (contact[:, contact_joints.index(f"Toes_{side}")] > threshold)
        d_heel, w_heel = pin_offsets_xy(pos[:, ankle, :2], heel_down, fixed)
        d_ball, w_ball = pin_offsets_xy(pos[:, toes, :2], ball_down, fixed)
        delta = w_heel[:, None] * d_heel + ((1.0 - w_heel) * w_ball)[:, None] * d_ball
        delta[fixed] = 0.0
        frames = np.flatnonzero(np.linalg.norm(delta, axis=1) > 1e-5)
        if len(frames):
            lift = np.zeros((len(frames), 1))
            target = pos[frames, ankle] + np.concatenate([delta[frames], lift], axis=1)
            _reach(clip.skeleton, rot_g, pos, local, side, target, frames)
    return replace(clip, local_quat_wxyz=local)
