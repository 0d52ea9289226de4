"""Canonical pose <-> humanoid ``qpos``, forward kinematics, and reference features of a clip.

A canonical pose is the root (Hips) position ``root_pos_m [T, 3]`` in the canonical world and
one local rotation per joint ``local_quat_wxyz [T, J, 4]``. Because the humanoid's body frames
are world-aligned in the T-pose, a ball joint's qpos quaternion equals the canonical local
rotation; a hinge takes the twist about its axis; welded wrists keep the identity.
No bpy or torch here; MuJoCo only where a function says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .humanoid import HINGE_AXES, HumanoidModel
from .rotations import (
    axis_angle_from_quat, heading_angle, quat_conj, quat_from_axis_angle, quat_from_yaw, quat_mul,
    quat_normalize, quat_rotate,
)  # fmt: skip
from .skeleton import END_EFFECTORS, JOINT_INDEX, JOINT_NAMES, NUM_JOINTS, PARENTS, Skeleton


@dataclass(frozen=True)
class QposLayout:
    """Where each canonical joint lives in qpos / qvel."""

    qpos_adr: dict[str, int]
    qvel_adr: dict[str, int]
    kind: dict[str, str]
    nq: int
    nv: int

    @staticmethod
    def of(humanoid: HumanoidModel, model=None) -> QposLayout:
        model = model if model is not None else humanoid.compile()
        import mujoco

        qa, va = {}, {}
        for name in JOINT_NAMES:
            if humanoid.joint_kind[name] == "weld":
                continue
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            qa[name] = int(model.jnt_qposadr[jid])
            va[name] = int(model.jnt_dofadr[jid])
        return QposLayout(qa, va, dict(humanoid.joint_kind), int(model.nq), int(model.nv))


def hinge_angle(q_wxyz: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Twist angle (radians) of rotations q about a unit axis (swing-twist decomposition)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    return 2.0 * np.arctan2(q_wxyz[..., 1:] @ axis, q_wxyz[..., 0])


def pose_to_qpos(layout: QposLayout, root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray
                 ) -> np.ndarray:
    """Shape [T, nq] from a canonical pose ([T, 3] and [T, J, 4])."""
    t = local_quat_wxyz.shape[0]
    qpos = np.zeros((t, layout.nq))
    q = quat_normalize(local_quat_wxyz)
    for name, adr in layout.qpos_adr.items():
        k = JOINT_INDEX[name]
        kind = layout.kind[name]
        if kind == "free":
            qpos[:, adr:adr + 3] = root_pos_m
            qpos[:, adr + 3:adr + 7] = q[:, k]
        elif kind == "ball":
            qpos[:, adr:adr + 4] = q[:, k]
        else:
            qpos[:, adr] = np.arctan2(np.sin(hinge_angle(q[:, k], HINGE_AXES[name])),
                                      np.cos(hinge_angle(q[:, k], HINGE_AXES[name])))
    return qpos


def qpos_to_pose(layout: QposLayout, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Canonical root position [T, 3] and local rotations [T, J, 4] from qpos [T, nq]."""
    qpos = np.atleast_2d(qpos)
    t = qpos.shape[0]
    local = np.zeros((t, NUM_JOINTS, 4))
    local[..., 0] = 1.0
    root = np.zeros((t, 3))
    for name, adr in layout.qpos_adr.items():
        k = JOINT_INDEX[name]
        kind = layout.kind[name]
        if kind == "free":
            root = qpos[:, adr:adr + 3].copy()
            local[:, k] = qpos[:, adr + 3:adr + 7]
        elif kind == "ball":
            local[:, k] = qpos[:, adr:adr + 4]
        else:
            axis = np.asarray(HINGE_AXES[name]) / np.linalg.norm(HINGE_AXES[name])
            local[:, k] = quat_from_axis_angle(qpos[:, adr:adr + 1] * axis)
    return root, quat_normalize(local)


def forward_kinematics(skeleton: Skeleton, root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations [T, J, 4] and joint positions [T, J, 3] (NumPy, no MuJoCo)."""
    t = local_quat_wxyz.shape[0]
    rot = np.empty((t, NUM_JOINTS, 4))
    pos = np.empty((t, NUM_JOINTS, 3))
    for k in range(NUM_JOINTS):
        p = PARENTS[k]
        if p < 0:
            rot[:, k] = local_quat_wxyz[:, k]
            pos[:, k] = root_pos_m
        else:
            rot[:, k] = quat_mul(rot[:, p], local_quat_wxyz[:, k])
            pos[:, k] = pos[:, p] + quat_rotate(rot[:, p], skeleton.offsets_m[k])
    return rot, pos


def facing_yaw(hips_quat_wxyz: np.ndarray) -> np.ndarray:
    """Heading (radians about +Z) of the hips' forward (+X in the T-pose) on the ground."""
    return heading_angle(hips_quat_wxyz)


def local_angular_velocity(local_quat_wxyz: np.ndarray, dt_s: float) -> np.ndarray:
    """Shape [T, J, 3]: joint angular velocities (rad/s, in the parent frame) by finite
    differences; the last frame repeats the one before it."""
    dq = quat_mul(local_quat_wxyz[1:], quat_conj(local_quat_wxyz[:-1]))
    w = axis_angle_from_quat(dq) / dt_s
    return np.concatenate([w, w[-1:]], axis=0) if len(w) else np.zeros_like(local_quat_wxyz[..., 1:])


@dataclass(frozen=True)
class ReferenceFeatures:
    """Per-frame features of a canonical motion that rewards and metrics compare.

    All Shape [T, ...]; positions in metres in the canonical world, velocities per second.
    """

    root_pos_m: np.ndarray  # [T, 3]
    root_quat_wxyz: np.ndarray  # [T, 4] hips global rotation
    root_lin_vel: np.ndarray  # [T, 3]
    root_ang_vel: np.ndarray  # [T, 3] (world)
    local_quat_wxyz: np.ndarray  # [T, J, 4]
    local_ang_vel: np.ndarray  # [T, J, 3]
    joint_pos_m: np.ndarray  # [T, J, 3]
    end_effector_facing_m: np.ndarray  # [T, 4, 3] wrists and ankles in the facing frame
    com_m: np.ndarray  # [T, 3]
    com_vel: np.ndarray  # [T, 3]
    facing_yaw: np.ndarray  # [T]


SEGMENT_MASS_FRACTION = None  # filled lazily from humanoid to avoid a cycle


def _com(joint_pos_m: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Approximate centre of mass: segment midpoints weighted by de Leva mass fractions."""
    from .humanoid import MASS_FRACTION, MAIN_CHILD  # noqa: F401 - local to keep imports light

    from .skeleton import MAIN_CHILD as CHILD

    total = np.zeros(joint_pos_m.shape[:-2] + (3,))
    wsum = 0.0
    for name, frac in MASS_FRACTION.items():
        k = JOINT_INDEX[name]
        child = CHILD[name]
        mid = joint_pos_m[..., k, :] if child is None else 0.5 * (
            joint_pos_m[..., k, :] + joint_pos_m[..., JOINT_INDEX[child], :])
        total = total + frac * mid
        wsum += frac
    return total / wsum


def _diff(x: np.ndarray, dt_s: float) -> np.ndarray:
    if len(x) < 2:
        return np.zeros_like(x)
    v = np.diff(x, axis=0) / dt_s
    return np.concatenate([v, v[-1:]], axis=0)


def reference_features(skeleton: Skeleton, root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray,
                       fps: float) -> ReferenceFeatures:
    """Features of a dense canonical motion (kinematic, NumPy only)."""
    dt = 1.0 / fps
    rot, pos = forward_kinematics(skeleton, root_pos_m, local_quat_wxyz)
    yaw = facing_yaw(rot[:, 0])
    inv_face = quat_from_yaw(-yaw)[:, None]
    ee = [JOINT_INDEX[n] for n in END_EFFECTORS]
    ee_face = quat_rotate(inv_face, pos[:, ee] - root_pos_m[:, None] * np.array([1, 1, 0]))
    root_w = axis_angle_from_quat(quat_mul(rot[1:, 0], quat_conj(rot[:-1, 0]))) / dt
    root_w = np.concatenate([root_w, root_w[-1:]]) if len(root_w) else np.zeros((len(rot), 3))
    com = _com(pos, skeleton)
    return ReferenceFeatures(
        root_pos_m=root_pos_m, root_quat_wxyz=rot[:, 0], root_lin_vel=_diff(root_pos_m, dt),
        root_ang_vel=root_w, local_quat_wxyz=local_quat_wxyz,
        local_ang_vel=local_angular_velocity(local_quat_wxyz, dt), joint_pos_m=pos,
        end_effector_facing_m=ee_face, com_m=com, com_vel=_diff(com, dt), facing_yaw=yaw,
    )
