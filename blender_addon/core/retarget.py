"""Rig maps: any humanoid rig's pose <-> canonical pose, losslessly on the mapped joints.

A rig map holds the bone-name mapping, the axis conversion (the rig's world -> canonical: +Z up,
facing +X), the unit scale and one alignment rotation per canonical joint. Canonical global
rotation of joint j: ``Gc_j = C * Gs_j * C^-1 * A_j``, where Gs_j is the mapped bone's global
rotation; A_j is chosen so that in the rig's reference pose (its rest pose, or a calibration
pose a preset gives) every canonical bone points where the rig's bone points, with no twist.
Mapping back inverts this exactly; unmapped bones keep their own local rotations.
No bpy, mujoco or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .rig_names import RigMappingError, resolve_mapping
from .rotations import (
    matrix_from_quat,
    quat_between,
    quat_conj,
    quat_from_matrix,
    quat_identity,
    quat_mul,
    quat_normalize,
    quat_rotate,
)  # fmt: skip
from .skeleton import (
    JOINT_INDEX,
    JOINT_NAMES,
    MAIN_CHILD,
    NUM_JOINTS,
    PARENTS,
    TPOSE_DIRECTION,
    Skeleton,
)  # fmt: skip

_AXIS_VEC = {"X": np.eye(3)[0], "Y": np.eye(3)[1], "Z": np.eye(3)[2]}
# Standard end-bone lengths as fractions of the hips' height where a rig has no end site.
_END_FRACTION = {"Head": 0.22, "Hand_L": 0.19, "Hand_R": 0.19, "Toes_L": 0.06, "Toes_R": 0.06}


@dataclass(frozen=True)
class SourceSkeleton:
    """A rig's hierarchy at rest, in its own axes and units.

    ``offsets``: Shape [N, 3], joint position in the parent joint's frame (rig units).
    ``rest_rot_quat_wxyz``: Shape [N, 4], joint frame at rest relative to the parent's frame
    (identity for BVH; a Blender bone's rest orientation relative to its parent's).
    ``end_offsets``: Shape [N, 3], end site in the joint's frame (zero where none).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    rest_rot_quat_wxyz: np.ndarray
    end_offsets: np.ndarray
    up_axis: str = "Z"
    unit_scale_m: float = 1.0

    def index(self, name: str) -> int:
        return self.names.index(name)

    def forward_kinematics(self, basis_quat_wxyz: np.ndarray, local_pos: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray]:
        """Global rotations [T, N, 4] and positions [T, N, 3] from per-joint pose rotations
        (relative to rest) [T, N, 4] and local positions [T, N, 3] (rig units)."""
        t, n = basis_quat_wxyz.shape[:2]
        rot = np.empty((t, n, 4))
        pos = np.empty((t, n, 3))
        for j in range(n):
            p = self.parents[j]
            local = quat_mul(self.rest_rot_quat_wxyz[j], basis_quat_wxyz[:, j])
            if p < 0:
                rot[:, j] = local
                pos[:, j] = local_pos[:, j]
            else:
                rot[:, j] = quat_mul(rot[:, p], local)
                pos[:, j] = pos[:, p] + quat_rotate(rot[:, p], local_pos[:, j])
        return rot, pos


@dataclass(frozen=True)
class RigMap:
    """Everything needed to take a rig's poses to canonical poses and back."""

    preset: str
    bones: dict[str, str]
    axes_quat_wxyz: np.ndarray  # [4] rig world -> canonical world
    unit_scale_m: float
    align_quat_wxyz: np.ndarray  # [J, 4]
    skeleton: Skeleton
    bone_index: tuple[int, ...] = field(default=())  # source index of each canonical joint

    def summary(self) -> str:
        return f"{self.preset}: {len(self.bones)} joints mapped, {self.unit_scale_m:g} m/unit"


def axes_to_canonical(up_axis: str, left_vec: np.ndarray) -> np.ndarray:
    """Rotation (quaternion) taking the rig's up axis to +Z and its left side to +Y."""
    up = _AXIS_VEC[up_axis.upper()]
    left = left_vec - np.dot(left_vec, up) * up
    if np.linalg.norm(left) < 1e-9:
        raise RigMappingError("cannot tell the rig's left from right: its hips have no width")
    left = left / np.linalg.norm(left)
    fwd = np.cross(left, up)
    # rows: canonical X, Y, Z expressed in rig axes
    return quat_from_matrix(np.stack([fwd, left, up]))


def _conj_axes(q_axes: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Express rig-world rotations in canonical axes: C * R * C^-1."""
    return quat_mul(quat_mul(q_axes, rot), quat_conj(q_axes))


def _bone_direction(cj: str, idx: dict[str, int], pos: np.ndarray, rot: np.ndarray,
                    src: SourceSkeleton) -> np.ndarray:
    """World direction of canonical joint cj's bone in the reference pose (rig axes)."""
    j = idx[cj]
    child = MAIN_CHILD[cj]
    while child is not None:  # zero-length bones (CMU's collars): look further down the chain
        d = pos[idx[child]] - pos[j]
        if np.linalg.norm(d) > 1e-9:
            return d
        child = MAIN_CHILD[child]
    if MAIN_CHILD[cj] is None:
        d = quat_rotate(rot[j], src.end_offsets[j])
        if np.linalg.norm(d) < 1e-9:
            kids = [k for k in range(len(src.names)) if src.parents[k] == j]
            d = pos[kids[0]] - pos[j] if kids else np.zeros(3)
        if np.linalg.norm(d) < 1e-9:  # no end site (Bandai): continue the parent bone
            d = pos[j] - pos[idx[JOINT_NAMES[PARENTS[JOINT_INDEX[cj]]]]]
        return d
    return np.zeros(3)


def _two_vector_rotation(primary_from, primary_to, secondary_from, secondary_to) -> np.ndarray:
    """Rotation taking primary_from exactly onto primary_to and secondary as close as it can."""
    q1 = quat_between(primary_from, primary_to)
    s = quat_rotate(q1, secondary_from)
    p = primary_to / np.linalg.norm(primary_to)
    s_proj = s - np.dot(s, p) * p
    t_proj = secondary_to - np.dot(secondary_to, p) * p
    return quat_mul(quat_between(s_proj, t_proj), q1)


def _end_offsets(src: SourceSkeleton, idx: dict[str, int], pos: np.ndarray, rot: np.ndarray,
                 q_axes: np.ndarray, leg_m: float) -> np.ndarray:
    """Shape [J, 3]: the end bones' offsets in the T-pose: their own length where the rig has
    an end site or a child, else a fraction of the leg (``_END_FRACTION``)."""
    ends = np.zeros((NUM_JOINTS, 3))
    for cj, frac in _END_FRACTION.items():
        k = JOINT_INDEX[cj]
        length = np.linalg.norm(quat_rotate(q_axes, _bone_direction(cj, idx, pos, rot, src))
                                ) * src.unit_scale_m if MAIN_CHILD[cj] is None else 0.0
        j = idx[cj]
        has_end = np.linalg.norm(src.end_offsets[j]) > 1e-9 or any(
            src.parents[c] == j for c in range(len(src.names)))
        ends[k] = np.array(TPOSE_DIRECTION[cj]) * (length if has_end else frac * leg_m)
    return ends


def build_rig_map(src: SourceSkeleton, rig: str = "auto",
                  reference_basis_quat_wxyz: np.ndarray | None = None,
                  ankle_height_m: float | None = None, preset: str | None = None,
                  bones: dict[str, str] | None = None) -> RigMap:
    """Map a rig: names (preset or automatic), axes, alignment and its canonical skeleton.

    ``reference_basis_quat_wxyz``: Shape [N, 4], the pose (relative to rest) in which the rig is
    taken to stand in the canonical T-pose up to swings; rest when None.
    ``ankle_height_m``: the ankle's height above the floor when the foot is planted.
    """
    if bones is None:
        from .rig_shape import rest_shape_z_up

        preset, bones = resolve_mapping(src.names, list(src.parents), rig,
                                        rest_shape_z_up(src))
    idx = {cj: src.index(b) for cj, b in bones.items()}
    n = len(src.names)
    basis = quat_identity((1, n)) if reference_basis_quat_wxyz is None else (
        np.asarray(reference_basis_quat_wxyz, dtype=np.float64)[None])
    rot, pos = src.forward_kinematics(basis, src.offsets[None])
    rot, pos = rot[0], pos[0]
    left = pos[idx["UpperLeg_L"]] - pos[idx["UpperLeg_R"]]
    q_axes = axes_to_canonical(src.up_axis, left)
    rot_c = _conj_axes(q_axes, rot)
    pos_c = quat_rotate(q_axes, pos) * src.unit_scale_m
    align = np.empty((NUM_JOINTS, 4))
    ref_global = np.empty((NUM_JOINTS, 4))  # canonical globals in the reference pose
    for cj in JOINT_NAMES:
        k = JOINT_INDEX[cj]
        d_ref = quat_rotate(q_axes, _bone_direction(cj, idx, pos, rot, src))
        d_t = np.array(TPOSE_DIRECTION[cj])
        if cj in ("Hips", "Chest"):  # the lateral axis fixes the twist of the trunk
            a, b = ("UpperLeg_L", "UpperLeg_R") if cj == "Hips" else ("Shoulder_L", "Shoulder_R")
            lat = pos_c[idx[a]] - pos_c[idx[b]]
            if np.linalg.norm(lat) < 1e-6:  # collars at the chest's centre (CMU): use the arms
                lat = pos_c[idx["UpperArm_L"]] - pos_c[idx["UpperArm_R"]]
            swing = _two_vector_rotation(d_t, d_ref, np.array([0.0, 1.0, 0.0]), lat)
        else:
            swing = quat_between(d_t, d_ref)
        ref_global[k] = swing
        align[k] = quat_mul(quat_conj(rot_c[idx[cj]]), swing)
    offsets = np.zeros((NUM_JOINTS, 3))
    for cj in JOINT_NAMES[1:]:
        k = JOINT_INDEX[cj]
        p = PARENTS[k]
        delta = pos_c[idx[cj]] - pos_c[idx[JOINT_NAMES[p]]]
        offsets[k] = quat_rotate(quat_conj(ref_global[p]), delta)
    leg = -(offsets[JOINT_INDEX["UpperLeg_L"], 2] + offsets[JOINT_INDEX["LowerLeg_L"], 2]
            + offsets[JOINT_INDEX["Foot_L"], 2])
    ends = _end_offsets(src, idx, pos, rot, q_axes, leg)
    if ankle_height_m is None:
        ankle_height_m = 0.08 * leg / 0.85
    offsets[0] = (0.0, 0.0, leg + ankle_height_m)
    return RigMap(preset or "auto", dict(bones), q_axes, float(src.unit_scale_m),
                  quat_normalize(align), Skeleton(offsets, ends),
                  tuple(idx[cj] for cj in JOINT_NAMES))


def to_canonical(rm: RigMap, global_rot_quat_wxyz: np.ndarray, global_pos: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Rig global rotations [T, N, 4] and positions [T, N, 3] (rig axes and units) ->
    canonical root position [T, 3] (m) and local joint rotations [T, J, 4]."""
    sel = list(rm.bone_index)
    g = quat_mul(_conj_axes(rm.axes_quat_wxyz, global_rot_quat_wxyz[:, sel]), rm.align_quat_wxyz)
    local = np.empty_like(g)
    local[:, 0] = g[:, 0]
    local[:, 1:] = quat_mul(quat_conj(g[:, PARENTS[1:]]), g[:, 1:])
    root = quat_rotate(rm.axes_quat_wxyz, global_pos[:, sel[0]]) * rm.unit_scale_m
    return root, quat_normalize(local)


def canonical_globals(local_quat_wxyz: np.ndarray) -> np.ndarray:
    """Canonical local rotations [T, J, 4] -> global rotations [T, J, 4]."""
    g = np.empty_like(local_quat_wxyz)
    for k in range(NUM_JOINTS):
        p = PARENTS[k]
        g[:, k] = local_quat_wxyz[:, k] if p < 0 else quat_mul(g[:, p], local_quat_wxyz[:, k])
    return g


def from_canonical(rm: RigMap, src: SourceSkeleton, root_pos_m: np.ndarray,
                   local_quat_wxyz: np.ndarray, keep_basis_quat_wxyz: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Canonical pose -> the rig's pose rotations (relative to rest) [T, N, 4] and the mapped
    hips' global position [T, 3] in rig units. Unmapped bones keep ``keep_basis`` [T or 1, N, 4].
    """
    t = local_quat_wxyz.shape[0]
    g_c = canonical_globals(local_quat_wxyz)
    inv_axes = quat_conj(rm.axes_quat_wxyz)
    g_src_mapped = _conj_axes(inv_axes, quat_mul(g_c, quat_conj(rm.align_quat_wxyz)))
    mapped = {s: k for k, s in enumerate(rm.bone_index)}
    keep = np.broadcast_to(keep_basis_quat_wxyz, (t,) + keep_basis_quat_wxyz.shape[1:])
    n = len(src.names)
    basis = np.empty((t, n, 4))
    glob = np.empty((t, n, 4))
    for j in range(n):
        p = src.parents[j]
        parent_frame = quat_mul(glob[:, p], src.rest_rot_quat_wxyz[j]) if p >= 0 else (
            np.broadcast_to(src.rest_rot_quat_wxyz[j], (t, 4)))
        if j in mapped:
            glob[:, j] = g_src_mapped[:, mapped[j]]
            basis[:, j] = quat_mul(quat_conj(parent_frame), glob[:, j])
        else:
            basis[:, j] = keep[:, j]
            glob[:, j] = quat_mul(parent_frame, keep[:, j])
    hips = quat_rotate(inv_axes, root_pos_m) / rm.unit_scale_m
    return quat_normalize(basis), hips


def rotation_error_deg(a_quat_wxyz: np.ndarray, b_quat_wxyz: np.ndarray) -> np.ndarray:
    """Angle between rotations, degrees (for tests and reports)."""
    m = matrix_from_quat(quat_mul(quat_conj(a_quat_wxyz), b_quat_wxyz))
    tr = np.clip((np.trace(m, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return np.degrees(np.arccos(tr))
