"""The bake's maths without bpy: armature samples -> canonical keys -> (engine) -> bone channels.

``map_rig`` mirrors ``core.clip.load_bvh_clip`` for an armature: names (a preset, the automatic
mapper or the user's table), the reference pose (rest, or the preset's calibration for a rig
Blender's BVH importer made from a lying-rest file), units and the planted foot.
``keyframes_from_samples`` takes the keys to the canonical skeleton; ``pose_from_canonical``
takes a canonical motion back to pose rotations and the hips' location, per frame, with the
armature object's (possibly animated) transform undone. No bpy, no mujoco.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..core.clip import _planted_foot
from ..core.keyframes import partial_keys
from ..core.motion import Motion
from ..core.retarget import RigMap, SourceSkeleton, build_rig_map, from_canonical, to_canonical
from ..core.rig_names import (
    CALIBRATION_POSES,
    PRESETS,
    RigMappingError,
    check_mapping,
    resolve_mapping,
)  # fmt: skip
from ..core.rotations import quat_conj, quat_mul, quat_rotate
from .rig_logic import (
    ArmatureRest,
    armature_globals,
    bvh_import_reference_basis,
    decompose,
    posed_height,
    rest_is_standing,
    rest_shape,
    source_skeleton,
    to_world,
    unit_scale_m,
    world_skeleton,
)  # fmt: skip


@dataclass(frozen=True)
class PoseSamples:
    """An armature's channels at some frames, as its F-curves give them.

    ``frames``: Shape [T], scene frames. ``basis_quat_wxyz``: [T, N, 4] pose rotations relative
    to rest. ``loc``: [T, N, 3] pose locations (bone rest frame, rig units).
    ``object_matrices``: [T, 4, 4] the armature object's world matrix.
    """

    frames: np.ndarray
    basis_quat_wxyz: np.ndarray
    loc: np.ndarray
    object_matrices: np.ndarray


@dataclass(frozen=True)
class MappedRig:
    rest: ArmatureRest
    src: SourceSkeleton  # armature space
    rig_map: RigMap  # built on the world-space skeleton at the first key
    calibrated: bool  # the reference pose is the preset's calibration, not the rest

    @property
    def hips_bone(self) -> int:
        return self.rig_map.bone_index[0]

    def mapped_bones(self) -> list[int]:
        return list(self.rig_map.bone_index)


def resolve_bones(rest: ArmatureRest, bones: dict[str, str] | None, rig: str = "auto"
                  ) -> tuple[str, dict[str, str]]:
    """(preset name, ``{canonical joint: bone}``): the user's table when given (named after the
    preset it equals, else "custom"), otherwise a preset or the automatic mapper."""
    if not bones:
        return resolve_mapping(rest.names, list(rest.parents), rig, rest_shape(rest))
    check_mapping(bones, rest.names)
    preset = next((k for k, v in PRESETS.items() if v == bones), "custom")
    return preset, dict(bones)


def map_rig(rest: ArmatureRest, keys: PoseSamples, bones: dict[str, str] | None = None,
            rig: str = "auto", scene_scale_length: float = 1.0) -> MappedRig:
    """Map an armature onto the canonical skeleton (raises ``RigMappingError``)."""
    preset, bones = resolve_bones(rest, bones, rig)
    src = source_skeleton(rest)
    world0 = world_skeleton(src, keys.object_matrices[0])
    reference = None
    calibrated = False
    if not rest_is_standing(world0, bones):
        table = CALIBRATION_POSES.get(preset)
        if table is None:
            raise RigMappingError(
                f"the rest pose of this rig ({preset} mapping) does not stand upright and its "
                "preset has no calibration pose; give the armature a standing rest pose")
        reference = bvh_import_reference_basis(src, {bones[j]: q for j, q in table.items()})
        calibrated = True
    rot, pos = to_world(keys.object_matrices, *armature_globals(src, keys.basis_quat_wxyz,
                                                                 keys.loc))
    rm = build_rig_map(world0, reference_basis_quat_wxyz=reference, preset=preset, bones=bones)
    scale = unit_scale_m(posed_height(world0, rm.bone_index, pos), scene_scale_length)
    world0 = replace(world0, unit_scale_m=scale)
    rm = build_rig_map(world0, reference_basis_quat_wxyz=reference, preset=preset, bones=bones)
    ankle_h, pitch = _planted_foot(rm, pos, scale)
    rm = build_rig_map(world0, reference_basis_quat_wxyz=reference, ankle_height_m=ankle_h,
                       preset=preset, bones=bones)
    rm = replace(rm, skeleton=replace(rm.skeleton, foot_pitch_rad=pitch))
    return MappedRig(rest, replace(src, unit_scale_m=scale), rm, calibrated)


def canonical_pose(mapped: MappedRig, samples: PoseSamples) -> tuple[np.ndarray, np.ndarray]:
    """Canonical root positions [T, 3] (m) and local rotations [T, J, 4] of the samples."""
    rot, pos = armature_globals(mapped.src, samples.basis_quat_wxyz, samples.loc)
    return to_canonical(mapped.rig_map, *to_world(samples.object_matrices, rot, pos))


def keyframes_from_samples(mapped: MappedRig, keys: PoseSamples, fps: float,
                           joint_set: np.ndarray | None = None) -> Motion:
    """The keys as canonical ``Motion``, times from the first key (raises KeyframeError);
    ``joint_set`` [K, J]: which joints each key sets (``partial_keys`` fills the rest)."""
    root, local = canonical_pose(mapped, keys)
    times = (np.asarray(keys.frames, dtype=np.float64) - keys.frames[0]) / fps
    if joint_set is not None and not np.all(joint_set):
        return partial_keys(times, root, local, mapped.rig_map.skeleton, joint_set)
    return Motion(times, root, local, mapped.rig_map.skeleton)


def pose_from_canonical(mapped: MappedRig, root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray,
                        keep: PoseSamples) -> tuple[np.ndarray, np.ndarray]:
    """A canonical motion [T] -> pose rotations of every bone [T, N, 4] (unmapped bones keep
    ``keep``'s) and the hips bone's pose location [T, 3], under ``keep``'s object matrices."""
    rm, src = mapped.rig_map, mapped.src
    c = rm.axes_quat_wxyz
    t = len(root_pos_m)
    root_a = np.empty((t, 3))
    local_a = np.array(local_quat_wxyz, dtype=np.float64, copy=True)
    for i, m in enumerate(keep.object_matrices):
        loc, q, s = decompose(m)
        q_c = quat_mul(quat_mul(c, q), quat_conj(c))  # object rotation in canonical axes
        local_a[i, 0] = quat_mul(quat_conj(q_c), local_a[i, 0])
        p_world = quat_rotate(quat_conj(c), root_pos_m[i]) / rm.unit_scale_m
        p_arm = quat_rotate(quat_conj(q), p_world - loc) / s
        root_a[i] = quat_rotate(c, p_arm) * rm.unit_scale_m
    basis, hips_arm = from_canonical(rm, src, root_a, local_a, keep.basis_quat_wxyz)
    h = mapped.hips_bone
    p = src.parents[h]
    if p < 0:
        v = hips_arm
    else:
        rot, pos = armature_globals(src, basis, keep.loc)
        v = quat_rotate(quat_conj(rot[:, p]), hips_arm - pos[:, p])
    hips_loc = quat_rotate(quat_conj(src.rest_rot_quat_wxyz[h]), v - src.offsets[h])
    return basis, hips_loc


def out_frames(first: float, last: float) -> np.ndarray:
    """The whole frames from the first key to the last (one key per frame is written)."""
    return np.arange(np.ceil(first - 1e-6), np.floor(last + 1e-6) + 1.0)
