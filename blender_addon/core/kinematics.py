"""Canonical pose <-> humanoid ``qpos``, and forward kinematics.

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
from .rotations import quat_from_axis_angle, quat_mul, quat_normalize, quat_rotate
from .skeleton import JOINT_INDEX, JOINT_NAMES, NUM_JOINTS, PARENTS, Skeleton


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


def standing_pose(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """A neutral standing pose [1, 3], [1, J, 4]: T-pose arms, feet pitched flat on the floor."""
    local = np.zeros((1, NUM_JOINTS, 4))
    local[..., 0] = 1.0
    half = 0.5 * skeleton.foot_pitch_rad
    for name in ("Foot_L", "Foot_R"):
        local[0, JOINT_INDEX[name]] = (np.cos(half), 0.0, np.sin(half), 0.0)
    return skeleton.offsets_m[:1].copy(), local
