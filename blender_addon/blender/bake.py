"""One bake, shared by the operator (UI and headless) and the batch script.

``bake_steps`` is a generator: it reads the armature (changing nothing), runs the engine while
yielding progress fractions, and only then writes, so stopping it early (a cancel) or any error
before the end leaves the scene exactly as it was. Default: a new action ``<action>_physics``
(``<action>_kinematic`` for the kinematic preview), a copy of the original with the mapped
channels replaced by one key per frame, assigned to the armature; the original action is not
touched. In place: the assigned action is overwritten and a copy ``<action>_keys`` keeps the
keys. Either way "revert" reassigns the action holding them. Both modes share the reading,
the rig mapping and the writing; only the motion between the keys differs. A physics bake's
dense reference (the keys' slerp or the kinematic model's motion) is built from the very keys
the engine gets.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ..core.defaults import CONTROL_HZ
from ..core.errors import UserError
from . import action_io
from .bake_logic import (
    keyframes_from_samples,
    map_rig,
    out_frames,
    pose_from_canonical,
    resolve_bones,
)
from .bake_options import (
    MODE_KINEMATIC,
    ONTO_CONTROLS,
    OUTPUT_SUFFIX,
    BakeOptions,
    keys_in_range,
    load_kinematic_model,
    physics_request,
)
from .control_rig import (
    control_rig,
    control_writes,
    driven_bones,
    evaluated_samples,
)  # fmt: skip
from .report_text import kinematic_summary, partial_key_lines, physics_summary
from .rig_read import ActionKeys, armature_rest, bone_path, pose_samples
from .rotation_modes import channels_from_quat, rotation_property


class BakeError(UserError):
    """Bad input for a bake; the message is for the user."""


def user_errors() -> tuple[type[BaseException], ...]:
    """Exceptions reported to the user with nothing changed: bad input (``UserError``), a
    simulation that blew up, a cancel. Anything else is a bug and keeps its traceback."""
    from ..core.engine import Cancelled
    from ..core.sim import SimulationBlowUp

    return (UserError, SimulationBlowUp, Cancelled)


def why_not_bakeable(obj) -> str | None:
    """None when ``obj`` can be baked, else the reason (also the operators' poll message)."""
    if obj is None:
        return "no active object: select an armature"
    if obj.type != "ARMATURE":
        return f"{obj.name} is a {obj.type.lower()}, not an armature"
    ad = obj.animation_data
    if ad is None or ad.action is None:
        return f"armature {obj.name} has no action to take keys from"
    return None


@dataclass
class BakeResult:
    action: str
    frames: int
    channels: int
    summary: dict
    timings_s: dict
    """Seconds spent reading (keys, mapping, controller), simulating and writing."""
    frame_numbers: np.ndarray
    """Shape [T]: the frames written."""
    root_pos_m: np.ndarray
    """Shape [T, 3]: the canonical motion written (root), for checks and demos."""
    local_quat_wxyz: np.ndarray
    """Shape [T, J, 4]: the canonical motion written (joint rotations)."""


def source_action(obj, settings):
    """The action holding the keys: the assigned one, or the original behind a bake's result."""
    action = obj.animation_data.action
    if settings is not None and settings.baked_action == action and settings.source_action:
        return settings.source_action
    return action


def slot_for(action, identifier):
    if not action_io.SLOTTED or identifier is None:
        return None
    return next((s for s in action.slots if s.identifier == identifier), None) or (
        action.slots[0] if len(action.slots) else None)


def bake_steps(scene, obj, options: BakeOptions) -> Iterator[float | BakeResult]:
    """Yield progress in [0, 1], then a ``BakeResult``; raises the errors of ``user_errors``."""
    reason = why_not_bakeable(obj)
    if reason:
        raise BakeError(reason)
    options.check()
    t0 = time.perf_counter()
    settings = getattr(obj, "physics_inbetween", None)
    source = source_action(obj, settings)
    ident = getattr(action_io.assigned_slot(obj), "identifier", None)
    src_slot, rest = slot_for(source, ident), armature_rest(obj)
    preset, bones = resolve_bones(rest, options.bones, options.rig)
    hips = bones["Hips"]
    if obj.data.bones[hips].use_connect:
        raise BakeError(f"hips bone {hips!r} is connected to its parent, so it cannot carry "
                        "the root motion; disconnect it")
    fps = scene.render.fps / scene.render.fps_base
    driven = bool(driven_bones(obj, bones))
    rig_controls = control_rig(obj, bones) if driven else None
    controls = rig_controls if options.onto == ONTO_CONTROLS else None
    if driven and options.onto == ONTO_CONTROLS and controls is None:
        raise BakeError(f"constraints drive the mapped bones of {obj.name} (a control rig) "
                        "whose controls are unknown here; bake onto the deform bones instead")
    if controls is not None:
        bones, hips = dict(controls.bones), controls.bones["Hips"]
    frames, samples, joint_set = _read_keys(scene, obj, source, src_slot, rest, bones, hips,
                                            driven, options.frame_range, rig_controls)
    mapped = map_rig(rest, samples, bones, preset, scene.unit_settings.scale_length)
    keys = keyframes_from_samples(mapped, samples, fps, joint_set)
    t_read = time.perf_counter() - t0
    result, summary, policy = yield from _motion(options, keys, frames, fps,
                                                 mapped.rig_map.axes_quat_wxyz)
    t_sim = time.perf_counter() - t0 - t_read
    out = out_frames(frames[0], frames[-1])
    root, rot = result.clip.sample((out - frames[0]) / fps)
    mapped_idx = mapped.mapped_bones()
    unmapped = [j for j in range(len(rest.names)) if j not in set(mapped_idx)]
    hips_chain = _ancestors(rest.parents, mapped.hips_bone)
    keep = (evaluated_samples(scene, obj, source, src_slot, out, rest) if driven else
            pose_samples(obj, source, src_slot, out, rest, bones=unmapped, loc_bones=hips_chain))
    basis, hips_loc = pose_from_canonical(mapped, root, rot, keep)
    if not (np.all(np.isfinite(basis)) and np.all(np.isfinite(hips_loc))):
        raise BakeError("the simulated motion has non-finite values; nothing was written")
    t_w = time.perf_counter()
    if controls is not None:
        writes = control_writes(scene, obj, source, src_slot, controls, mapped, keep, out,
                                basis, hips_loc)
    else:
        writes = _bone_writes(rest, mapped_idx, mapped.hips_bone, basis, hips_loc)
    name, channels = _write(obj, settings, source, ident, options, out, writes)
    t_write = time.perf_counter() - t_w
    summary.update(action=name, preset=mapped.rig_map.preset, policy=policy,
                   first_frame=float(out[0]), last_frame=float(out[-1]),
                   written_onto=_written_onto(controls, driven))
    if settings is not None:
        settings.report_json = json.dumps(summary)
    yield BakeResult(name, len(out), channels, summary,
                     {"read_s": t_read, "simulate_s": t_sim, "write_s": t_write,
                      "total_s": time.perf_counter() - t0}, out, root, rot)


def keys_and_joints(obj, source, slot, bones, hips, driven, controls=None, frame_range=None
                    ) -> tuple[np.ndarray, np.ndarray | None]:
    """The key frames (in ``frame_range``) and which joints each sets [K, J], as a bake reads
    them: a plain rig's on its mapped ``bones``; a control rig's (``driven``) on its controls,
    each frame setting the joints of the ``controls`` keyed there (None: unknown controls)."""
    keys = ActionKeys(obj, source, slot)
    if driven:
        frames = keys_in_range(keys.any_pose_key_frames(), frame_range)
        return frames, None if controls is None else keys.control_keyed_joints(controls, frames)
    frames = keys_in_range(keys.key_frames(list(bones.values()), hips), frame_range)
    return frames, keys.keyed_joints(bones, frames)


def _read_keys(scene, obj, source, src_slot, rest, bones, hips, driven, frame_range,
               controls=None):
    """The key frames (at least two), the rig's pose at them and which joints each sets
    (``keys_and_joints``)."""
    frames, joint_set = keys_and_joints(obj, source, src_slot, bones, hips, driven, controls,
                                        frame_range)
    if len(frames) < 2:
        raise BakeError(f"need at least 2 keys on the mapped bones of {obj.name} "
                        f"(action {source.name}), found {len(frames)}"
                        + (f" at frame {frames[0]:g}" if len(frames) else ""))
    samples = evaluated_samples(scene, obj, source, src_slot, frames, rest) if driven else \
        pose_samples(obj, source, src_slot, frames, rest)
    return frames, samples, joint_set


def _written_onto(controls, driven: bool) -> str:
    if controls is not None:
        return f"{controls.kind} controls"
    return "deform bones (their constraints override these keys)" if driven else "mapped bones"


def _motion(options: BakeOptions, keys, frames: np.ndarray, fps: float, axes_quat_wxyz):
    """The motion between the keys (the kinematic preview, or a physics run yielding its
    progress); returns (result with ``clip``, report summary, controller name)."""
    partial = partial_key_lines(frames, keys.joint_set) if keys.partial else []
    if options.mode == MODE_KINEMATIC:
        model = load_kinematic_model(options.kinematic_model)
        result = model.inbetween(keys, out_fps=float(CONTROL_HZ), lock_feet=True)
        summary = kinematic_summary(model.name, result.model_time_s, result.warnings, frames)
        return result, summary | {"partial_keys": partial}, model.name
    result = yield from _simulate(physics_request(options, keys, frames, fps, axes_quat_wxyz))
    rep = result.report.to_dict()
    summary = physics_summary(rep, float(frames[0]), fps, rep["reference"], rep["observation"],
                              rep["warnings"])
    return result, summary | {"partial_keys": partial}, rep["policy"]


def _simulate(request):
    """Run the request, yielding its progress (to 0.95: writing is the rest); returns the
    ``InbetweenResult``."""
    from ..core.engine import InbetweenResult
    from ..core.request import run

    for item in run(request):
        if isinstance(item, InbetweenResult):
            return item
        yield 0.95 * float(item)
    raise RuntimeError("engine ended without a result")  # unreachable: it yields one


def _ancestors(parents: np.ndarray, j: int) -> list[int]:
    out = []
    while parents[j] >= 0:
        j = int(parents[j])
        out.append(j)
    return out


def _bone_writes(rest, mapped_idx, hips, basis, hips_loc) -> list[tuple[str, str, np.ndarray]]:
    """(data path, group, values [T, k]) for the mapped bones' rotations and the hips' location."""
    writes = []
    for j in mapped_idx:
        name, mode = rest.names[j], rest.rotation_modes[j]
        writes.append((bone_path(name, rotation_property(mode)), name,
                       channels_from_quat(mode, basis[:, j])))
    writes.append((bone_path(rest.names[hips], "location"), rest.names[hips], hips_loc))
    return writes


def _write(obj, settings, source, ident, options: BakeOptions, out,
           writes: list[tuple[str, str, np.ndarray]]) -> tuple[str, int]:
    """Write the dense channels; on any failure undo what was written here and re-raise."""
    assigned = obj.animation_data.action
    old_baked = settings.baked_action if settings is not None else None
    suffix = OUTPUT_SUFFIX[options.mode]
    created = None
    try:
        if options.in_place:
            target = assigned
            if source is assigned:  # keep the keys in a copy for "revert"
                source = created = action_io.copy_action(assigned, f"{assigned.name}_keys")
        else:
            target = created = action_io.copy_action(source, source.name + suffix)
        writer = action_io.CurveWriter(target, slot_for(target, ident))
        channels = 0
        for path, group, values in writes:
            writer.write(path, group, out, values)
            channels += values.shape[1]
        action_io.assign(obj, target, ident)
    except Exception:
        import bpy

        if options.in_place and created is not None:
            # the assigned action may be half written: the backup holds its keys, so it takes
            # the assigned action's place, users and name
            name = assigned.name
            action_io.assign(obj, created, ident)
            assigned.user_remap(created)
            bpy.data.actions.remove(assigned)
            created.name = name
        elif created is not None:
            action_io.assign(obj, assigned, ident)
            bpy.data.actions.remove(created)
        raise
    if (not options.in_place and old_baked is not None and old_baked != source
            and old_baked != target and old_baked.name == source.name + suffix):
        import bpy

        bpy.data.actions.remove(old_baked)  # a re-bake replaces the previous result
        target.name = source.name + suffix
    if settings is not None:
        settings.source_action = source
        settings.baked_action = target
    return target.name, channels


def bake(scene, obj, options: BakeOptions, progress=None, cancel=None) -> BakeResult:
    """Run ``bake_steps`` to the end; ``cancel()`` returning True stops it (nothing written)."""
    from ..core.engine import Cancelled

    steps = bake_steps(scene, obj, options)
    try:
        for item in steps:
            if isinstance(item, BakeResult):
                return item
            if progress is not None:
                progress(item)
            if cancel is not None and cancel():
                raise Cancelled("bake cancelled; nothing was changed")
    finally:
        steps.close()
    raise RuntimeError("bake ended without a result")
