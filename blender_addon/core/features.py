"""Per-character features that rewards, metrics and observations compare, from MuJoCo state.

The simulated characters and the reference motion go through the *same* function
(``features_from_datas``), so a reference scored against itself is exact. All arrays are
batched: Shape [N, ...]; positions in metres in the world, velocities per second, rotations wxyz.
No bpy or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .humanoid import HINGE_AXES
from .kinematics import QposLayout, pose_to_qpos, qpos_to_pose
from .rotations import cross, heading_angle, quat_from_yaw, quat_rotate
from .skeleton import END_EFFECTORS, JOINT_INDEX, JOINT_NAMES, NUM_JOINTS


@dataclass(frozen=True)
class Features:
    body_pos_m: np.ndarray  # [N, J, 3] world
    body_quat_wxyz: np.ndarray  # [N, J, 4] world
    body_lin_vel: np.ndarray  # [N, J, 3] world, at the body origin
    body_ang_vel: np.ndarray  # [N, J, 3] world
    local_quat_wxyz: np.ndarray  # [N, J, 4] joint rotations
    local_ang_vel: np.ndarray  # [N, J, 3] joint angular velocity (child frame)
    com_m: np.ndarray  # [N, 3]
    com_vel: np.ndarray  # [N, 3]

    @property
    def facing_yaw(self) -> np.ndarray:
        return heading_angle(self.body_quat_wxyz[:, 0])

    def end_effectors_facing_m(self) -> np.ndarray:
        """Shape [N, 4, 3]: wrists and ankles relative to the root's ground point, in the
        facing frame."""
        ee = [JOINT_INDEX[n] for n in END_EFFECTORS]
        ground = self.body_pos_m[:, :1] * np.array([1.0, 1.0, 0.0])
        inv = quat_from_yaw(-self.facing_yaw)[:, None]
        return quat_rotate(inv, self.body_pos_m[:, ee] - ground)

    def take(self, idx) -> Features:
        return Features(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))


def _local_ang_vel(layout: QposLayout, qvel: np.ndarray) -> np.ndarray:
    out = np.zeros((qvel.shape[0], NUM_JOINTS, 3))
    for name, adr in layout.qvel_adr.items():
        k = JOINT_INDEX[name]
        kind = layout.kind[name]
        if kind == "ball":
            out[:, k] = qvel[:, adr:adr + 3]
        elif kind == "hinge":
            axis = np.asarray(HINGE_AXES[name]) / np.linalg.norm(HINGE_AXES[name])
            out[:, k] = qvel[:, adr:adr + 1] * axis
        elif kind == "free":  # MuJoCo's free-joint angular velocity is in the body frame
            out[:, k] = qvel[:, adr + 3:adr + 6]
    return out


def joint_body_ids(model) -> np.ndarray:
    """[J] MuJoCo body ids of the skeleton's joints, in ``JOINT_NAMES`` order."""
    import mujoco

    return np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in JOINT_NAMES])


def features_from_datas(model, datas, layout: QposLayout, body_ids: np.ndarray) -> Features:
    """Features of MjData objects whose kinematics are current (after mj_step/mj_forward)."""
    import mujoco

    # whole arrays per MjData, then one gather for the batch: fewer small numpy calls
    pos = np.stack([d.xpos for d in datas])[:, body_ids]
    quat = np.stack([d.xquat for d in datas])[:, body_ids]
    cvel = np.stack([d.cvel for d in datas])[:, body_ids]  # [ang, lin] at the root's subtree com
    for d in datas:
        mujoco.mj_subtreeVel(model, d)
    subtree_com = np.stack([d.subtree_com for d in datas])
    root_com = subtree_com[:, model.body_rootid[body_ids]]
    ang = cvel[..., :3]
    lin = cvel[..., 3:] + cross(ang, pos - root_com)
    root = body_ids[0]
    com = subtree_com[:, root]
    com_vel = np.stack([d.subtree_linvel[root] for d in datas])
    qpos = np.stack([d.qpos for d in datas])
    qvel = np.stack([d.qvel for d in datas])
    _, local = qpos_to_pose(layout, qpos)
    return Features(pos, quat, lin, ang, local, _local_ang_vel(layout, qvel), com, com_vel)


def reference_qpos_qvel(model, layout: QposLayout, root_pos_m: np.ndarray,
                        local_quat_wxyz: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """qpos [T, nq] of a dense canonical motion and qvel [T, nv] by finite differences."""
    import mujoco

    qpos = pose_to_qpos(layout, root_pos_m, local_quat_wxyz)
    qvel = np.zeros((len(qpos), model.nv))
    for t in range(len(qpos) - 1):
        mujoco.mj_differentiatePos(model, qvel[t], 1.0 / fps, qpos[t], qpos[t + 1])
    if len(qpos) > 1:
        qvel[-1] = qvel[-2]
    return qpos, qvel


def reference_features(model, layout: QposLayout, root_pos_m: np.ndarray,
                       local_quat_wxyz: np.ndarray, fps: float) -> Features:
    """Features of a dense canonical motion [T frames], via the same path as the simulation."""
    import mujoco

    qpos, qvel = reference_qpos_qvel(model, layout, root_pos_m, local_quat_wxyz, fps)
    d = mujoco.MjData(model)
    body_ids = joint_body_ids(model)
    frames = []
    for q, v in zip(qpos, qvel):
        d.qpos[:] = q
        d.qvel[:] = v
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        mujoco.mj_comVel(model, d)
        frames.append(features_from_datas(model, [d], layout, body_ids))
    return Features(*(np.concatenate([getattr(f, k) for f in frames])
                      for k in Features.__dataclass_fields__))
