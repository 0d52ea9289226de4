"""Control rigs in Blender: read keys from the evaluated rig, write a result onto its controls.

Evaluating means moving the scene to each frame with the keys' action assigned; both the frame
and the assignment are restored afterwards, so the user's scene is as it was. The maths is in
``control_logic``.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from ..core.errors import UserError
from ..core.rotations import matrix_from_quat, quat_from_matrix
from . import action_io
from .bake_logic import PoseSamples
from .control_logic import (
    FK_SWITCH_PROPERTY,
    ControlRig,
    basis_from_pose_matrices,
    corrected_control,
    rigify_controls,
    rotation_errors_deg,
)  # fmt: skip
from .rig_logic import ArmatureRest, armature_globals
from .rig_read import bone_matrices, bone_path, object_matrices
from .rotation_modes import channels_from_quat, rotation_property

SOLVE_PASSES = 6
SOLVE_TOLERANCE_DEG = 1e-3
SOLVE_TOLERANCE_POS = 1e-5  # rig units
CONTROL_TOLERANCE_DEG = 0.1
CONTROL_TOLERANCE_M = 1e-3
"""How far a control rig's bones may end from the motion written onto its controls."""
SECONDS_PER_FRAME = 0.12
"""Writing onto Rigify's human rig controls, per output frame (``scripts/bench_control_rig.py``
on 2 cores): the panel's estimate."""


class ControlRigError(UserError):
    """A control rig that cannot carry the motion; nothing is written."""


def driven_bones(obj, bones: dict[str, str]) -> list[str]:
    """The mapped bones that constraints drive (a control rig's deform bones)."""
    return [b for b in bones.values() if len(obj.pose.bones[b].constraints)]


def control_rig(obj, bones: dict[str, str]) -> ControlRig | None:
    """The rig's controls when its mapped bones are constraint-driven and it is a rig whose
    controls are known (Rigify); None for a plain armature."""
    if not driven_bones(obj, bones):
        return None
    return rigify_controls(tuple(b.name for b in obj.data.bones), bones)


def _pose_matrices(obj) -> np.ndarray:
    return bone_matrices(obj.pose.bones, "matrix")


@contextmanager
def _evaluating(scene, obj, action, slot):
    """Assign ``action`` for the duration; put the frame, the action and the pose back."""
    ad = obj.animation_data
    old_action = ad.action
    old_slot = getattr(action_io.assigned_slot(obj), "identifier", None)
    frame = (scene.frame_current, scene.frame_subframe)
    # numbers only: the switches set here are numbers (groups such as rigify_parameters
    # cannot be assigned back on Blender 4.2)
    pose = {pb.name: (pb.matrix_basis.copy(), {k: v for k, v in pb.items()
                                               if isinstance(v, (int, float))})
            for pb in obj.pose.bones}
    try:
        action_io.assign(obj, action, getattr(slot, "identifier", None))
        yield
    finally:
        action_io.assign(obj, old_action, old_slot)
        for pb in obj.pose.bones:
            basis, props = pose[pb.name]
            pb.matrix_basis = basis
            for k, v in props.items():
                pb[k] = v
        scene.frame_set(frame[0], subframe=frame[1])


def _frame_set(scene, f: float) -> None:
    whole = int(np.floor(f))
    scene.frame_set(whole, subframe=float(f - whole))


def evaluated_samples(scene, obj, action, slot, frames: np.ndarray, rest: ArmatureRest
                      ) -> PoseSamples:
    """The rig's pose at ``frames`` as its constraints evaluate it, as plain pose samples."""
    frames = np.asarray(frames, dtype=np.float64)
    mats = np.empty((len(frames), len(rest.names), 4, 4))
    with _evaluating(scene, obj, action, slot):
        for i, f in enumerate(frames):
            _frame_set(scene, f)
            mats[i] = _pose_matrices(obj)
    basis, loc = basis_from_pose_matrices(rest, mats)
    return PoseSamples(frames, basis, loc,
                       object_matrices(obj, action_io.curve_map(action, slot), frames))


def _follows_rigidly(pb) -> bool:
    """Whether the bone turns and moves exactly with its parent: no constraints and rotation
    inherited (the scale modes differ only for scaled parents; the solver scales nothing)."""
    return not len(pb.constraints) and pb.bone.use_inherit_rotation


def _stages(pairs, grouped: bool = True) -> tuple[list[list], dict]:
    """Controls grouped so each group is set with one evaluation: a control whose parent chain
    up to a solved control is plain parenting joins that control's group (it is set relative
    to the ancestor's old matrix, see ``_turned_controls``); one that hangs on its ancestor
    through constrained bones comes a group later, once the ancestor is evaluated.
    ``grouped=False``: every control a group after its ancestor (one evaluation per level of
    the controls' hierarchy, for comparison)."""
    solved = {pb.name: pb for _, pb in pairs}
    ancestor, stage = {}, {}

    def stage_of(pb) -> int:
        if pb.name in stage:
            return stage[pb.name]
        up, rigid = pb.parent, grouped and _follows_rigidly(pb)
        while up is not None and up.name not in solved:
            rigid = rigid and _follows_rigidly(up)
            up = up.parent
        ancestor[pb.name] = up.name if up is not None and rigid else None
        stage[pb.name] = 0 if up is None else stage_of(up) + (0 if rigid else 1)
        return stage[pb.name]

    groups: dict[int, list] = {}
    for j, pb in pairs:
        groups.setdefault(stage_of(pb), []).append((j, pb))
    return [groups[k] for k in sorted(groups)], ancestor


def _turned_controls(group, ancestor: dict, target_mats: dict, i: int, pose: np.ndarray) -> None:
    """A group's controls turned by what their target bones miss, at once: a control's new
    matrix is given relative to its ancestor's old one (Blender sets ``matrix`` against the
    last evaluated parent), so a child that moves with its ancestor is not turned twice."""
    old = {pb.name: np.array(pb.matrix) for _, pb in group}
    new = {pb.name: corrected_control(target_mats[j][i][:3, :3], pose[j], old[pb.name])
           for j, pb in group}
    for _, pb in group:
        m = new[pb.name]
        anc = ancestor[pb.name]
        if anc is not None:  # undo the ancestor's move: the child follows it in the update
            m = old[anc] @ np.linalg.solve(new[anc], m)
        pb.matrix = _matrix(m)


def solve_controls(scene, obj, action, slot, rig: ControlRig, rest: ArmatureRest,
                   target_mats: dict, hips: int, frames: np.ndarray, grouped: bool = True
                   ) -> tuple[dict[str, np.ndarray], float, float]:
    """Control poses that make the rig's target bones (``rig.bones``) take ``target_mats``
    ({bone index: [T, 4, 4]} armature space), frame by frame from the action's pose there.
    Each pass turns the controls by what their target bones miss, a group at a time (one
    evaluation each, see ``_stages``), the root control moved onto the hips' target with the
    last group; passes repeat until both hold.

    Returns ({control: its matrix_basis [T, 4, 4]}, the worst rotation error left (degrees),
    the worst hips offset left (rig units)). Every other control takes ``action``'s value at
    each of ``frames``; limbs are switched to FK; pose, frame and action are restored after."""
    index = {n: i for i, n in enumerate(rest.names)}
    pairs = [(index[b], obj.pose.bones[c]) for b, c in rig.controls.items()]
    stages, ancestor = _stages(pairs, grouped)
    js = [j for j, _ in pairs]
    root = obj.pose.bones[rig.root_control]
    controls = [pb for _, pb in pairs] + [root]
    t = len(next(iter(target_mats.values())))
    out = {pb.name: np.empty((t, 4, 4)) for pb in controls}
    worst_deg, worst_pos = 0.0, 0.0
    ident = getattr(slot, "identifier", None)
    with _evaluating(scene, obj, action, slot):
        for i in range(t):
            # the action's own values at this frame for every control not solved for (they
            # stay keyed in the result), then the controls hold what is set below
            action_io.assign(obj, action, ident)
            _frame_set(scene, frames[i])
            obj.animation_data.action = None
            if _switched_to_fk(obj, rig.fk_switches):
                _update(scene, obj)
            pose = _pose_matrices(obj)
            for _ in range(SOLVE_PASSES):
                for n, group in enumerate(stages):
                    _turned_controls(group, ancestor, target_mats, i, pose)
                    if n == len(stages) - 1:  # the last group moves no hips: one evaluation
                        _moved_onto(root, target_mats[hips][i][:3, 3] - pose[hips, :3, 3])
                    _update(scene, obj)
                    pose = _pose_matrices(obj)
                err = float(rotation_errors_deg(pose[js], np.stack([target_mats[j][i]
                                                                     for j in js])).max())
                miss = target_mats[hips][i][:3, 3] - pose[hips, :3, 3]
                if err < SOLVE_TOLERANCE_DEG and np.abs(miss).max() < SOLVE_TOLERANCE_POS:
                    break
            worst_deg, worst_pos = max(worst_deg, err), max(worst_pos, float(np.abs(miss).max()))
            for pb in controls:
                out[pb.name][i] = np.array(pb.matrix_basis)
    return out, worst_deg, worst_pos


def control_writes(scene, obj, action, slot, controls, mapped, keep, out, basis, hips_loc,
                   grouped: bool = True) -> list[tuple[str, str, np.ndarray]]:
    """(data path, group, values [T, k]) for a control rig's controls that make its target
    bones take the motion ``basis``/``hips_loc`` (``bake_logic.pose_from_canonical``) at
    ``out`` frames: the FK controls' rotations, the root control's location, the limbs
    switched to FK (``grouped``: see ``_stages``). Raises ``ControlRigError`` when the controls
    cannot reach it."""
    loc = np.array(keep.loc, copy=True)
    loc[:, mapped.hips_bone] = hips_loc
    rot, pos = armature_globals(mapped.src, basis, loc)
    targets = {}
    for j in mapped.mapped_bones():
        m = np.zeros((len(out), 4, 4))
        m[:, :3, :3], m[:, :3, 3], m[:, 3, 3] = matrix_from_quat(rot[:, j]), pos[:, j], 1.0
        targets[j] = m
    solved, err_deg, err_pos = solve_controls(scene, obj, action, slot, controls, mapped.rest,
                                              targets, mapped.hips_bone, out, grouped)
    err_m = err_pos * mapped.src.unit_scale_m
    if err_deg > CONTROL_TOLERANCE_DEG or err_m > CONTROL_TOLERANCE_M:
        raise ControlRigError(f"the {controls.kind} controls of {obj.name} cannot reproduce the "
                              f"motion (off by {err_deg:.2g}° / {err_m * 1000:.2g} mm); nothing "
                              "was written: bake onto the deform bones instead")
    writes = []
    for name, mats in solved.items():
        mode = obj.pose.bones[name].rotation_mode
        q = quat_from_matrix(mats[:, :3, :3])
        writes.append((bone_path(name, rotation_property(mode)), name, channels_from_quat(mode, q)))
        if name == controls.root_control:
            writes.append((bone_path(name, "location"), name, mats[:, :3, 3]))
    for name in controls.fk_switches:
        writes.append((bone_path(name, f'["{FK_SWITCH_PROPERTY}"]'), name,
                       np.ones((len(out), 1))))
    return writes


def _switched_to_fk(obj, switches) -> bool:
    """Set the limbs' IK/FK switches to FK; whether any was not already."""
    changed = False
    for name in switches:
        pb = obj.pose.bones[name]
        changed |= pb.get(FK_SWITCH_PROPERTY) != 1.0
        pb[FK_SWITCH_PROPERTY] = 1.0
    return changed


def _moved_onto(pb, offset: np.ndarray) -> None:
    """``pb`` moved by ``offset`` (armature space)."""
    m = np.array(pb.matrix)
    m[:3, 3] += offset
    pb.matrix = _matrix(m)


def _update(scene, obj) -> None:
    """Evaluate the rig after pose or custom-property changes (drivers included)."""
    import bpy

    obj.update_tag()
    if bpy.context.scene == scene:
        bpy.context.view_layer.update()
    else:
        scene.frame_set(scene.frame_current)


def _matrix(m: np.ndarray):
    from mathutils import Matrix

    return Matrix(m.tolist())
