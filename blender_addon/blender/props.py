"""Per-armature settings (``Object.physics_inbetween``): mode, mapping, policy or kinematic model,
the physics mode's reference, assist, output, pushes, report.

``bake_options(settings)`` turns them into the bpy-free ``BakeOptions`` the bake runs on.
"""


import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)  # fmt: skip

from ..core.planner import DEFAULT_SAMPLES, PlannerConfig
from ..core.request import MAX_RESTARTS, MIN_BUDGET
from ..core.skeleton import JOINT_NAMES
from .bake_options import (
    MODE_KINEMATIC,
    MODE_PHYSICS,
    ONTO_CONTROLS,
    ONTO_DEFORM,
    POLICY_AUTO,
    POLICY_TRACKER,
    REFERENCE_KINEMATIC,
    REFERENCE_SLERP,
    BakeOptions,
    PushSpec,
    RandomPushSpec,
)  # fmt: skip

BODY_ITEMS = [(j, j, f"push the simulated {j}") for j in JOINT_NAMES]
POLICY_ITEMS = [
    ("PLANNER", "Planner", "sampling-based, fully physical: stays on its feet; the slowest "
     "(the default)"),
    ("DEFAULT", "Policy", "the policy shipped with the add-on: fast, but falls more often"),
    ("FILE", "Policy file", "an ONNX policy exported by the trainer"),
    ("TRACKER", "Key tracker", "the non-learned controller: PD tracking of the reference, "
     "no balance (a baseline)"),
]

MODE_ITEMS = [
    ("PHYSICS", "Physics", "simulate the character between the keys (policy, pushes, assist)"),
    ("KINEMATIC", "Kinematic preview", "a learned kinematic in-betweener: instant, no physics "
     "(no policy, pushes or assist)"),
]

REFERENCE_ITEMS = [
    ("POLICY", "As the policy was trained", "follow what the policy was trained on (its file "
     "says; the slerp of the keys for the key tracker)"),
    ("SLERP", "Slerp of the keys", "follow the keys' interpolation between them (the root "
     "linear, the joints slerped), as the key tracker and the paper's tracking baseline do"),
    ("KINEMATIC", "Learned motion (kinematic model)", "follow the kinematic model's motion "
     "through the keys (the kinematic model file below; empty: the bundled one)"),
]
REFERENCE_TIP = ("What the key tracker (its PD targets and the assist's target) or a tracking "
                 "policy (its observation) follows between the keys. A keys-only policy sees the "
                 "keys only and ignores it; the report is always against the keys")


class PIB_PG_push(bpy.types.PropertyGroup):
    frame: FloatProperty(name="Frame", description="Scene frame where the push starts")
    body: EnumProperty(name="Body", items=BODY_ITEMS, default="Chest")
    direction: FloatVectorProperty(name="Direction", size=3, default=(1.0, 0.0, 0.0),
                                   description="Push direction in world axes")
    strength_n: FloatProperty(name="Strength", default=250.0, min=0.0, soft_max=1000.0,
                              max=1e9, description="Force in newtons")
    duration_s: FloatProperty(name="Duration", default=0.2, min=0.01, soft_max=2.0,
                              description="How long the force is held, seconds")


class PIB_PG_joint(bpy.types.PropertyGroup):
    joint: StringProperty(name="Joint", description="Canonical joint")
    bone: StringProperty(name="Bone", description="The armature's bone for this joint")


class PIB_PG_settings(bpy.types.PropertyGroup):
    mode: EnumProperty(name="Mode", items=MODE_ITEMS, default="PHYSICS")
    kinematic_path: StringProperty(
        name="Kinematic model", subtype="FILE_PATH",
        description="ONNX kinematic model for the preview and the learned reference; empty: "
                    "the bundled assets/kinematic.onnx")
    reference: EnumProperty(name="Reference", items=REFERENCE_ITEMS, default="POLICY",
                            description=REFERENCE_TIP)
    assist: FloatProperty(
        name="Assist", default=0.0, min=0.0, max=1.0, subtype="FACTOR",
        description="0 = fully physical. Up to 1: a force on the pelvis pulls the character "
                    "towards the keys' root path and holds it upright (its cost is reported)")
    mapping: CollectionProperty(type=PIB_PG_joint)
    mapping_preset: StringProperty(name="Detected", default="")
    policy_mode: EnumProperty(name="Controller", items=POLICY_ITEMS, default="PLANNER")
    budget: IntProperty(
        name="Samples", default=DEFAULT_SAMPLES, min=MIN_BUDGET, soft_max=4000,
        description="The planner's candidates per 0.1 s of motion: more is slower and more "
                    "robust")
    use_guided_plan: BoolProperty(
        name="Guided first plan", default=True,
        description="Plan first with the bundled policy guiding the search, at half the "
                    "samples: kept where it stands within 10 cm of the keys, else the unguided "
                    "plans follow")
    use_refine: BoolProperty(
        name="Smoothing pass", default=False,
        description="Plan a second time around the first plan with smoother PD targets: about "
                    "twice the bake time; kept where it is smoother and hits the keys within "
                    "1 cm or closer")
    restarts: IntProperty(
        name="Plans", default=PlannerConfig().restarts, min=1, max=MAX_RESTARTS,
        description="Whole plans at most: another is made, from the next seed, while the best "
                    "so far fell or misses the keys by more than 10 cm; the one closest to the "
                    "keys is kept. Each costs a plan's time")
    fall_restarts: IntProperty(
        name="Plans after falls", default=PlannerConfig().fall_restarts, min=0,
        max=MAX_RESTARTS,
        description="Further whole plans, beyond Plans, while every plan so far fell: a bake "
                    "that falls is of no use, and another seed often stands")
    policy_path: StringProperty(name="Policy file", subtype="FILE_PATH")
    policy_summary: StringProperty(name="Policy summary", default="")
    policy_key_interval: FloatVectorProperty(
        size=2, default=(1.0, 1.0), description="Key spacing (s) the checked policy supports")
    policy_reference: StringProperty(
        default="slerp", description="The reference the checked policy was trained on")
    onto: EnumProperty(
        name="Bake onto", default="CONTROLS",
        items=[("CONTROLS", "Controls", "on a control rig (Rigify): its FK controls, switched to "
                "FK, so the result stays an editable rig animation"),
               ("DEFORM", "Deform bones", "the deform bones themselves (for export; inside "
                "Blender a control rig's constraints override these keys)")],
        description="Where a control rig's result is written (plain armatures: the mapped "
                    "bones either way)")
    use_in_place: BoolProperty(
        name="Bake in place", default=False,
        description="Overwrite the assigned action (a copy <action>_keys keeps the keys) "
                    "instead of writing a new action <action>_physics (or _kinematic)")
    use_frame_range: BoolProperty(name="Frame range", default=False,
                                  description="Use only the keys inside a frame range")
    frame_start: IntProperty(name="Start", default=1)
    frame_end: IntProperty(name="End", default=250)
    seed: IntProperty(name="Seed", default=0, min=0)
    pushes: CollectionProperty(type=PIB_PG_push)
    push_index: IntProperty(default=0)
    use_random_pushes: BoolProperty(name="Random pushes", default=False)
    random_push_rate: FloatProperty(name="Rate", default=1.0 / 3.0, min=0.01, soft_max=2.0,
                                    description="Mean pushes per second")
    random_push_strength: FloatProperty(name="Strength", default=225.0, min=0.0,
                                        soft_max=1000.0, description="Mean force, newtons")
    random_push_seed: IntProperty(name="Seed", default=0, min=0)
    progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0)
    is_baking: BoolProperty(default=False)
    report_json: StringProperty(default="")
    source_action: PointerProperty(type=bpy.types.Action,
                                   description="The action holding the keys of the last bake")
    baked_action: PointerProperty(type=bpy.types.Action,
                                  description="The action the last bake wrote")


def mapping_dict(settings) -> dict[str, str]:
    """The mapping table as {canonical joint: bone}, rows without a bone left out. (Not a
    method: a method on a PropertyGroup makes bpy 4.2's module crash at interpreter exit.)"""
    return {m.joint: m.bone for m in settings.mapping if m.bone}


def controller_choice(settings) -> tuple[str, str]:
    """(controller, policy) as ``BakeOptions`` takes them."""
    if settings.policy_mode == "TRACKER":
        return "tracker", POLICY_TRACKER
    if settings.policy_mode == "FILE":
        return "policy", bpy.path.abspath(settings.policy_path) if settings.policy_path else ""
    return ("planner" if settings.policy_mode == "PLANNER" else "policy"), POLICY_AUTO


def picked_reference(settings) -> str | None:
    """The reference the user picked; None for "As the policy was trained"."""
    if settings.reference == "POLICY":
        return None
    return REFERENCE_KINEMATIC if settings.reference == "KINEMATIC" else REFERENCE_SLERP


def shown_reference(settings) -> str:
    """The reference a physics bake will follow as far as the panel knows: the user's pick, or
    the checked policy's (the bake reads the file itself)."""
    if settings.policy_mode == "PLANNER":
        return picked_reference(settings) or REFERENCE_KINEMATIC
    return picked_reference(settings) or settings.policy_reference


def bake_options(settings) -> BakeOptions:
    pushes = tuple(PushSpec(p.frame, p.body, tuple(p.direction), p.strength_n, p.duration_s)
                   for p in settings.pushes)
    random = (RandomPushSpec(settings.random_push_seed, settings.random_push_rate,
                             settings.random_push_strength)
              if settings.use_random_pushes else None)
    frame_range = ((settings.frame_start, settings.frame_end)
                   if settings.use_frame_range else None)
    kinematic = bpy.path.abspath(settings.kinematic_path) if settings.kinematic_path else ""
    physics = settings.mode != "KINEMATIC"
    reference = picked_reference(settings) if physics else None  # the preview follows nothing
    controller, policy = controller_choice(settings)
    return BakeOptions(controller=controller, policy=policy, seed=settings.seed, pushes=pushes,
                       budget=settings.budget if controller == "planner" else None,
                       guided_plan=settings.use_guided_plan if controller == "planner"
                       else None,
                       refine=settings.use_refine and controller == "planner",
                       restarts=settings.restarts if controller == "planner" else None,
                       fall_restarts=settings.fall_restarts if controller == "planner" else None,
                       random_pushes=random, frame_range=frame_range,
                       in_place=settings.use_in_place, bones=mapping_dict(settings),
                       onto=ONTO_DEFORM if settings.onto == "DEFORM" else ONTO_CONTROLS,
                       assist=settings.assist,
                       mode=MODE_PHYSICS if physics else MODE_KINEMATIC,
                       kinematic_model=kinematic or POLICY_AUTO, reference=reference)


CLASSES = (PIB_PG_push, PIB_PG_joint, PIB_PG_settings)


def register_props() -> None:
    bpy.types.Object.physics_inbetween = PointerProperty(type=PIB_PG_settings)


def unregister_props() -> None:
    del bpy.types.Object.physics_inbetween
