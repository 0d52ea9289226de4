"""Canonical clips: a mocap file mapped onto the canonical skeleton, and back onto its own rig.

``load_bvh_clip`` reads a BVH, detects (or takes) its up axis and units, maps its bones (preset
or automatic) and returns the canonical clip with everything needed to write a result back
*with the input's own skeleton, units, axes and frame rate* (``bvh_from_canonical``).
No bpy, mujoco or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .bvh import BvhMotion, detect_unit_scale_m, detect_up_axis, read_bvh
from .motion import Motion
from .retarget import RigMap, SourceSkeleton, build_rig_map, from_canonical, to_canonical
from .rig_names import CALIBRATION_POSES, resolve_mapping
from .rig_shape import rest_shape_z_up
from .rotations import quat_conj, quat_identity, quat_rotate
from .skeleton import JOINT_INDEX


@dataclass(frozen=True)
class LoadedBvh:
    motion: BvhMotion
    source: SourceSkeleton
    rig_map: RigMap
    clip: Motion
    hips_joint: int  # BVH joint that carries the root translation


def source_skeleton_from_bvh(motion: BvhMotion, up_axis: str | None = None,
                             unit_scale_m: float | None = None) -> SourceSkeleton:
    n = len(motion.joints)
    ends = np.array([j.end_site if j.end_site is not None else np.zeros(3) for j in motion.joints])
    return SourceSkeleton(
        names=tuple(motion.joint_names), parents=np.asarray(motion.parents),
        offsets=np.asarray(motion.offsets, dtype=np.float64),
        rest_rot_quat_wxyz=quat_identity((n,)), end_offsets=ends,
        up_axis=(up_axis or detect_up_axis(motion)).upper(),
        unit_scale_m=float(unit_scale_m or detect_unit_scale_m(motion)),
    )


def _reference_basis(preset: str, names: tuple[str, ...]) -> np.ndarray | None:
    table = CALIBRATION_POSES.get(preset)
    if table is None:
        return None
    basis = quat_identity((len(names),))
    for bone, q in table.items():
        basis[names.index(bone)] = q
    return basis


def _planted_foot(rm: RigMap, pos: np.ndarray, unit_scale_m: float) -> tuple[float, float]:
    """Ankle height (m) and ankle-to-toe pitch below horizontal (rad) while a foot is planted:
    the frames where an ankle is within 1 cm of its lowest (5th percentile) height."""
    heights, pitches = [], []
    for foot, toe in (("Foot_L", "Toes_L"), ("Foot_R", "Toes_R")):
        a = quat_rotate(rm.axes_quat_wxyz, pos[:, rm.bone_index[JOINT_INDEX[foot]]]) * unit_scale_m
        t = quat_rotate(rm.axes_quat_wxyz, pos[:, rm.bone_index[JOINT_INDEX[toe]]]) * unit_scale_m
        low = np.percentile(a[:, 2], 5)
        planted = a[:, 2] < low + 0.01
        d = t[planted] - a[planted]
        heights.append(low)
        pitches.append(np.median(np.arctan2(-d[:, 2], np.linalg.norm(d[:, :2], axis=1))))
    ankle_h = float(np.clip(np.mean(heights), 0.03, 0.2))
    return ankle_h, float(np.clip(np.mean(pitches), 0.0, 1.2))


def load_bvh_clip(path: str | Path, rig: str = "auto", up_axis: str | None = None,
                  unit_scale_m: float | None = None) -> LoadedBvh:
    """Read a BVH and map it onto the canonical skeleton (raises BvhError, RigMappingError)."""
    motion = read_bvh(path)
    src = source_skeleton_from_bvh(motion, up_axis, unit_scale_m)
    preset, bones = resolve_mapping(src.names, list(src.parents), rig, rest_shape_z_up(src))
    basis = _reference_basis(preset, src.names)
    rot, pos = motion.global_transforms()
    rm = build_rig_map(src, reference_basis_quat_wxyz=basis, preset=preset, bones=bones)
    ankle_h, pitch = _planted_foot(rm, pos, src.unit_scale_m)
    rm = build_rig_map(src, reference_basis_quat_wxyz=basis, ankle_height_m=ankle_h,
                       preset=preset, bones=bones)
    rm = replace(rm, skeleton=replace(rm.skeleton, foot_pitch_rad=pitch))
    root, local = to_canonical(rm, rot, pos)
    fps = motion.fps
    if abs(fps - round(fps)) < 1e-3 * fps:  # "Frame Time: 0.0333333" means 30 fps
        fps = float(round(fps))
    clip = Motion.at_rate(root, local, fps, rm.skeleton, Path(path).stem)
    hips = rm.bone_index[0]
    carrier = hips if any("position" in c for c in motion.joints[hips].channels) else 0
    return LoadedBvh(motion, src, rm, clip, carrier)


def bvh_from_canonical(loaded: LoadedBvh, clip: Motion) -> BvhMotion:
    """Write a canonical motion back with the input's skeleton, units, axes and frame rate."""
    clip = clip.on_skeleton(loaded.clip.skeleton).resampled(loaded.clip.fps)
    keep = loaded.motion.local_rotations_quat_wxyz()[:1]
    basis, hips_pos = from_canonical(loaded.rig_map, loaded.source, clip.root_pos_m,
                                     clip.local_quat_wxyz, keep)
    # the translation lives on the carrier joint (the hips, or a root bone above them), in
    # its parent's frame: place it as it is, then move it by what the hips still miss
    carrier = loaded.hips_joint
    hips = loaded.rig_map.bone_index[0]
    _, pos0 = loaded.motion.global_transforms()
    parent = loaded.source.parents[carrier]
    trans = hips_pos - (pos0[0, parent] if parent >= 0 else 0.0)
    if carrier != hips:
        trial = loaded.motion.with_local_rotations(basis, trans, loaded.motion.frame_time_s,
                                                   translation_joint=carrier)
        rot_g, pos_g = trial.global_transforms()
        miss = hips_pos - pos_g[:, hips]
        trans = trans + (miss if parent < 0 else quat_rotate(quat_conj(rot_g[:, parent]), miss))
    return loaded.motion.with_local_rotations(basis, trans, loaded.motion.frame_time_s,
                                              translation_joint=carrier)
