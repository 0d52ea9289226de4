"""View3D > Sidebar > "Physics In-between": keys, mode and assist, rig mapping, policy and
reference (or the kinematic model), output, pushes, report.

Drawing only reads: the key summary and the detected mapping are computed from the action's
key frames and the bone names (cached by names), never by evaluating the scene.
"""

from __future__ import annotations

import json
from functools import lru_cache

import bpy

from ..core import kinematic_model
from . import action_io
from .bake_options import (
    MODE_KINEMATIC,
    MODE_PHYSICS,
    REFERENCE_KINEMATIC,
    KeySpacing,
    spacing_checks,
)
from .mapping_logic import Detection, detect
from .props import mapping_dict, shown_reference
from .report_text import report_lines

CATEGORY = "Physics In-between"


@lru_cache(maxsize=32)
def _detect_cached(names: tuple[str, ...], parents: tuple[int, ...]) -> Detection:
    return detect(names, parents)


def detection(obj) -> Detection:
    bones = obj.data.bones
    index = {b.name: i for i, b in enumerate(bones)}
    names = tuple(b.name for b in bones)
    parents = tuple(index[b.parent.name] if b.parent else -1 for b in bones)
    found = _detect_cached(names, parents)
    if found.missing:  # names leave joints out: the rest pose's shape may find them
        from .rig_read import rest_shape_of

        pos, tip = rest_shape_of(obj)
        found = _detect_shaped_cached(names, parents, pos.tobytes(), tip.tobytes())
    return found


@lru_cache(maxsize=32)
def _detect_shaped_cached(names: tuple[str, ...], parents: tuple[int, ...], pos: bytes,
                          tip: bytes) -> Detection:
    """``detect`` with the rest pose's shape (positions [N, 3] as float64 bytes): the panel
    redraws often, the mapping by shape changes only when the rest pose does."""
    import numpy as np

    return detect(names, parents, shape=(np.frombuffer(pos).reshape(-1, 3),
                                         np.frombuffer(tip).reshape(-1, 3)))


def current_bones(obj) -> dict[str, str]:
    table = mapping_dict(obj.physics_inbetween)
    return table if table else detection(obj).bones


def keys_summary(obj, scene) -> tuple[KeySpacing, list[str], list[str]] | None:
    """Keys on the mapped bones of the action holding the keys, the spacing warnings for the
    chosen mode (and reference) and a line per partial key; None without an action."""
    from .bake import keys_and_joints, slot_for, source_action
    from .control_rig import control_rig, driven_bones
    from .report_text import partial_key_lines

    ad = obj.animation_data
    if ad is None or ad.action is None:
        return None
    settings = obj.physics_inbetween
    source = source_action(obj, settings)
    slot = slot_for(source, getattr(action_io.assigned_slot(obj), "identifier", None))
    bones = {j: b for j, b in current_bones(obj).items() if b in obj.pose.bones}
    driven = bool(driven_bones(obj, bones))
    frames, joint_set = keys_and_joints(obj, source, slot, bones, bones.get("Hips", ""), driven,
                                        control_rig(obj, bones) if driven else None)
    fps = scene.render.fps / scene.render.fps_base
    mode = MODE_KINEMATIC if settings.mode == "KINEMATIC" else MODE_PHYSICS
    info, warnings = spacing_checks(frames, fps, mode, shown_reference(settings),
                                    tuple(settings.policy_key_interval),
                                    trained=settings.policy_mode != "PLANNER")
    partial = [] if joint_set is None else partial_key_lines(frames, joint_set)
    return info, warnings, partial


class _Sub:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = CATEGORY

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "ARMATURE"


class PIB_PT_main(_Sub, bpy.types.Panel):
    bl_label = "Physics In-between"
    bl_idname = "PIB_PT_main"

    @classmethod
    def poll(cls, context):
        return True  # says why nothing can be baked

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        from .bake import why_not_bakeable

        reason = why_not_bakeable(obj)
        if reason and (obj is None or obj.type != "ARMATURE"):
            layout.label(text=reason, icon="INFO")
            return
        settings = obj.physics_inbetween
        if reason:
            layout.label(text=reason, icon="ERROR")
        else:
            box = layout.box()
            try:
                info, warnings, partial = keys_summary(obj, context.scene)
            except ValueError as exc:  # a rig the mapping cannot read
                box.alert = True
                box.label(text=" ".join(str(exc).split()), icon="ERROR")
            else:
                box.label(text=f"{info.count} keys, frames {info.first:g}–{info.last:g}",
                          icon="KEYFRAME")
                box.label(text=f"every {info.mean_interval_s:.2f} s on average")
                for text in partial:  # the other joints follow the keys around it
                    box.label(text=text, icon="DECORATE_KEYFRAME")
                for text in warnings:
                    row = box.row()
                    row.alert = True
                    row.label(text=text, icon="ERROR")
        layout.prop(settings, "mode", expand=True)
        if settings.mode == "PHYSICS" and settings.policy_mode != "PLANNER":
            layout.prop(settings, "assist", slider=True)
        if settings.is_baking:
            layout.progress(factor=settings.progress, type="BAR",
                            text=f"Baking… {100 * settings.progress:.0f}% (Esc cancels)")
        row = layout.row(align=True)
        row.scale_y = 1.4
        row.operator("physics_inbetween.bake", icon="PHYSICS")
        layout.operator("physics_inbetween.revert", icon="LOOP_BACK")


class PIB_PT_mapping(_Sub, bpy.types.Panel):
    bl_label = "Rig Mapping"
    bl_parent_id = "PIB_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        settings = obj.physics_inbetween
        found = detection(obj)
        row = layout.row(align=True)
        row.operator("physics_inbetween.detect_mapping", icon="VIEWZOOM")
        row.operator("physics_inbetween.clear_mapping", text="", icon="X")
        row = layout.row(align=True)
        row.operator("physics_inbetween.load_mapping", text="Load", icon="FILE_FOLDER")
        row.operator("physics_inbetween.save_mapping", text="Save", icon="FILE_TICK")
        if not settings.mapping:
            text = (f"automatic: {found.preset}" if not found.missing
                    else "automatic: no bone for " + ", ".join(found.missing))
            row = layout.row()
            row.alert = bool(found.missing)
            row.label(text=text)
            return
        layout.label(text=f"table ({settings.mapping_preset or 'edited'})")
        col = layout.column(align=True)
        for item in settings.mapping:
            row = col.row(align=True)
            row.alert = not item.bone or item.bone not in obj.data.bones
            row.label(text=item.joint)
            row.prop_search(item, "bone", obj.data, "bones", text="")


class PIB_PT_policy(_Sub, bpy.types.Panel):
    bl_label = "Controller"
    bl_parent_id = "PIB_PT_main"

    def draw(self, context):
        layout = self.layout
        settings = context.active_object.physics_inbetween
        if settings.mode == "KINEMATIC":
            _kinematic_model_field(layout, settings)
            return
        layout.prop(settings, "policy_mode", expand=True)
        if settings.policy_mode == "FILE":
            layout.prop(settings, "policy_path", text="")
        if settings.policy_mode == "PLANNER":
            from ..core.planner import PlannerConfig, estimated_seconds

            layout.prop(settings, "use_guided_plan")
            layout.prop(settings, "budget")
            layout.prop(settings, "use_refine")
            layout.prop(settings, "restarts")
            layout.prop(settings, "fall_restarts")
            plan = estimated_seconds(settings.budget, 10.0, 2 if settings.use_refine else 1)
            guided_samples = PlannerConfig(samples=settings.budget).guided_samples()
            guided = estimated_seconds(guided_samples, 10.0) * settings.use_guided_plan
            layout.label(text=f"about {guided or plan:.0f} s per 10 s of motion (2 cores)",
                         icon="TIME")
            if guided:
                layout.label(text=f"{guided + plan:.0f} s where the guided plan misses its keys")
            if settings.restarts > 1:
                layout.label(text=f"up to {settings.restarts}× where a plan misses its keys")
            if settings.fall_restarts > 0:
                layout.label(text=f"up to {settings.restarts + settings.fall_restarts}× where "
                                  "the plans fall")
        row = layout.row(align=True)
        row.label(text=settings.policy_summary or "not checked yet")
        row.operator("physics_inbetween.check_policy", text="", icon="CHECKMARK")
        layout.prop(settings, "reference")
        if shown_reference(settings) == REFERENCE_KINEMATIC:
            _kinematic_model_field(layout, settings)


def _kinematic_model_field(layout, settings) -> None:
    """The kinematic model file (the preview's model, the learned reference's)."""
    layout.label(text="Kinematic model (empty: the bundled one)")
    layout.prop(settings, "kinematic_path", text="")
    if not settings.kinematic_path and not kinematic_model.DEFAULT_KINEMATIC_FILE.is_file():
        row = layout.row()
        row.alert = True
        row.label(text=f"no bundled model {kinematic_model.DEFAULT_KINEMATIC_FILE.name}: "
                       "choose a file", icon="ERROR")


class PIB_PT_output(_Sub, bpy.types.Panel):
    bl_label = "Output"
    bl_parent_id = "PIB_PT_main"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        settings = obj.physics_inbetween
        if "rig_id" in obj.data:  # a generated Rigify rig
            layout.prop(settings, "onto")
            if settings.onto == "CONTROLS":
                from .control_rig import SECONDS_PER_FRAME

                frames = 10.0 * context.scene.render.fps / context.scene.render.fps_base
                layout.label(text=f"writing the controls: about {SECONDS_PER_FRAME * frames:.0f}"
                                  " s per 10 s of motion", icon="TIME")
        layout.prop(settings, "use_in_place")
        row = layout.row(align=True)
        row.prop(settings, "use_frame_range", text="")
        sub = row.row(align=True)
        sub.active = settings.use_frame_range
        sub.prop(settings, "frame_start")
        sub.prop(settings, "frame_end")
        layout.prop(settings, "seed")


class PIB_PT_pushes(_Sub, bpy.types.Panel):
    bl_label = "Pushes"
    bl_parent_id = "PIB_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        settings = context.active_object.physics_inbetween
        if settings.mode == "KINEMATIC":
            layout.label(text="pushes apply to the physics mode only", icon="INFO")
            layout = layout.column()
            layout.active = False
        layout.operator("physics_inbetween.add_push", icon="ADD",
                        text="Add Push at Current Frame")
        for i, push in enumerate(settings.pushes):
            box = layout.box()
            row = box.row(align=True)
            row.prop(push, "frame")
            row.prop(push, "body", text="")
            op = row.operator("physics_inbetween.remove_push", text="", icon="X")
            op.index = i
            box.row(align=True).prop(push, "direction", text="")
            row = box.row(align=True)
            row.prop(push, "strength_n")
            row.prop(push, "duration_s")
        layout.prop(settings, "use_random_pushes")
        col = layout.column(align=True)
        col.active = settings.use_random_pushes
        col.prop(settings, "random_push_rate")
        col.prop(settings, "random_push_strength")
        col.prop(settings, "random_push_seed")


class PIB_PT_report(_Sub, bpy.types.Panel):
    bl_label = "Last Bake"
    bl_parent_id = "PIB_PT_main"

    @classmethod
    def poll(cls, context):
        return _Sub.poll(context) and bool(context.active_object.physics_inbetween.report_json)

    def draw(self, context):
        layout = self.layout
        rep = json.loads(context.active_object.physics_inbetween.report_json)
        region = getattr(context, "region", None)
        width = int(region.width / 7) if region is not None and region.width else 60
        col = layout.column(align=True)
        for line in report_lines(rep, width):
            row = col.row()
            row.alert = line.alert
            row.label(text=line.text, icon=line.icon)


CLASSES = (PIB_PT_main, PIB_PT_mapping, PIB_PT_policy, PIB_PT_output, PIB_PT_pushes,
           PIB_PT_report)
