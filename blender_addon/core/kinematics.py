"""Canonical pose <-> humanoid ``qpos``, and forward kinematics.

A canonical pose is the root (Hips) position ``root_pos_m [T, 3]`` in the canonical world and
one local rotation per joint ``local_quat_wxyz [T, J, 4]``. Because the humanoid's body frames
are world-aligned in the T-pose, a ball joint's qpos quaternion equals the canonical local
rotation; a hinge takes the twist about its axis; welded wrists keep the identity.
No bpy or torch here; MuJoCo only where a function says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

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

    @cached_property
    def gather(self) -> JointGather:
        return JointGather.of(self)


@dataclass(frozen=True)
class JointGather:
    """Index arrays that read every joint of one kind from qpos / qvel in one call: the
    training loop converts every character's state every step, and per-joint slices were most
    of that time."""

    free_joint: int  # the root's index in the pose
    free_qpos: int
    free_qvel: int
    ball_joints: np.ndarray  # [B] pose indices
    ball_qpos: np.ndarray  # [B, 4] qpos columns
    ball_qvel: np.ndarray  # [B, 3] qvel columns
    hinge_joints: np.ndarray  # [H]
    hinge_qpos: np.ndarray  # [H]
    hinge_qvel: np.ndarray  # [H]
    hinge_axes: np.ndarray  # [H, 3] unit

    @staticmethod
    def of(layout: QposLayout) -> JointGather:
        names = {kind: [n for n in layout.qpos_adr if layout.kind[n] == kind]
                 for kind in ("free", "ball", "hinge")}
        (root,) = names["free"]
        balls, hinges = names["ball"], names["hinge"]
        axes = [np.asarray(HINGE_AXES[n]) / np.linalg.norm(HINGE_AXES[n]) for n in hinges]
        return JointGather(
            JOINT_INDEX[root], layout.qpos_adr[root], layout.qvel_adr[root],
            np.array([JOINT_INDEX[n] for n in balls], dtype=np.int64),
            np.array([layout.qpos_adr[n] + np.arange(4) for n in balls]).reshape(-1, 4),
            np.array([layout.qvel_adr[n] + np.arange(3) for n in balls]).reshape(-1, 3),
            np.array([JOINT_INDEX[n] for n in hinges], dtype=np.int64),
            np.array([layout.qpos_adr[n] for n in hinges], dtype=np.int64),
            np.array([layout.qvel_adr[n] for n in hinges], dtype=np.int64),
            np.array(axes).reshape(-1, 3),
        )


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
    g = layout.gather
    local = np.zeros((qpos.shape[0], NUM_JOINTS, 4))
    local[..., 0] = 1.0
    root = qpos[:, g.free_qpos:g.free_qpos + 3].copy()
    local[:, g.free_joint] = qpos[:, g.free_qpos + 3:g.free_qpos + 7]
    local[:, g.ball_joints] = qpos[:, g.ball_qpos]
    local[:, g.hinge_joints] = quat_from_axis_angle(qpos[:, g.hinge_qpos, None] * g.hinge_axes)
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
