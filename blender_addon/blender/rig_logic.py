"""An armature as arrays: rest skeleton, forward kinematics, object transforms, reference pose.

Blender's pose convention is the core's: a bone's armature-space rotation is
``G_b = G_parent · rest_b · basis_b`` with ``rest_b = R_parent_rest⁻¹ · R_b_rest`` (from
``bone.matrix_local``) and its head at ``p_parent + G_parent · (offset_b + rest_b · loc_b)``.
The world is the armature object's transform applied on top, per frame. Everything here is
pure NumPy on arrays read by ``rig_read``; no bpy.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..core.bvh import TYPICAL_POSED_HEIGHT_M
from ..core.errors import UserError
from ..core.retarget import SourceSkeleton
from ..core.rotations import (
    quat_conj,
    quat_from_axis_angle,
    quat_from_matrix,
    quat_identity,
    quat_mul,
    quat_normalize,
    quat_rotate,
)  # fmt: skip

# Blender's BVH importer default (forward -Z, up Y): BVH axes -> Blender axes = +90° about X.
BVH_IMPORT_AXES_QUAT_WXYZ = quat_from_axis_angle(np.array([np.pi / 2, 0.0, 0.0]))
# A leaf bone's tail is an end site only if the bone is at least this fraction of the median
# bone length: importers give zero-length end joints a token tail (Blender's BVH importer: 0.1
# unit along +Y), which says nothing about where the head top or the hand tip is.
END_SITE_MIN_FRACTION = 0.05


@dataclass(frozen=True)
class ArmatureRest:
    """An armature's rest pose as read from Blender.

    ``rest_matrices``: Shape [N, 4, 4], each bone's ``matrix_local`` (armature space, rig units).
    ``lengths``: Shape [N], bone lengths (head to tail, rig units).
    ``parents``: Shape [N], parent index (-1 for roots), parents before children.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    rest_matrices: np.ndarray
    lengths: np.ndarray
    rotation_modes: tuple[str, ...]


def rest_shape(rest: ArmatureRest) -> tuple[np.ndarray, np.ndarray]:
    """Bone heads and chain ends at rest (armature space, Z up) for the mapper's shape."""
    from ..core.rig_shape import rest_shape_of_bones

    m = np.asarray(rest.rest_matrices, dtype=np.float64)
    head = m[:, :3, 3]
    tail = head + m[:, :3, 1] * np.asarray(rest.lengths, dtype=np.float64)[:, None]
    return rest_shape_of_bones(list(rest.parents), head, tail)


def source_skeleton(rest: ArmatureRest) -> SourceSkeleton:
    """The armature in armature space (Z up, rig units) as the core's ``SourceSkeleton``."""
    m = np.asarray(rest.rest_matrices, dtype=np.float64)
    rot = quat_from_matrix(m[:, :3, :3])
    head = m[:, :3, 3]
    n = len(rest.names)
    rest_rot = np.empty((n, 4))
    offsets = np.empty((n, 3))
    for j, p in enumerate(rest.parents):
        if p < 0:
            rest_rot[j], offsets[j] = rot[j], head[j]
        else:
            rest_rot[j] = quat_mul(quat_conj(rot[p]), rot[j])
            offsets[j] = quat_rotate(quat_conj(rot[p]), head[j] - head[p])
    has_child = np.zeros(n, dtype=bool)
    has_child[[p for p in rest.parents if p >= 0]] = True
    inner = np.asarray(rest.lengths)[has_child]
    typical = float(np.median(inner)) if inner.size else float(np.max(rest.lengths, initial=0))
    ends = np.zeros((n, 3))
    for j in range(n):
        if not has_child[j] and rest.lengths[j] >= END_SITE_MIN_FRACTION * typical:
            ends[j] = (0.0, float(rest.lengths[j]), 0.0)  # bones point along their local +Y
    return SourceSkeleton(tuple(rest.names), np.asarray(rest.parents), offsets,
                          quat_normalize(rest_rot), ends, up_axis="Z", unit_scale_m=1.0)


def decompose(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """4x4 object matrix -> (translation [3], rotation quaternion [4], uniform scale)."""
    m = np.asarray(matrix, dtype=np.float64)
    lin = m[:3, :3]
    scale = float(np.cbrt(abs(np.linalg.det(lin))))
    if scale < 1e-12:
        raise UserError("the armature object has zero scale")
    return m[:3, 3].copy(), quat_from_matrix(lin / scale), scale


def world_skeleton(src: SourceSkeleton, object_matrix: np.ndarray) -> SourceSkeleton:
    """The same skeleton with the object's transform folded into its roots (world space)."""
    loc, rot, scale = decompose(object_matrix)
    roots = src.parents < 0
    offsets = src.offsets * scale
    offsets[roots] = quat_rotate(rot, offsets[roots]) + loc
    rest_rot = src.rest_rot_quat_wxyz.copy()
    rest_rot[roots] = quat_mul(rot, rest_rot[roots])
    return replace(src, offsets=offsets, rest_rot_quat_wxyz=rest_rot,
                   end_offsets=src.end_offsets * scale)


def armature_globals(src: SourceSkeleton, basis_quat_wxyz: np.ndarray, loc: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Armature-space bone rotations [T, N, 4] and heads [T, N, 3] from pose rotations
    (relative to rest) [T, N, 4] and pose locations (bone rest frame) [T, N, 3]."""
    local_pos = src.offsets[None] + quat_rotate(src.rest_rot_quat_wxyz[None], loc)
    return src.forward_kinematics(basis_quat_wxyz, local_pos)


def to_world(object_matrices: np.ndarray, rot: np.ndarray, pos: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Apply per-frame object matrices [T, 4, 4] to armature-space rotations and heads."""
    out_rot, out_pos = np.empty_like(rot), np.empty_like(pos)
    for t, m in enumerate(object_matrices):
        loc, q, s = decompose(m)
        out_rot[t] = quat_mul(q, rot[t])
        out_pos[t] = quat_rotate(q, pos[t]) * s + loc
    return out_rot, out_pos


def bvh_import_reference_basis(src: SourceSkeleton, calibration: dict[str, tuple],
                               axes_quat_wxyz: np.ndarray = BVH_IMPORT_AXES_QUAT_WXYZ
                               ) -> np.ndarray:
    """Pose rotations [N, 4] (relative to rest) that put a rig made by Blender's BVH importer
    into a calibration pose given as BVH joint rotations (the BVH rest is world-aligned).

    The importer's bones satisfy ``G_blender = C · G_bvh · C⁻¹ · R_b`` (C: its axis conversion,
    R_b: the bone's rest orientation), so the calibration's BVH globals are converted the same
    way and taken relative to each bone's parent and rest.
    """
    n = len(src.names)
    bvh_local = quat_identity((n,))
    for bone, q in calibration.items():
        if bone in src.names:
            bvh_local[src.index(bone)] = q
    conj_c = quat_conj(axes_quat_wxyz)
    rest_rot, _ = src.forward_kinematics(quat_identity((1, n)), src.offsets[None])
    rest_rot = rest_rot[0]
    frame = np.empty((n, 4))  # BVH-style joint frames in armature axes
    glob = np.empty((n, 4))
    basis = np.empty((n, 4))
    for j, p in enumerate(src.parents):
        local = quat_mul(quat_mul(axes_quat_wxyz, bvh_local[j]), conj_c)
        frame[j] = local if p < 0 else quat_mul(frame[p], local)
        glob[j] = quat_mul(frame[j], rest_rot[j])
        parent_frame = src.rest_rot_quat_wxyz[j] if p < 0 else quat_mul(
            glob[p], src.rest_rot_quat_wxyz[j])
        basis[j] = quat_mul(quat_conj(parent_frame), glob[j])
    return quat_normalize(basis)


def rest_is_standing(src: SourceSkeleton, bones: dict[str, str]) -> bool:
    """True when the rest pose stands upright (legs down, spine up along armature +Z)."""
    _, pos = src.forward_kinematics(quat_identity((1, len(src.names))), src.offsets[None])
    pos = pos[0]

    def direction(a: str, b: str) -> np.ndarray:
        d = pos[src.index(bones[b])] - pos[src.index(bones[a])]
        return d / max(float(np.linalg.norm(d)), 1e-12)

    legs = [direction(f"UpperLeg_{s}", f"Foot_{s}")[2] for s in "LR"]
    spine = direction("Hips", "Head")[2]
    return bool(min(legs) < -0.7 and spine > 0.7)


def unit_scale_m(posed_height: float, scene_scale_length: float = 1.0) -> float:
    """Metres per Blender unit for a rig whose posed height (joints and end sites, no head top)
    is ``posed_height`` units: the scene's unit scale when it makes a human-sized character,
    otherwise the BVH reader's rule (cm, m or inches; else a typical walking height)."""
    h_scene = posed_height * scene_scale_length
    if 1.0 <= h_scene <= 2.3:
        return float(scene_scale_length)
    for low, high, scale in ((100.0, 230.0, 0.01), (1.0, 2.3, 1.0), (40.0, 90.0, 0.0254)):
        if low <= posed_height <= high:
            return scale
    return TYPICAL_POSED_HEIGHT_M / posed_height if posed_height > 0 else 1.0


def posed_height(src: SourceSkeleton, bone_index: tuple[int, ...], world_pos: np.ndarray
                 ) -> float:
    """Median over frames of the mapped joints' vertical extent (world units), [T, N, 3]."""
    z = world_pos[:, list(bone_index), 2]
    return float(np.median(z.max(axis=1) - z.min(axis=1)))
