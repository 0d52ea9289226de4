"""Options shared by the CLI and the batch script: the controller and the pushes (no bpy)."""

from __future__ import annotations

from .core.errors import UserError
from .core.sim import Push

PUSH_HELP = ("TIME_S:BODY:DX,DY,DZ:NEWTONS[:DURATION_S], e.g. 2.0:Chest:1,0,0:250:0.2 "
             "(world axes of the canonical frame: +Z up, +X the character's initial facing)")


def parse_push(spec: str) -> Push:
    parts = spec.split(":")
    if len(parts) not in (4, 5):
        raise UserError(f"push {spec!r}: expected {PUSH_HELP}")
    try:
        start = float(parts[0])
        direction = tuple(float(x) for x in parts[2].split(","))
        magnitude = float(parts[3])
        duration = float(parts[4]) if len(parts) == 5 else 0.2
    except ValueError:
        raise UserError(f"push {spec!r}: numbers expected; format {PUSH_HELP}") from None
    if len(direction) != 3:
        raise UserError(f"push {spec!r}: direction needs 3 components")
    if start < 0 or duration <= 0 or magnitude < 0:
        raise UserError(f"push {spec!r}: start and strength must be ≥ 0 and duration > 0")
    push = Push(parts[1], start, duration, direction, magnitude)  # type: ignore[arg-type]
    push.force_n()  # validates the direction
    return push


def add_controller_options(p) -> None:
    """--controller, --policy, --budget, --no-guided-plan, --refine, --restarts and
    --fall-restarts on an argparse parser."""
    from .core.planner import DEFAULT_SAMPLES
    from .core.request import CONTROLLERS

    p.add_argument("--controller", choices=CONTROLLERS, default=None,
                   help="physics mode: planner (the default: sampling-based, fully physical, "
                        "~4-5 s per second of motion), policy (the ONNX policy: ~0.1 s per "
                        "second, falls more often) or tracker (PD on the reference, a baseline)")
    p.add_argument("--policy", default=None, metavar="FILE",
                   help="the policy file for --controller policy (alone it implies it) and "
                        "the planner's guided plan; default: the bundled policy; 'none': the "
                        "key tracker")
    p.add_argument("--budget", type=int, default=None, metavar="SAMPLES",
                   help=f"planner: candidates per 0.1 s segment (default {DEFAULT_SAMPLES}; "
                        "cost grows linearly, robustness too)")
    p.add_argument("--no-guided-plan", dest="guided_plan", action="store_const", const=False,
                   default=None,
                   help="planner: no first plan guided by the policy (by default one with half "
                        "the budget is made first and kept where it stands within 10 cm of the "
                        "keys; elsewhere the unguided plans follow)")
    p.add_argument("--refine", action="store_true",
                   help="planner: plan a second time around the first plan, with smoother PD "
                        "targets (about twice the time; smoother motion, keys as close or closer)")
    p.add_argument("--restarts", type=int, default=None, metavar="N",
                   help="planner: whole plans at most, from consecutive seeds: another is made "
                        "while the best so far fell or misses the keys by more than 10 cm, and "
                        "the one closest to the keys is kept (default 2; 1 with --fall-restarts 0: "
                        "one plan)")
    p.add_argument("--fall-restarts", type=int, default=None, metavar="N",
                   help="planner: further whole plans, beyond --restarts, while every plan so "
                        "far fell (default 2; 0: none)")


def refuse_physics_options(args) -> None:
    """--mode kinematic simulates nothing: name every physics option given with it."""
    given = [name for name, used in (
        ("--push", args.push), ("--random-pushes", args.random_pushes is not None),
        ("--assist", args.assist != 0.0), ("--policy", args.policy is not None),
        ("--controller", args.controller is not None), ("--budget", args.budget is not None),
        ("--no-guided-plan", args.guided_plan is not None),
        ("--refine", args.refine), ("--restarts", args.restarts is not None),
        ("--fall-restarts", args.fall_restarts is not None),
        ("--reference", args.reference is not None)) if used]
    if given:
        raise UserError(f"{', '.join(given)} only apply to --mode physics; the kinematic mode "
                        "simulates nothing")


def controller_choice(controller: str | None, policy: str | None) -> tuple[str, str | None]:
    """(controller, policy file) from --controller and --policy: --policy FILE alone picks the
    policy, --policy none the key tracker; neither: the planner."""
    if policy == "none":
        if controller not in (None, "tracker"):
            raise UserError(f"--policy none contradicts --controller {controller}")
        return "tracker", None
    if controller is None:
        return ("policy", policy) if policy else ("planner", None)
    return controller, policy
