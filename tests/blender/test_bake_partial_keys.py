"""Partial keys in Blender: a frame keyed on some bones only sets those joints; the others
follow the keys that do set them, and the panel says which key sets what."""

from __future__ import annotations

import bpy
import numpy as np
from layout_stub import draw
from rigs import TINY_KINEMATIC, bandai_rig, curves_of

from blender_addon.blender import panel
from blender_addon.blender.bake import bake
from blender_addon.blender.bake_options import BakeOptions
from blender_addon.blender.rotation_modes import rotation_property

FEET = ("Foot_L", "Foot_R")  # the Bandai rig's own bone names are the canonical ones


def _key_at(obj, frame: int, bones, turn_rad: float = 0.0, pose_of=None) -> None:
    """Key ``bones``' rotations at ``frame`` as they evaluate there (or as ``pose_of``'s do),
    turned by ``turn_rad``."""
    bpy.context.scene.frame_set(frame)
    for name in bones:
        pb = obj.pose.bones[name]
        prop = rotation_property(pb.rotation_mode)
        if pose_of is not None:
            setattr(pb, prop, getattr(pose_of.pose.bones[name], prop))
        if turn_rad:
            value = getattr(pb, prop)
            value[0] += turn_rad
        pb.keyframe_insert(prop, frame=frame)


def _baked_at(obj, bone: str, frame: float) -> np.ndarray:
    pb = obj.pose.bones[bone]
    path = f'pose.bones["{bone}"].{rotation_property(pb.rotation_mode)}'
    fcs = sorted((fc for fc in curves_of(obj) if fc.data_path == path),
                 key=lambda fc: fc.array_index)
    return np.array([fc.evaluate(frame) for fc in fcs])


def _bake(obj) -> dict:
    options = BakeOptions(mode="kinematic", kinematic_model=str(TINY_KINEMATIC),
                          frame_range=(1.0, 91.0))
    return bake(bpy.context.scene, obj, options).summary


def test_a_key_on_the_feet_only_sets_the_feet_and_the_rest_follow_the_keys_around_it():
    partial = bandai_rig(30)
    _key_at(partial, 46, FEET, 0.3)
    assert "frame 46 keys Foot_L, Foot_R only" in draw(panel.PIB_PT_main).texts()
    keyed = {b: _baked_at(partial, b, 46) for b in FEET}  # the source action, before the bake
    summary = _bake(partial)
    assert summary["partial_keys"] == ["frame 46 keys Foot_L, Foot_R only"]
    # the same key made full: every other bone keyed at 46 with the mocap's pose there
    mocap = bandai_rig(1)
    full = bandai_rig(30)
    _key_at(full, 46, FEET, 0.3)
    _key_at(full, 46, [b.name for b in full.pose.bones if b.name not in FEET], pose_of=mocap)
    assert _bake(full)["partial_keys"] == []
    for b in FEET:  # what the key sets is met exactly, as a full key's is
        np.testing.assert_allclose(_baked_at(partial, b, 46), keyed[b], atol=1e-4)
        np.testing.assert_allclose(_baked_at(full, b, 46), keyed[b], atol=1e-4)
    # the knee is not keyed at 46: it follows the keys at 31 and 61, not the mocap's walk
    knee = np.abs(_baked_at(partial, "LowerLeg_L", 46) - _baked_at(full, "LowerLeg_L", 46))
    assert knee.max() > 0.05
