"""Read an armature into arrays: its rest pose, its key frames and its channels at any frames.

Channels come from the action's F-curves (``fcurve.evaluate``), so nothing in the scene moves
while reading; a channel without an F-curve keeps the pose bone's current value. The armature
object's own transform is read the same way (its location / rotation / scale F-curves, under a
static parent). Constraints and drivers are not evaluated.
"""

from __future__ import annotations

import numpy as np

from ..core.rotations import matrix_from_quat
from . import action_io
from .bake_logic import PoseSamples
from .rig_logic import ArmatureRest
from .rotation_modes import channel_count, quat_from_channels, rotation_property


def armature_rest(obj) -> ArmatureRest:
    bones = obj.data.bones
    names = tuple(b.name for b in bones)
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([index[b.parent.name] if b.parent else -1 for b in bones])
    mats = bone_matrices(bones, "matrix_local")
    lengths = np.array([b.length for b in bones])
    modes = tuple(obj.pose.bones[n].rotation_mode for n in names)
    return ArmatureRest(names, parents, mats, lengths, modes)


def rest_shape_of(obj) -> tuple[np.ndarray, np.ndarray]:
    """The rest pose's joint and chain-end positions, for mapping bones by shape."""
    from .rig_logic import rest_shape

    return rest_shape(armature_rest(obj))


def bone_matrices(bones, prop: str) -> np.ndarray:
    """A 4x4 matrix property of every bone or pose bone, [N, 4, 4] float64."""
    mats = np.empty(len(bones) * 16, dtype=np.float32)
    bones.foreach_get(prop, mats)
    # foreach_get gives each 4x4 column-major
    return mats.reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)


def bone_path(name: str, prop: str) -> str:
    """The data path of a pose bone's property (``'location'``) or custom property
    (``'["IK_FK"]'``)."""
    import bpy

    sep = "" if prop.startswith("[") else "."
    return f'pose.bones["{bpy.utils.escape_identifier(name)}"]{sep}{prop}'


def _evaluate(fcs: dict, path: str, width: int, frames: np.ndarray, default) -> np.ndarray:
    out = np.empty((len(frames), width))
    for i in range(width):
        fc = fcs.get((path, i))
        if fc is None:
            out[:, i] = default[i]
        else:
            out[:, i] = [fc.evaluate(f) for f in frames]
    return out


class ActionKeys:
    """The key frames of an action's pose-bone curves, from one pass over them (the panel
    asks on every redraw): per bone, per canonical joint, per control of a control rig."""

    def __init__(self, obj, action, slot):
        self.obj = obj
        self.by_path: dict[str, list[np.ndarray]] = {}
        for (path, _), fc in action_io.curve_map(action, slot).items():
            self.by_path.setdefault(path, []).append(np.round(action_io.key_frames(fc), 3))

    def _frames(self, paths) -> np.ndarray:
        return np.concatenate([np.empty(0)] + [f for p in paths for f in self.by_path.get(p, [])])

    def frames_of(self, name: str, hips: str) -> np.ndarray:
        """Frames holding a key on the bone's rotation (and its location when it is ``hips``)."""
        paths = [bone_path(name, rotation_property(self.obj.pose.bones[name].rotation_mode))]
        if name == hips:
            paths.append(bone_path(name, "location"))
        return self._frames(paths)

    def key_frames(self, bones: list[str], hips: str) -> np.ndarray:
        """Sorted frames holding a key on the rotation of ``bones`` or the location of
        ``hips``."""
        return np.unique(np.concatenate([np.empty(0)] + [self.frames_of(b, hips) for b in bones]))

    def any_pose_key_frames(self) -> np.ndarray:
        """Sorted frames holding a key on any pose-bone channel (a control rig's controls)."""
        return np.unique(self._frames([p for p in self.by_path if p.startswith("pose.bones[")]))

    def keyed_joints(self, bones: dict[str, str], frames: np.ndarray) -> np.ndarray:
        """[K, J] bool: which canonical joints (``bones``: joint -> bone) hold a key at each of
        ``frames`` (a rotation key; the hips also a location key). A joint no bone maps counts
        as set everywhere."""
        from ..core.skeleton import JOINT_NAMES

        frames = np.round(np.asarray(frames, dtype=np.float64), 3)
        out = np.ones((len(frames), len(JOINT_NAMES)), dtype=bool)
        for j, joint in enumerate(JOINT_NAMES):
            if joint in bones:
                out[:, j] = np.isin(frames, self.frames_of(bones[joint], bones.get("Hips", "")))
        return out

    def control_keyed_joints(self, rig, frames: np.ndarray) -> np.ndarray:
        """[K, J] bool for a control rig (``control_logic.ControlRig``): a joint is set at a
        frame where its control holds a rotation key, the hips also where the root control
        holds one (or a location key). A frame with a transform key on any other control (an
        IK target, a pole) sets joints no table here names, so it counts as a full key; custom
        properties (the IK/FK switches) set none."""
        by_control = {joint: rig.controls[bone] for joint, bone in rig.bones.items()}
        frames = np.round(np.asarray(frames, dtype=np.float64), 3)
        out = self.keyed_joints(by_control, frames)
        out[:, 0] |= np.isin(frames, self.frames_of(rig.root_control, rig.root_control))
        known = set(by_control.values()) | {rig.root_control}
        for path in self.by_path:
            bone = path[len('pose.bones["'):].partition('"]')[0] if path.startswith(
                'pose.bones["') else None
            if bone is not None and bone not in known and '"][' not in path:
                out[np.isin(frames, self._frames([path]))] = True
        return out


def object_matrices(obj, fcs: dict, frames: np.ndarray) -> np.ndarray:
    """The armature object's world matrix at each frame [T, 4, 4]."""
    mode = obj.rotation_mode
    rot_prop = rotation_property(mode)
    animated = any(p in ("location", "scale", rot_prop) for p, _ in fcs)
    if not animated:
        return np.broadcast_to(np.array(obj.matrix_world), (len(frames), 4, 4)).copy()
    loc = _evaluate(fcs, "location", 3, frames, obj.location)
    scale = _evaluate(fcs, "scale", 3, frames, obj.scale)
    current = getattr(obj, rot_prop)
    rot = _evaluate(fcs, rot_prop, channel_count(mode), frames, current)
    basis = np.zeros((len(frames), 4, 4))
    basis[:, :3, :3] = matrix_from_quat(quat_from_channels(mode, rot)) * scale[:, None, :]
    basis[:, :3, 3] = loc
    basis[:, 3, 3] = 1.0
    parent = np.array(obj.parent.matrix_world) if obj.parent else np.eye(4)
    return parent @ np.array(obj.matrix_parent_inverse) @ basis


def pose_samples(obj, action, slot, frames: np.ndarray, rest: ArmatureRest,
                 bones: list[int] | None = None, loc_bones: list[int] | None = None
                 ) -> PoseSamples:
    """Pose rotations and locations at ``frames`` from the F-curves of ``action`` (``slot``).
    Only ``bones`` (indices; all when None) are evaluated for rotation and ``loc_bones`` for
    location; the others keep their current pose values."""
    fcs = action_io.curve_map(action, slot)
    frames = np.asarray(frames, dtype=np.float64)
    n, t = len(rest.names), len(frames)
    basis = np.empty((t, n, 4))
    loc = np.empty((t, n, 3))
    rot_set = set(range(n)) if bones is None else set(bones)
    loc_set = set(range(n)) if loc_bones is None else set(loc_bones)
    for j, name in enumerate(rest.names):
        pb = obj.pose.bones[name]
        mode = pb.rotation_mode
        prop = rotation_property(mode)
        current = getattr(pb, prop)
        if j in rot_set:
            values = _evaluate(fcs, bone_path(name, prop), channel_count(mode), frames, current)
        else:
            values = np.broadcast_to(np.array(current), (t, channel_count(mode)))
        basis[:, j] = quat_from_channels(mode, values)
        if j in loc_set:
            loc[:, j] = _evaluate(fcs, bone_path(name, "location"), 3, frames, pb.location)
        else:
            loc[:, j] = np.array(pb.location)
    return PoseSamples(frames, basis, loc, object_matrices(obj, fcs, frames))
