"""Small operators around a bake: rig mapping (detect, clear, save / load presets), pushes,
revert to the original action, and checking a policy file. All undoable and headless-safe."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import IntProperty, StringProperty

from ..core.skeleton import JOINT_NAMES
from . import action_io
from .mapping_logic import absent_bones, detect, preset_from_json, preset_to_json
from .ops_bake import one_line
from .props import mapping_dict
from .rig_read import rest_shape_of


def _armature(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == "ARMATURE" else None


class _ArmatureOperator(bpy.types.Operator):
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if _armature(context) is None:
            cls.poll_message_set("select an armature")
            return False
        return True


def fill_mapping(settings, bones: dict[str, str], preset: str) -> None:
    settings.mapping.clear()
    for joint in JOINT_NAMES:
        item = settings.mapping.add()
        item.joint, item.bone = joint, bones.get(joint, "")
    settings.mapping_preset = preset


class PIB_OT_detect_mapping(_ArmatureOperator):
    """Find the bone of every canonical joint (a preset, else by names and hierarchy)"""

    bl_idname = "physics_inbetween.detect_mapping"
    bl_label = "Detect Mapping"

    def execute(self, context):
        obj = _armature(context)
        bones = obj.data.bones
        index = {b.name: i for i, b in enumerate(bones)}
        parents = [index[b.parent.name] if b.parent else -1 for b in bones]
        found = detect([b.name for b in bones], parents, shape=rest_shape_of(obj))
        fill_mapping(obj.physics_inbetween, found.bones, found.preset)
        if found.missing:
            self.report({"WARNING"}, "no bone found for: " + ", ".join(found.missing))
        else:
            self.report({"INFO"}, f"mapped all {len(JOINT_NAMES)} joints ({found.preset})")
        return {"FINISHED"}


class PIB_OT_clear_mapping(_ArmatureOperator):
    """Forget the mapping table: the bake detects the mapping itself"""

    bl_idname = "physics_inbetween.clear_mapping"
    bl_label = "Automatic Mapping"

    def execute(self, context):
        settings = _armature(context).physics_inbetween
        settings.mapping.clear()
        settings.mapping_preset = ""
        return {"FINISHED"}


def presets_dir() -> Path:
    """Where mapping presets are kept (the extension's user folder when installed as one)."""
    pkg = __package__.rpartition(".")[0]
    try:
        return Path(bpy.utils.extension_path_user(pkg, path="rig_presets", create=True))
    except (ValueError, RuntimeError, AttributeError):  # not running as an extension
        return Path(bpy.utils.user_resource("CONFIG", path="physics_inbetween/rig_presets",
                                            create=True))


class PIB_OT_save_mapping(_ArmatureOperator):
    """Save the mapping table as a preset file"""

    bl_idname = "physics_inbetween.save_mapping"
    bl_label = "Save Mapping Preset"
    bl_options = {"REGISTER"}
    filepath: StringProperty(subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def invoke(self, context, event):
        obj = _armature(context)
        self.filepath = str(presets_dir() / f"{bpy.path.clean_name(obj.name)}.json")
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        settings = _armature(context).physics_inbetween
        if not mapping_dict(settings):
            self.report({"ERROR"}, "the mapping table is empty: press Detect first")
            return {"CANCELLED"}
        path = Path(bpy.path.abspath(self.filepath))
        try:
            path.write_text(preset_to_json(path.stem, mapping_dict(settings)))
        except OSError as exc:
            self.report({"ERROR"}, one_line(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"saved mapping preset {path}")
        return {"FINISHED"}


class PIB_OT_load_mapping(_ArmatureOperator):
    """Load a mapping preset file into the mapping table"""

    bl_idname = "physics_inbetween.load_mapping"
    bl_label = "Load Mapping Preset"
    filepath: StringProperty(subtype="FILE_PATH")
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def invoke(self, context, event):
        self.filepath = str(presets_dir()) + "/"
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        obj = _armature(context)
        path = Path(bpy.path.abspath(self.filepath))
        from ..core.rig_names import RigMappingError

        try:
            name, bones = preset_from_json(path.read_text(), path.name)
        except (OSError, RigMappingError) as exc:
            self.report({"ERROR"}, one_line(exc))
            return {"CANCELLED"}
        fill_mapping(obj.physics_inbetween, bones, name or path.stem)
        absent = absent_bones(bones, [b.name for b in obj.data.bones])
        if absent:
            self.report({"WARNING"}, f"{path.name}: this armature has no bone for "
                        + ", ".join(f"{j} ({bones[j]})" for j in absent))
        return {"FINISHED"}


class PIB_OT_add_push(_ArmatureOperator):
    """Add a push at the current frame"""

    bl_idname = "physics_inbetween.add_push"
    bl_label = "Add Push"

    def execute(self, context):
        settings = _armature(context).physics_inbetween
        push = settings.pushes.add()
        push.frame = context.scene.frame_current
        settings.push_index = len(settings.pushes) - 1
        return {"FINISHED"}


class PIB_OT_remove_push(_ArmatureOperator):
    """Remove a push"""

    bl_idname = "physics_inbetween.remove_push"
    bl_label = "Remove Push"
    index: IntProperty(default=-1, description="Which push (-1: the active one)")

    def execute(self, context):
        settings = _armature(context).physics_inbetween
        i = self.index if self.index >= 0 else settings.push_index
        if not 0 <= i < len(settings.pushes):
            self.report({"ERROR"}, f"no push number {i}")
            return {"CANCELLED"}
        settings.pushes.remove(i)
        settings.push_index = max(0, min(settings.push_index, len(settings.pushes) - 1))
        return {"FINISHED"}


class PIB_OT_revert(_ArmatureOperator):
    """Assign the action holding the keys again (the baked action is kept)"""

    bl_idname = "physics_inbetween.revert"
    bl_label = "Revert to Keys"

    @classmethod
    def poll(cls, context):
        obj = _armature(context)
        if obj is None or not obj.physics_inbetween.source_action:
            cls.poll_message_set("nothing baked on this armature")
            return False
        ad = obj.animation_data
        if ad is not None and ad.action == obj.physics_inbetween.source_action:
            cls.poll_message_set("the keys' action is already assigned")
            return False
        return True

    def execute(self, context):
        obj = _armature(context)
        ident = getattr(action_io.assigned_slot(obj), "identifier", None)
        action_io.assign(obj, obj.physics_inbetween.source_action, ident)
        return {"FINISHED"}


class PIB_OT_check_policy(_ArmatureOperator):
    """Load the chosen controller (a policy: check its contract) and show a summary"""

    bl_idname = "physics_inbetween.check_policy"
    bl_label = "Check Policy"

    def execute(self, context):
        from ..core.reference import preferred_reference
        from .bake import user_errors
        from .props import controller_choice

        settings = _armature(context).physics_inbetween
        kind, policy = controller_choice(settings)
        try:
            controller, spec = _controller_for_check(kind, policy, settings.budget)
        except user_errors() as exc:
            settings.policy_summary = ""
            self.report({"ERROR"}, one_line(exc))
            return {"CANCELLED"}
        settings.policy_summary = spec.summary() if spec is not None else controller.name
        settings.policy_key_interval = spec.key_interval_s if spec is not None else (1.0, 1.0)
        settings.policy_reference = preferred_reference(controller)
        self.report({"INFO"}, settings.policy_summary)
        return {"FINISHED"}


def _controller_for_check(kind: str, policy: str, budget: int):
    """(controller, PolicySpec or None) the bake would use, loaded and checked."""
    from ..core.request import load_controller

    controller, _, spec = load_controller(kind, None if policy == "auto" else policy,
                                          budget if kind == "planner" else None)
    return controller, spec


CLASSES = (PIB_OT_detect_mapping, PIB_OT_clear_mapping, PIB_OT_save_mapping,
           PIB_OT_load_mapping, PIB_OT_add_push, PIB_OT_remove_push, PIB_OT_revert,
           PIB_OT_check_policy)
