"""Metrics of one in-between against its ground truth (both on the humanoid at 30 fps).

Key-hit errors at the key times (the first key, the start state, excluded), in-between MPJPE
over all frames (global joint positions), the imitation reward per frame (the core's reward,
both motions through the same feature path, velocities by finite differences), contact
figures from replaying the motion's states in MuJoCo (penetration, float, foot skate), jerk.
Distances in metres unless the name says mm. No torch here.
"""

from __future__ import annotations

import copy

import numpy as np

from blender_addon.core.features import reference_qpos_qvel
from blender_addon.core.humanoid import FOOT_GEOMS
from blender_addon.core.kinematics import forward_kinematics
from blender_addon.core.metrics import jerk
from blender_addon.core.reward import imitation_reward
from blender_addon.core.rotations import heading_angle, wrap_angle

from .reference import batched_reference_features

CONTACT_TOL_M = 0.005  # a geom within 5 mm of the floor touches it
NEAR_M = 0.05  # contacts are searched this far above the floor (for the float figure)


def per_frame_reward(model, layout, sim_root, sim_rot, gt_root, gt_rot, fps=30.0) -> np.ndarray:
    """Imitation reward [T] of a motion against the ground truth, frame by frame."""
    sq, sv = reference_qpos_qvel(model, layout, sim_root, sim_rot, fps)
    gq, gv = reference_qpos_qvel(model, layout, gt_root, gt_rot, fps)
    sim_f = batched_reference_features(model, layout, sq, sv)
    gt_f = batched_reference_features(model, layout, gq, gv)
    return imitation_reward(sim_f, gt_f).total


def contact_figures(model, layout, root, rot) -> dict:
    """Replay states in MuJoCo: penetration, float and foot skate of a motion [T frames]."""
    import mujoco

    m = copy.copy(model)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    m.geom_margin[floor] = NEAR_M
    foot_bodies = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in FOOT_GEOMS}
    foot_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] in foot_bodies]
    qpos, _ = reference_qpos_qvel(m, layout, root, rot, 30.0)
    d = mujoco.MjData(m)
    pen, flo = np.zeros(len(qpos)), np.zeros(len(qpos))
    touching = np.zeros((len(qpos), len(foot_geoms)), dtype=bool)
    foot_xy = np.zeros((len(qpos), len(foot_geoms), 2))
    for t, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_fwdPosition(m, d)
        c = d.contact[:d.ncon]
        on_floor = (c.geom[:, 0] == floor) | (c.geom[:, 1] == floor)
        dist = c.dist[on_floor]
        low = float(dist.min()) if len(dist) else NEAR_M
        pen[t] = max(0.0, -low)
        flo[t] = low if low > CONTACT_TOL_M else 0.0
        geoms = c.geom[on_floor][dist < CONTACT_TOL_M].ravel()
        touching[t] = np.isin(foot_geoms, geoms)
        foot_xy[t] = d.geom_xpos[foot_geoms, :2]
    slide = np.linalg.norm(np.diff(foot_xy, axis=0), axis=-1)  # [T-1, G]
    both = touching[1:] & touching[:-1]
    skate = float(slide[both].mean() * 1000) if both.any() else 0.0
    return {"penetration_mean_mm": float(pen.mean() * 1000),
            "penetration_max_mm": float(pen.max() * 1000),
            "float_mean_mm": float(flo.mean() * 1000),
            "foot_skate_mm_per_frame": skate,
            "foot_contact_share": float(touching.any(axis=1).mean())}


def clip_metrics(skeleton, model, layout, key_frames: np.ndarray, sim_root, sim_rot, gt_root,
                 gt_rot, slerp_root, slerp_rot, fps: float = 30.0) -> tuple[dict, np.ndarray]:
    """Figures of one clip and the per-frame reward [T]. All motions have T frames at ``fps``;
    ``key_frames`` [K] index the keys."""
    sim_g, sim_p = forward_kinematics(skeleton, sim_root, sim_rot)
    gt_g, gt_p = forward_kinematics(skeleton, gt_root, gt_rot)
    _, sl_p = forward_kinematics(skeleton, slerp_root, slerp_rot)
    err = np.linalg.norm(sim_p - gt_p, axis=-1)  # [T, J]
    keys = key_frames[1:]
    yaw = np.degrees(np.abs(wrap_angle(heading_angle(sim_g[keys, 0])
                                       - heading_angle(gt_g[keys, 0]))))
    reward = per_frame_reward(model, layout, sim_root, sim_rot, gt_root, gt_rot, fps)
    sim_c = contact_figures(model, layout, sim_root, sim_rot)
    gt_c = contact_figures(model, layout, gt_root, gt_rot)
    out = {
        "frames": int(len(sim_root)),
        "key_mpjpe_m": float(err[keys].mean()),
        "key_root_error_m": float(np.linalg.norm(sim_p[keys, 0] - gt_p[keys, 0], axis=-1).mean()),
        "key_heading_error_deg": float(yaw.mean()),
        "inbetween_mpjpe_m": float(err.mean()),
        "slerp_inbetween_mpjpe_m": float(np.linalg.norm(sl_p - gt_p, axis=-1).mean()),
        "mean_reward": float(reward.mean()),
        **sim_c,
        "mocap_foot_skate_mm_per_frame": gt_c["foot_skate_mm_per_frame"],
        "mocap_penetration_mean_mm": gt_c["penetration_mean_mm"],
        "jerk_m_per_s3": jerk(sim_p, fps),
        "mocap_jerk_m_per_s3": jerk(gt_p, fps),
    }
    return out, reward


def phase_of_frames(key_frames: np.ndarray, num_frames: int) -> np.ndarray:
    """Normalised time between keys in [0, 1) for every frame (the Figure 3 axis)."""
    f = np.arange(num_frames)
    nxt = np.clip(np.searchsorted(key_frames, f, side="right"), 1, len(key_frames) - 1)
    cur = nxt - 1
    span = np.maximum(key_frames[nxt] - key_frames[cur], 1)
    return np.clip((f - key_frames[cur]) / span, 0.0, 1.0)


def binned_curve(phase: np.ndarray, values: np.ndarray, bins: int = 30) -> list[float | None]:
    """Mean of ``values`` per bin of ``phase`` ([0, 1], the last bin closed)."""
    idx = np.minimum((phase * bins).astype(int), bins - 1)
    out: list[float | None] = []
    for b in range(bins):
        sel = idx == b
        out.append(float(values[sel].mean()) if sel.any() else None)
    return out


def aggregate(per_clip: list[dict]) -> dict:
    """Means over clips of every numeric figure, plus the fall rate and the mean fall time of
    the clips that fell."""
    out: dict = {"clips": len(per_clip)}
    if not per_clip:
        return out
    out["fall_rate"] = float(np.mean([c["fell"] for c in per_clip]))
    for key in per_clip[0]:
        values = [c.get(key) for c in per_clip]
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
            out[key] = float(np.mean(values))
    if "fall_time_s" in per_clip[0]:  # over the clips that fell (None on the others)
        times = [c["fall_time_s"] for c in per_clip if c["fall_time_s"] is not None]
        out["fall_time_s"] = float(np.mean(times)) if times else None
    return out
