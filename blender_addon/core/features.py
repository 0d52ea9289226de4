"""Per-character features that rewards, metrics and observations compare, from MuJoCo state.

The simulated characters and the reference motion go through the *same* function
(``features_from_datas``), so a reference scored against itself is exact. All arrays are
batched: Shape [N, ...]; positions in metres in the world, velocities per second, rotations wxyz.
No bpy or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .kinematics import QposLayout, pose_to_qpos, qpos_to_pose
from .rotations import cross, heading_angle, yaw_rotate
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

    # Derived values are cached: the training step reads each several times. The arrays are
    # treated as read-only once made; ``with_rows`` makes a new object instead of editing one.
    @cached_property
    def facing_yaw(self) -> np.ndarray:
        return heading_angle(self.body_quat_wxyz[:, 0])

    @cached_property
    def end_effectors_facing_m(self) -> np.ndarray:
        """Shape [N, 4, 3]: wrists and ankles relative to the root's ground point, in the
        facing frame."""
        ee = [JOINT_INDEX[n] for n in END_EFFECTORS]
        ground = self.body_pos_m[:, :1] * np.array([1.0, 1.0, 0.0])
        return yaw_rotate(-self.facing_yaw[:, None], self.body_pos_m[:, ee] - ground)

    def derive(self) -> Features:
        """Compute the derived values now (a reference's, once for all its frames, so that
        ``take`` hands them out); returns self."""
        for name in _DERIVED:
            getattr(self, name)
        return self

    def take(self, idx) -> Features:
        """Rows ``idx``, with the derived values already computed (row-wise, so the same)."""
        out = Features(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))
        for name in _DERIVED:
            if name in self.__dict__:
                out.__dict__[name] = self.__dict__[name][idx]
        return out

    def with_rows(self, ids: np.ndarray, new: Features) -> Features:
        """A copy with rows ``ids`` replaced by ``new``'s."""
        arrays = [getattr(self, f).copy() for f in self.__dataclass_fields__]
        for a, f in zip(arrays, self.__dataclass_fields__):
            a[ids] = getattr(new, f)
        return Features(*arrays)


_DERIVED = ("facing_yaw", "end_effectors_facing_m")


def _local_ang_vel(layout: QposLayout, qvel: np.ndarray) -> np.ndarray:
    g = layout.gather
    out = np.zeros((qvel.shape[0], NUM_JOINTS, 3))
    out[:, g.ball_joints] = qvel[:, g.ball_qvel]
    out[:, g.hinge_joints] = qvel[:, g.hinge_qvel, None] * g.hinge_axes
    # MuJoCo's free-joint angular velocity is in the body frame
    out[:, g.free_joint] = qvel[:, g.free_qvel + 3:g.free_qvel + 6]
    return out


def joint_body_ids(model) -> np.ndarray:
    """[J] MuJoCo body ids of the skeleton's joints, in ``JOINT_NAMES`` order."""
    import mujoco

    return np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in JOINT_NAMES])


def features_from_datas(model, datas, layout: QposLayout, body_ids: np.ndarray) -> Features:
    """Features of MjData objects whose kinematics are current (after mj_step/mj_forward)."""
    import mujoco

    # whole arrays per MjData into preallocated batches in one pass, then one gather for the
    # batch: the training loop does this for every character every step
    root = body_ids[0]
    n, d0 = len(datas), datas[0]
    pos, quat, cvel, subtree_com = (np.empty((n,) + a.shape) for a in
                                    (d0.xpos, d0.xquat, d0.cvel, d0.subtree_com))
    com_vel, qpos, qvel = np.empty((n, 3)), np.empty((n, model.nq)), np.empty((n, model.nv))
    for i, d in enumerate(datas):
        mujoco.mj_subtreeVel(model, d)
        pos[i], quat[i], cvel[i], subtree_com[i] = d.xpos, d.xquat, d.cvel, d.subtree_com
        com_vel[i], qpos[i], qvel[i] = d.subtree_linvel[root], d.qpos, d.qvel
    pos, quat, cvel = pos[:, body_ids], quat[:, body_ids], cvel[:, body_ids]
    root_com = subtree_com[:, model.body_rootid[body_ids]]
    ang = cvel[..., :3]  # [ang, lin] at the root's subtree com
    lin = cvel[..., 3:] + cross(ang, pos - root_com)
    _, local = qpos_to_pose(layout, qpos)
    return Features(pos, quat, lin, ang, local, _local_ang_vel(layout, qvel),
                    subtree_com[:, root], com_vel)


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
