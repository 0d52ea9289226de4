"""Where an action's F-curves live in each Blender version, and the fast way to fill them.

4.2/4.3: ``action.fcurves`` (legacy). 4.4/4.5: layered actions with slots, F-curves in the
channelbag of the slot (``fcurves.new`` has no ``group_name``; groups are set afterwards).
5.x: channelbag only. In 4.4+ ``AnimData.action_slot`` must be set when an action is assigned.
Dense keys go in through ``keyframe_points.add`` + ``foreach_set`` (tens of milliseconds for a
10 s clip), never ``keyframe_insert`` per key.
"""

from __future__ import annotations

import bpy
import numpy as np

SLOTTED = bpy.app.version >= (4, 4, 0)
GROUP_NAME_IN_NEW = bpy.app.version >= (5, 0, 0)


def assigned_slot(obj):
    ad = obj.animation_data
    return getattr(ad, "action_slot", None) if ad is not None else None


def curves(action, slot=None):
    """The F-curve collection of ``action`` for ``slot`` (4.4+), or None when it has none."""
    if not SLOTTED:
        return action.fcurves
    from bpy_extras import anim_utils

    if slot is None:
        return None
    bag = anim_utils.action_get_channelbag_for_slot(action, slot)
    return bag.fcurves if bag is not None else None


def _channelbag(action, slot):
    from bpy_extras import anim_utils

    if hasattr(anim_utils, "action_ensure_channelbag_for_slot"):
        return anim_utils.action_ensure_channelbag_for_slot(action, slot)
    layer = action.layers[0] if len(action.layers) else action.layers.new("Layer")
    strip = layer.strips[0] if len(layer.strips) else layer.strips.new(type="KEYFRAME")
    return strip.channelbag(slot, ensure=True)


def curve_map(action, slot=None) -> dict[tuple[str, int], object]:
    """{(data_path, array_index): F-curve}."""
    fcs = curves(action, slot)
    return {} if fcs is None else {(fc.data_path, fc.array_index): fc for fc in fcs}


class CurveWriter:
    """Finds or creates F-curves of one action/slot and writes dense keys into them."""

    def __init__(self, action, slot=None):
        self.action = action
        if SLOTTED:
            self._bag = _channelbag(action, slot)
            self._fcurves = self._bag.fcurves
        else:
            self._bag = None
            self._fcurves = action.fcurves
        self._existing = {(fc.data_path, fc.array_index): fc for fc in self._fcurves}

    def _group(self, name: str):
        groups = self._bag.groups if self._bag is not None else self.action.groups
        return groups.get(name) or groups.new(name)

    def fcurve(self, data_path: str, index: int, group: str):
        fc = self._existing.get((data_path, index))
        if fc is not None:
            return fc
        if not SLOTTED:
            fc = self._fcurves.new(data_path, index=index, action_group=group)
        elif GROUP_NAME_IN_NEW:
            fc = self._fcurves.new(data_path, index=index, group_name=group)
        else:
            fc = self._fcurves.new(data_path, index=index)
            fc.group = self._group(group)
        self._existing[(data_path, index)] = fc
        return fc

    def write(self, data_path: str, group: str, frames: np.ndarray, values: np.ndarray) -> None:
        """Replace the keys of ``data_path``[i] by ``values[:, i]`` at ``frames`` (linear)."""
        frames = np.asarray(frames, dtype=np.float32)
        n = len(frames)
        co = np.empty(2 * n, dtype=np.float32)
        co[0::2] = frames
        linear = np.full(n, _LINEAR, dtype=np.int32)
        for i in range(values.shape[1]):
            fc = self.fcurve(data_path, i, group)
            fc.keyframe_points.clear()
            fc.keyframe_points.add(n)
            co[1::2] = values[:, i]
            fc.keyframe_points.foreach_set("co", co)
            fc.keyframe_points.foreach_set("interpolation", linear)
            fc.update()


_LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


def key_frames(fc) -> np.ndarray:
    """Frames of an F-curve's keys."""
    n = len(fc.keyframe_points)
    co = np.empty(2 * n, dtype=np.float32)
    fc.keyframe_points.foreach_get("co", co)
    return co[0::2].astype(np.float64)


def copy_action(action, name: str):
    new = action.copy()
    new.name = name
    return new


def assign(obj, action, slot_identifier: str | None = None) -> None:
    """Assign ``action`` (4.4+: and its slot of that identifier, else the first one)."""
    if obj.animation_data is None:
        obj.animation_data_create()
    ad = obj.animation_data
    ad.action = action
    if SLOTTED and action is not None and len(action.slots):
        slot = next((s for s in action.slots if s.identifier == slot_identifier), None)
        ad.action_slot = slot or action.slots[0]


def snapshot(action, slot=None) -> dict:
    """Everything an F-curve holds, for "unchanged" checks: {(path, index): arrays}."""
    out = {}
    for key, fc in sorted(curve_map(action, slot).items()):
        n = len(fc.keyframe_points)
        arrays = {}
        for prop, width in (("co", 2), ("handle_left", 2), ("handle_right", 2),
                            ("interpolation", 1)):
            buf = np.empty(n * width, dtype=np.float32 if width == 2 else np.int32)
            fc.keyframe_points.foreach_get(prop, buf)
            arrays[prop] = buf.tobytes()
        out[key] = (arrays, fc.extrapolation, fc.mute, len(fc.modifiers))
    return out
