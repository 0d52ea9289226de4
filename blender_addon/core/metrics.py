"""Evaluation metrics shared by the trainer's ``evaluate``, the CLI and the add-on's report.

All take canonical motions (dense clips at one frame rate, on one skeleton) and return plain
floats or arrays; positions in metres unless a name says mm. MuJoCo is used only to find the
lowest point of the feet (penetration and float). No bpy or torch here.
"""

from __future__ import annotations

import numpy as np

from .humanoid import FOOT_GEOMS, HumanoidModel
from .kinematics import QposLayout, forward_kinematics, pose_to_qpos
from .motion import Motion
from .rotations import heading_angle, wrap_angle
from .skeleton import JOINT_INDEX

CONTACT_HEIGHT_M = 0.01  # a foot joint this close to its standing height is in contact
SKATE_RATIO_HEIGHT_M = 0.05  # the field's foot-skate ratio: a foot this low ...
SKATE_RATIO_SLIDE_M = 0.025  # ... sliding this far in one 30 fps frame
FLOAT_TOLERANCE_M = 0.005


def joint_positions(clip: Motion) -> np.ndarray:
    return forward_kinematics(clip.skeleton, clip.root_pos_m, clip.local_quat_wxyz)[1]


def mpjpe_m(pos_a: np.ndarray, pos_b: np.ndarray) -> np.ndarray:
    """Mean per-joint position error per frame: Shape [T] from two [T, J, 3]."""
    return np.linalg.norm(pos_a - pos_b, axis=-1).mean(axis=-1)


def key_errors(clip: Motion, keys: Motion) -> dict:
    """Global-position MPJPE, root position and heading error at the key times."""
    frames = np.clip(np.round((keys.times_s - keys.times_s[0]) * clip.fps).astype(int), 0,
                     clip.num_frames - 1)
    rot, pos = forward_kinematics(clip.skeleton, clip.root_pos_m[frames],
                                  clip.local_quat_wxyz[frames])
    key_rot, key_pos = forward_kinematics(keys.skeleton, keys.root_pos_m, keys.local_quat_wxyz)
    heading = np.abs(wrap_angle(heading_angle(rot[:, 0]) - heading_angle(key_rot[:, 0])))
    return {"key_mpjpe_m": mpjpe_m(pos, key_pos),
            "key_root_error_m": np.linalg.norm(pos[:, 0] - key_pos[:, 0], axis=-1),
            "key_heading_error_deg": np.degrees(heading)}


def foot_skate(pos: np.ndarray, fps: float, standing_height_m: np.ndarray) -> dict:
    """Horizontal slide of feet in contact. ``pos`` [T, J, 3]; ``standing_height_m`` [4]: the
    height of Foot_L, Toes_L, Foot_R, Toes_R when standing flat."""
    idx = [JOINT_INDEX[n] for n in ("Foot_L", "Toes_L", "Foot_R", "Toes_R")]
    feet = pos[:, idx]
    height = feet[1:, :, 2] - standing_height_m
    contact = height < CONTACT_HEIGHT_M
    slide = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1)
    in_contact = slide[contact]
    low_and_sliding = (height < SKATE_RATIO_HEIGHT_M) & (slide > SKATE_RATIO_SLIDE_M * 30 / fps)
    return {"skate_mm_per_frame": float(in_contact.mean() * 1000) if in_contact.size else 0.0,
            "skate_ratio": float(np.mean(np.any(low_and_sliding, axis=1))) if len(slide) else 0.0,
            "contact_share": float(contact.mean()) if contact.size else 0.0}


def jerk_per_joint(pos: np.ndarray, fps: float) -> np.ndarray:
    """Shape [J]: mean magnitude over time of each joint's third time derivative (m/s³)."""
    if len(pos) < 4:
        return np.zeros(pos.shape[1])
    d3 = np.diff(pos, n=3, axis=0) * fps**3
    return np.linalg.norm(d3, axis=-1).mean(axis=0)


def jerk(pos: np.ndarray, fps: float) -> float:
    """Mean magnitude of the third time derivative of joint positions (m/s³)."""
    return float(jerk_per_joint(pos, fps).mean())


def sole_heights_m(humanoid: HumanoidModel, clip: Motion) -> np.ndarray:
    """Shape [T]: height of the lowest corner of the foot and toe boxes (MuJoCo kinematics)."""
    import mujoco

    model = humanoid.compile()
    layout = QposLayout.of(humanoid, model)
    clip = clip.on_skeleton(humanoid.skeleton)
    qpos = pose_to_qpos(layout, clip.root_pos_m, clip.local_quat_wxyz)
    data = mujoco.MjData(model)
    geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in FOOT_GEOMS]
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).T.reshape(-1, 3)
    out = np.empty(len(qpos))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        low = np.inf
        for g in geoms:
            world = data.geom_xpos[g] + (corners * model.geom_size[g]) @ data.geom_xmat[g].reshape(
                3, 3).T
            low = min(low, float(world[:, 2].min()))
        out[t] = low
    return out


def contact_metrics(sole_m: np.ndarray) -> dict:
    """Penetration (depth below the floor) and float (height when nothing touches), mm."""
    below = np.maximum(-sole_m, 0.0)
    floating = sole_m[sole_m > FLOAT_TOLERANCE_M]
    return {"penetration_mm_mean": float(below.mean() * 1000),
            "penetration_mm_max": float(below.max() * 1000) if below.size else 0.0,
            "float_mm_mean": float(floating.mean() * 1000) if floating.size else 0.0,
            "float_share": float(floating.size / max(sole_m.size, 1))}


def standing_foot_heights(humanoid: HumanoidModel) -> np.ndarray:
    """Heights of Foot_L, Toes_L, Foot_R, Toes_R joints when standing flat."""
    from .kinematics import standing_pose

    root, rot = standing_pose(humanoid.skeleton)
    pos = forward_kinematics(humanoid.skeleton, root, rot)[1][0]
    return pos[[JOINT_INDEX[n] for n in ("Foot_L", "Toes_L", "Foot_R", "Toes_R")], 2]


def motion_metrics(clip: Motion, humanoid: HumanoidModel, keys: Motion | None = None,
                   truth: Motion | None = None) -> dict:
    """Every per-clip figure: key errors (with keys), in-between MPJPE (with ground truth),
    penetration, float, foot skate, jerk."""
    on_body = clip.on_skeleton(humanoid.skeleton)
    pos = joint_positions(on_body)
    out: dict = {"frames": clip.num_frames}
    if keys is not None:
        errs = key_errors(clip, keys)
        out.update({k: float(np.mean(v[1:])) for k, v in errs.items()})
    if truth is not None:
        n = min(truth.num_frames, clip.num_frames)
        gt = joint_positions(truth)[:n]
        out["inbetween_mpjpe_m"] = float(mpjpe_m(joint_positions(clip)[:n], gt).mean())
    out.update(foot_skate(pos, clip.fps, standing_foot_heights(humanoid)))
    out.update(contact_metrics(sole_heights_m(humanoid, clip)))
    out["jerk_m_per_s3"] = jerk(pos, clip.fps)
    return out
