"""``python -m blender_addon``: in-between a BVH file, or benchmark the core. Never imports bpy.

Exit codes: 0 success; 2 bad input (one line on stderr); 3 the simulation blew up.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .cli_args import (
    PUSH_HELP,
    add_controller_options,
    controller_choice,
    parse_push,
    refuse_physics_options,
)
from .core.errors import UserError
from .core.rig_names import PRESETS


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m blender_addon",
                                description="Physics In-between: keys in, simulated motion out.")
    sub = p.add_subparsers(dest="command", required=True)
    ib = sub.add_parser("inbetween", help="take keys every INTERVAL from a BVH and in-between "
                        "them with physics; writes a BVH with the input's own skeleton")
    ib.add_argument("input", type=Path, help="input BVH")
    ib.add_argument("--out", type=Path, required=True, help="output BVH")
    ib.add_argument("--interval", type=float, default=1.0, help="seconds between keys (1.0)")
    ib.add_argument("--mode", choices=("physics", "kinematic"), default="physics",
                    help="physics (default): simulate between the keys; kinematic: a learned "
                         "kinematic in-betweener, no physics (an instant preview)")
    ib.add_argument("--kinematic-model", type=Path, default=None, metavar="FILE",
                    help="ONNX kinematic model for --mode kinematic; default: the bundled "
                         "blender_addon/assets/kinematic.onnx")
    ib.add_argument("--reference", choices=("slerp", "kinematic"), default=None,
                    help="physics mode: the dense motion the key tracker (or a tracking policy) "
                         "follows between the keys: their slerp or the learned kinematic "
                         "in-betweener's motion (--kinematic-model or the bundled one); default: "
                         "what the policy was trained on (the slerp for the key tracker)")
    add_controller_options(ib)
    ib.add_argument("--progress", action="store_true", help="print progress on stderr")
    ib.add_argument("--push", action="append", default=[], metavar="SPEC", help=PUSH_HELP)
    ib.add_argument("--random-pushes", type=int, default=None, metavar="SEED",
                    help="add random pushes (150–300 N on the chest for 0.2 s every 2–4 s)")
    ib.add_argument("--seed", type=int, default=0)
    ib.add_argument("--rig", default="auto", help="auto or a preset: " + ", ".join(PRESETS))
    ib.add_argument("--assist", type=float, default=0.0, metavar="A",
                    help="pelvis assist from 0 (fully physical, the default) to 1: pulls the "
                         "root towards the keys; its cost is in the report")
    ib.add_argument("--report", type=Path, default=None, help="write a JSON report here "
                    "(per-key errors, falls, assist cost, key feasibility)")
    bench = sub.add_parser("bench", help="print speed figures of the core")
    bench.add_argument("--json", action="store_true", help="print JSON")
    bench.add_argument("--seconds", type=float, default=2.0, help="time per measurement")
    bench.add_argument("--planner-seconds", type=float, default=10.0,
                       help="seconds of the demo clip the planner bakes (10)")
    bench.add_argument("--planner-budgets", type=int, nargs="+", default=None, metavar="SAMPLES",
                       help="also time the planner at these samples per segment, after the "
                            "default, in the same sitting")
    return p


def run_kinematic_cli(args: argparse.Namespace) -> int:
    from .core.bvh import write_bvh
    from .core.clip import bvh_from_canonical, load_bvh_clip
    from .core.keyframes import keys_every
    from .core.kinematic_model import DEFAULT_KINEMATIC_FILE, KinematicModel, KinematicModelError

    refuse_physics_options(args)
    path = args.kinematic_model or DEFAULT_KINEMATIC_FILE
    if args.kinematic_model is None and not path.is_file():
        raise KinematicModelError(f"--mode kinematic needs a model file: the bundled {path} is "
                                  "missing; pass --kinematic-model FILE")
    model = KinematicModel(path)
    loaded = load_bvh_clip(args.input, rig=args.rig)
    warn_bind_pose(args.input, loaded.clip)
    keys = keys_every(loaded.clip, args.interval)
    result = model.inbetween(keys, out_fps=loaded.clip.fps, lock_feet=True)
    out = bvh_from_canonical(loaded, result.clip)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_bvh(out, args.out)
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"{args.out}: {out.num_frames} frames at {out.fps:.4g} fps from {keys.num_frames} keys; "
          f"{model.name} (kinematic, no physics); {result.model_time_s:.3f} s")
    if args.report:
        args.report.write_text(json.dumps({
            "input": str(args.input), "output": str(args.out), "interval_s": args.interval,
            "mode": "kinematic", "controller": model.name, "model_time_s": result.model_time_s,
            "warnings": result.warnings, "contact_joints": list(result.contact_joints),
            "contact": np.round(result.contact, 3).tolist()}, indent=1))
    return 0


def warn_bind_pose(path: Path, clip) -> None:
    """The keys start at the file's first frame: say so when that frame is no motion."""
    n = clip.bind_pose_frames()
    if n:
        print(f"warning: {path.name} starts with {n} frame{'s' * (n > 1)} of an exported bind "
              "pose (a joint jumps from it to the motion); the first key is that pose",
              file=sys.stderr)


def check_output_paths(*paths: Path | None) -> None:
    """Fail before the run, not after it, when an output cannot be written there."""
    for path in paths:
        if path is not None and not path.parent.is_dir():
            raise UserError(f"{path}: folder {path.parent} does not exist")


def write_outputs(items: list[tuple[Path, str]]) -> None:
    """Write every output to a temporary file beside it, then rename them all into place: a
    failure leaves none of them written."""
    temps = []
    try:
        for path, text in items:
            tmp = path.with_name(f".{path.name}.partial")
            tmp.write_text(text)
            temps.append((tmp, path))
        for tmp, path in temps:
            tmp.replace(path)
    finally:
        for tmp, _ in temps:
            tmp.unlink(missing_ok=True)


def run_inbetween_cli(args: argparse.Namespace) -> int:
    if args.mode == "kinematic":
        return run_kinematic_cli(args)
    from .core.bvh import bvh_text
    from .core.clip import bvh_from_canonical, load_bvh_clip
    from .core.engine import inbetween_result
    from .core.keyframes import keys_every
    from .core.request import InbetweenRequest, RandomPushes, run

    check_output_paths(args.out, args.report)
    controller, policy = controller_choice(args.controller, args.policy)
    loaded = load_bvh_clip(args.input, rig=args.rig)
    warn_bind_pose(args.input, loaded.clip)
    keys = keys_every(loaded.clip, args.interval)
    fps = loaded.clip.fps
    request = InbetweenRequest(
        keys, controller=controller, policy_file=policy, reference=args.reference,
        kinematic_model_file=str(args.kinematic_model) if args.kinematic_model else None,
        assist=args.assist, pushes=tuple(parse_push(s) for s in args.push),
        random_pushes=RandomPushes(args.random_pushes) if args.random_pushes is not None
        else None, seed=args.seed, budget=args.budget, guided_plan=args.guided_plan,
        refine=args.refine, restarts=args.restarts, fall_restarts=args.fall_restarts, out_fps=fps,
        key_frames=tuple(np.round(keys.times_s * fps)), frame_rate=fps)
    result = inbetween_result(run(request), _progress_bar(args.progress, keys.duration_s))
    rep = result.report
    report = rep.to_dict()
    out = bvh_from_canonical(loaded, result.clip)
    outputs = [(args.out, bvh_text(out))]
    if args.report:
        outputs.append((args.report, json.dumps(
            {"input": str(args.input), "output": str(args.out), "interval_s": args.interval,
             **report}, indent=1)))
    write_outputs(outputs)
    for text in report["warnings"] + [f["suggestion"] for f in report["feasibility"]
                                      if f["suggestion"]]:
        print(f"warning: {text}", file=sys.stderr)
    for key, what in (("carried_by_assist_s", "the assist carried the body"),
                      ("trunk_tilted_s", "the trunk leaned over 45°")):
        if report[key]:
            spans = ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in report[key])
            print(f"warning: {what} at {spans}", file=sys.stderr)
    falls = ", ".join(f"{t:.2f} s" for t in rep.fall_times_s) or "none"
    print(f"{args.out}: {out.num_frames} frames at {out.fps:.4g} fps from {keys.num_frames} keys; "
          f"{rep.controller} ({report['reference']} reference); falls: {falls}; mean key error "
          f"{report['mean_key_mpjpe_m'] * 100:.1f} cm; {rep.wall_time_s:.2f} s")
    return 0


def _progress_bar(show: bool, duration_s: float):
    """A progress callback printing to stderr (seconds of motion done), or None."""
    if not show:
        return None

    def progress(fraction: float) -> None:
        print(f"\r{fraction * duration_s:6.1f} / {duration_s:.1f} s of motion", end="",
              file=sys.stderr, flush=True)
        if fraction >= 1.0:
            print(file=sys.stderr)

    return progress


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from .core.errors import UserError
    from .core.sim import SimulationBlowUp

    try:
        if args.command == "bench":
            from .core.bench import run_bench

            figures = run_bench(seconds=args.seconds, planner_s=args.planner_seconds,
                                planner_budgets=(None, *(args.planner_budgets or ())))
            print(json.dumps(figures, indent=1) if args.json else
                  "\n".join(f"{k}: {v}" for k, v in figures.items()))
            return 0
        return run_inbetween_cli(args)
    except SimulationBlowUp as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 3
    except UserError as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file the user named cannot be read or written
        if exc.filename is None:
            raise
        print(f"error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
