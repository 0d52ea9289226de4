"""Bake an armature of a .blend file headless, two ways:

    blender --background SCENE.blend --python blender_addon/batch.py -- --armature NAME \\
        --out OUT.blend [--mode physics|kinematic] [--controller planner|policy|tracker] \\
        [--policy FILE|none] [--budget SAMPLES] [--no-guided-plan] [--refine] \\
        [--restarts N] [--fall-restarts N] \\
        [--assist A] [--push SPEC ...] [--random-pushes SPEC] [--seed N] \\
        [--reference slerp|kinematic] [--kinematic-model FILE] [--in-place] [--rig PRESET] \\
        [--mapping PRESET.json] [--report R.json]
    python blender_addon/batch.py SCENE.blend --armature NAME --out OUT.blend ...  (bpy module)

Exit code 0 on success; 2 with a one-line message on bad input (no such file or armature, an
unmappable rig, too few keys, a bad push or assist, a corrupt or mismatched policy or kinematic
model, physics options with ``--mode kinematic``); 3 if the simulation blew up; 1 on an
unexpected error (with its traceback). Nothing is saved unless the bake succeeded. The output
(and ``--report``) gives the reference followed, the assist used, its cost and the keys'
feasibility (suggestions also as warnings on stderr), or the kinematic model's time. Under
``blender -b`` the code is passed on with ``sys.exit`` (an uncaught exception there would exit
0).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from pathlib import Path

PUSH_HELP = ("FRAME:BODY:DX,DY,DZ:NEWTONS[:DURATION_S], e.g. 61:Chest:1,0,0:250:0.2 (the "
             "scene frame where it starts; direction in Blender world axes)")
MODES = ("physics", "kinematic")
REFERENCES = ("slerp", "kinematic")
RANDOM_HELP = ("SEED[:RATE_PER_S[:NEWTONS]]: random horizontal chest pushes, on average RATE "
               "a second (1/3) of NEWTONS (225)")


def _user_error():
    from .core.errors import UserError

    return UserError


def split_argv(argv: list[str]) -> tuple[list[str], bool]:
    """(the arguments for this script, whether Blender already opened the scene): under
    ``blender ... --python batch.py -- ARGS`` they follow ``--``; with the bpy module they follow
    the script name and start with the scene."""
    if "--" in argv:
        return argv[argv.index("--") + 1:], True
    return argv[1:], False


def parser(scene_open: bool) -> argparse.ArgumentParser:
    from .cli_args import add_controller_options

    p = argparse.ArgumentParser(prog="batch.py", description="Bake Physics In-between on an "
                                "armature of a .blend file and save the result.")
    if not scene_open:
        p.add_argument("scene", type=Path, help="the .blend file to open")
    p.add_argument("--armature", required=True, help="name of the armature object")
    p.add_argument("--out", type=Path, required=True, help="where to save the baked .blend")
    add_controller_options(p)
    p.add_argument("--mode", choices=MODES, default="physics", help="physics (default): "
                   "simulate between the keys; kinematic: the learned kinematic preview, no "
                   "physics (no policy, pushes or assist)")
    p.add_argument("--reference", choices=REFERENCES, default=None,
                   help="physics mode: the dense motion the key tracker (or a tracking policy) "
                        "follows between the keys: their slerp or the learned kinematic "
                        "model's motion (--kinematic-model or the bundled one); default: what "
                        "the policy was trained on (the slerp for the key tracker)")
    p.add_argument("--kinematic-model", type=Path, default=None, metavar="FILE",
                   help="ONNX kinematic model for --mode kinematic or --reference kinematic; "
                        "default: the bundled assets/kinematic.onnx")
    p.add_argument("--assist", type=float, default=0.0, metavar="A",
                   help="pelvis assist from 0 (fully physical, the default) to 1: pulls the "
                        "root towards the keys; its cost and the keys' feasibility are reported")
    p.add_argument("--push", action="append", default=[], metavar="SPEC", help=PUSH_HELP)
    p.add_argument("--random-pushes", default=None, metavar="SPEC", help=RANDOM_HELP)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--in-place", action="store_true", help="overwrite the assigned action "
                   "(a copy <action>_keys keeps the keys) instead of writing <action>_physics")
    from .core.rig_names import PRESETS

    p.add_argument("--rig", default="auto", help="mapping preset when the armature has no "
                   "mapping table: auto, " + ", ".join(PRESETS))
    p.add_argument("--mapping", type=Path, default=None, help="a mapping preset file (JSON)")
    p.add_argument("--onto", choices=("controls", "deform"), default="controls",
                   help="on a control rig (Rigify): write onto its FK controls (default) or onto "
                   "the deform bones (for export)")
    p.add_argument("--report", type=Path, default=None, help="write the bake report here")
    return p


def parse_random(spec: str):
    from .blender.bake_options import RandomPushSpec

    parts = spec.split(":")
    try:
        values = [float(x) for x in parts]
    except ValueError:
        raise _user_error()(f"random pushes {spec!r}: numbers expected; format {RANDOM_HELP}"
                         ) from None
    if not 1 <= len(values) <= 3 or values[0] != int(values[0]):
        raise _user_error()(f"random pushes {spec!r}: expected {RANDOM_HELP}")
    defaults = RandomPushSpec()
    rate = values[1] if len(values) > 1 else defaults.rate_per_s
    strength = values[2] if len(values) > 2 else defaults.strength_n
    return RandomPushSpec(int(values[0]), rate, strength)


def options_from_args(args: argparse.Namespace, settings=None):
    """``BakeOptions`` from the command line (and the armature's own mapping table)."""
    from .blender.bake_options import POLICY_AUTO, POLICY_TRACKER, BakeOptions, PushSpec
    from .blender.mapping_logic import preset_from_json
    from .blender.props import mapping_dict
    from .cli_args import controller_choice, parse_push, refuse_physics_options

    if args.mode == "kinematic":
        refuse_physics_options(args)
    elif args.kinematic_model is not None and args.reference != "kinematic":
        raise _user_error()("--kinematic-model only applies to --mode kinematic or --reference "
                         "kinematic")
    pushes = []
    for spec in args.push:
        p = parse_push(spec)  # its time field is a frame here
        pushes.append(PushSpec(p.start_s, p.body, p.direction, p.magnitude_n, p.duration_s))
    policy = POLICY_AUTO if args.policy is None else (
        POLICY_TRACKER if args.policy == "none" else str(Path(args.policy).resolve()))
    controller, _ = controller_choice(args.controller, args.policy)
    bones = mapping_dict(settings) if settings is not None else {}
    if args.mapping is not None:
        _, bones = preset_from_json(args.mapping.read_text(), args.mapping.name)
    return BakeOptions(controller=controller, policy=policy, budget=args.budget,
                       guided_plan=args.guided_plan, refine=args.refine,
                       restarts=args.restarts, fall_restarts=args.fall_restarts,
                       seed=args.seed, pushes=tuple(pushes),
                       random_pushes=parse_random(args.random_pushes)
                       if args.random_pushes else None,
                       in_place=args.in_place, bones=bones, rig=args.rig,
                       assist=args.assist, mode=args.mode,
                       kinematic_model=str(args.kinematic_model.resolve())
                       if args.kinematic_model is not None else POLICY_AUTO,
                       reference=args.reference, onto=args.onto)


def run(args: argparse.Namespace, scene_open: bool) -> int:
    import bpy

    from . import register, unregister

    registered_here = not hasattr(bpy.types.Object, "physics_inbetween")
    if registered_here:  # the bpy module, or Blender without the extension enabled
        register()
    try:
        return _bake_and_save(args, scene_open)
    finally:
        if registered_here:  # bpy 4.2's module crashes at exit with classes left registered
            unregister()


def _bake_and_save(args: argparse.Namespace, scene_open: bool) -> int:
    import json

    import bpy

    from .blender import report_text
    from .blender.bake import BakeError, bake

    if not scene_open:
        if not args.scene.is_file():
            raise BakeError(f"{args.scene}: no such .blend file")
        bpy.ops.wm.open_mainfile(filepath=str(args.scene.resolve()))
    obj = bpy.data.objects.get(args.armature)
    if obj is None:
        arms = [o.name for o in bpy.data.objects if o.type == "ARMATURE"]
        raise BakeError(f"no object {args.armature!r} in the scene; armatures: "
                        f"{', '.join(arms) or 'none'}")
    options = options_from_args(args, getattr(obj, "physics_inbetween", None))
    options.check()
    res = bake(bpy.context.scene, obj, options)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(args.out.resolve()), copy=True)
    if args.report:
        args.report.write_text(json.dumps({**res.summary, "timings_s": res.timings_s},
                                          indent=1))
    for text in report_text.warnings(res.summary):
        print(f"warning: {text}", file=sys.stderr)
    print(f"{args.out}: {res.frames} frames baked into {res.action} on {obj.name} "
          f"({res.summary['policy']}); "
          + report_text.outcome(res.summary, res.timings_s["total_s"]))
    return 0


def main(argv: list[str] | None = None) -> int:
    args_list, scene_open = split_argv(sys.argv if argv is None else argv)
    try:
        args = parser(scene_open).parse_args(args_list)
    except SystemExit as exc:  # --help, or argparse's own message on a bad option
        return int(exc.code or 0)
    from .blender.bake import user_errors
    from .core.sim import SimulationBlowUp

    try:
        return run(args, scene_open)
    except SimulationBlowUp as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 3
    except user_errors() as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except OSError as exc:
        if exc.filename is None:
            traceback.print_exc()
            return 1
        print(f"error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
    except Exception:  # a bug: its traceback, and exit 1 even under blender -b
        traceback.print_exc()
        return 1


def _import_package():
    """This file run as a script: import the add-on it belongs to (the enabled extension's
    module when Blender has one for this folder, else the folder as a package)."""
    here = Path(__file__).resolve().parent
    for name, mod in list(sys.modules.items()):
        if name.startswith("bl_ext.") and name.count(".") == 2:
            if Path(getattr(mod, "__file__", "") or "").resolve().parent == here:
                return name
    if sys.path and Path(sys.path[0] or ".").resolve() == here:
        sys.path.pop(0)  # `python blender_addon/batch.py`: keep our modules off the top level
    sys.path.insert(0, str(here.parent))
    return here.name


if __name__ == "__main__":
    package = _import_package()
    sys.exit(importlib.import_module(f"{package}.batch").main())
