"""Control rigs (Rigify): which control drives each mapped deform bone, and the maths of
reading a constraint-driven pose and of steering controls onto a target pose. No bpy.

A control rig's deform bones carry no keys of their own: constraints make them follow
mechanism bones that follow the controls an animator keys. So keys are read from the rig as it
evaluates (the deform bones' pose matrices at the key frames), and a result is written onto the
controls, found by fixed-point iteration: each control is turned by the rotation that is still
missing on the deform bone it drives, until the evaluated deform pose is the target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.retarget import rotation_error_deg
from ..core.rotations import quat_from_matrix, quat_normalize
from .rig_logic import ArmatureRest

FK_SWITCH_PROPERTY = "IK_FK"
"""Rigify limbs' IK/FK blend (a custom property on the limb's parent control): 1 is FK."""
RIGIFY_SWITCH_BONES = ("upper_arm_parent.L", "upper_arm_parent.R", "thigh_parent.L",
                       "thigh_parent.R")
RIGIFY_ROOT_CONTROL = "torso"
# the trunk's controls: Rigify's FK spine hangs the pelvis and the lower spine from one FK
# control (spine_fk), so the lower spine's own bend goes on its tweak; the chest hangs from the
# torso through the upper FK chain
_RIGIFY_NAMED = {"Hips": "spine_fk", "Spine": "tweak_spine.001", "Chest": "spine_fk.003",
                 "Neck": "neck", "Head": "head"}


@dataclass(frozen=True)
class ControlRig:
    """``bones``: {canonical joint: the bone keys are read from and results aimed at};
    ``controls``: {that bone: the control that turns it}; ``root_control`` moves the whole body
    (its location carries the root motion); ``fk_switches``: bones holding
    ``FK_SWITCH_PROPERTY``, set to FK where the result is written."""

    kind: str
    bones: dict[str, str]
    controls: dict[str, str]
    root_control: str
    fk_switches: tuple[str, ...]


def _fk_name(deform: str) -> list[str]:
    """Rigify's FK control names for a deform bone: DEF-thigh.L -> thigh_fk.L, thigh.L."""
    base = deform[len("DEF-"):]
    head, dot, tail = base.partition(".")
    return [f"{head}_fk{dot}{tail}", base]


def rigify_controls(names: tuple[str, ...] | list[str], bones: dict[str, str]
                    ) -> ControlRig | None:
    """The Rigify controls behind mapped deform bones (DEF-), or None when the rig is not a
    generated Rigify rig. Keys are read from, and results aimed at, the ORG- bones behind the
    deform bones: they follow the FK controls exactly, while the deform bones spread each
    limb's twist over their segments."""
    present = set(names)
    if RIGIFY_ROOT_CONTROL not in present or not all(
            b.startswith("DEF-") for b in bones.values()):
        return None
    org, controls = {}, {}
    for joint, deform in bones.items():
        cands = ([_RIGIFY_NAMED[joint]] if joint in _RIGIFY_NAMED else []) + _fk_name(deform)
        found = next((c for c in cands if c in present), None)
        org[joint] = "ORG-" + deform[len("DEF-"):]
        if found is None or org[joint] not in present:
            return None
        controls[org[joint]] = found
    switches = tuple(b for b in RIGIFY_SWITCH_BONES if b in present)
    return ControlRig("rigify", org, controls, RIGIFY_ROOT_CONTROL, switches)


def _rot(m: np.ndarray) -> np.ndarray:
    """The rotation part of 4x4 matrices [..., 4, 4] with scale removed (column norms)."""
    r = np.asarray(m, dtype=np.float64)[..., :3, :3]
    return r / np.linalg.norm(r, axis=-2, keepdims=True)


def basis_from_pose_matrices(rest: ArmatureRest, pose_mats: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Evaluated armature-space pose matrices [T, N, 4, 4] -> the pose rotations (relative to
    rest, wxyz) [T, N, 4] and locations (bone rest frame, rig units) [T, N, 3] that give the
    same rotations and heads under plain parenting (constraints folded in)."""
    rest_m = np.asarray(rest.rest_matrices, dtype=np.float64)
    pose_mats = np.asarray(pose_mats, dtype=np.float64)
    t, n = pose_mats.shape[:2]
    rest_r = _rot(rest_m)
    pose_r = _rot(pose_mats)
    basis = np.empty((t, n, 4))
    loc = np.empty((t, n, 3))
    for j, p in enumerate(rest.parents):
        if p < 0:
            frame_r = np.broadcast_to(rest_r[j], (t, 3, 3))
            frame_t = np.broadcast_to(rest_m[j, :3, 3], (t, 3))
        else:
            rel_r = rest_r[p].T @ rest_r[j]
            rel_t = rest_r[p].T @ (rest_m[j, :3, 3] - rest_m[p, :3, 3])
            frame_r = pose_r[:, p] @ rel_r
            frame_t = pose_mats[:, p, :3, 3] + np.einsum("tij,j->ti", pose_r[:, p], rel_t)
        basis[:, j] = quat_from_matrix(np.swapaxes(frame_r, -1, -2) @ pose_r[:, j])
        loc[:, j] = np.einsum("tji,tj->ti", frame_r, pose_mats[:, j, :3, 3] - frame_t)
    return quat_normalize(basis), loc


def corrected_control(target_rot: np.ndarray, deform_rot: np.ndarray, control_mat: np.ndarray
                      ) -> np.ndarray:
    """A control's armature-space matrix turned by what its deform bone still misses:
    ``R_target · R_deform⁻¹ · R_control`` (3x3 rotations), its head and scale kept."""
    out = np.array(control_mat, dtype=np.float64, copy=True)
    scale = np.linalg.norm(out[:3, :3], axis=0)
    out[:3, :3] = (target_rot @ _rot(deform_rot).T @ _rot(control_mat)) * scale
    return out


def rotation_errors_deg(a_mat: np.ndarray, b_mat: np.ndarray) -> np.ndarray:
    """Angles between the rotations of 4x4 (or 3x3) matrices, scale removed first, degrees."""
    return rotation_error_deg(quat_from_matrix(_rot(a_mat)), quat_from_matrix(_rot(b_mat)))
