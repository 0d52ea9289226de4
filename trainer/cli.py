"""``python -m trainer {prepare,split,train,export,evaluate,bench}``: thin adapters.

Exit codes: 0 success; 2 bad input (one line on stderr: empty data folder, unmappable rig,
corrupt checkpoint, config typo, mismatched policy, ...); 3 the simulation blew up (evaluate);
130 interrupted (train saves ``interrupted.pt`` first).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

CONFIGS = Path(__file__).resolve().parent / "configs"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m trainer", description="Train, export and "
                                "evaluate Physics In-between policies (PPO with rsl_rl).",
                                epilog="python -m trainer kinematic --help: the learned "
                                "kinematic in-betweener.")
    sub = p.add_subparsers(dest="command", required=True)
    pr = sub.add_parser("prepare", help="retarget a folder of BVH clips onto the default "
                        "humanoid once and cache them (.npz)")
    pr.add_argument("data_dir", type=Path, nargs="+", help="folders of .bvh files (several: "
                    "one cache of all, e.g. Bandai-Namco datasets 2 and 1)")
    pr.add_argument("--rig", default="auto", help="auto or a preset: bandai, lafan1, "
                    "cmu_cgspeed, cmu_fbx, mixamo")
    pr.add_argument("--out", type=Path, required=True, help="cache file to write (.npz)")
    pr.add_argument("--split-out", type=Path, default=None,
                    help="also write the train/validation split of the clips here (.json)")
    sp = sub.add_parser("split", help="write a split of a cache or BVH folders: by take id "
                        "within each content+style (default), or --by-style (whole styles and "
                        "whole content+style groups held out; trainer/splits/style_split.json)")
    sp.add_argument("data", nargs="+", help="cache (.npz) or folders of .bvh files")
    sp.add_argument("--out", type=Path, required=True, help="split file to write (.json)")
    sp.add_argument("--by-style", action="store_true", help="the style split: held-out styles, "
                    "validation groups, training (trainer.data.make_style_split)")
    sp.add_argument("--cmu", type=Path, default=None, metavar="FOLDER", help="with --by-style: "
                    "the CMU clips in FOLDER and its subfolders that the core's loader maps, as "
                    "a separate cross-dataset set 'cmu'")
    tr = sub.add_parser("train", help="PPO training (checkpoints, TensorBoard logs)")
    tr.add_argument("--config", type=Path, default=None, help="TOML config (default: "
                    "trainer/configs/default.toml, or the checkpoint's with --resume)")
    tr.add_argument("--resume", type=Path, default=None, metavar="CKPT",
                    help="continue from this checkpoint (iteration, optimiser, normaliser, "
                         "random state, episodes)")
    tr.add_argument("--out", type=Path, default=None, metavar="RUN_DIR",
                    help="run folder (default: the config's run.out_dir)")
    tr.add_argument("--iterations", type=int, default=None,
                    help="iterations in this call (default: up to run.max_iterations)")
    tr.add_argument("--quiet", action="store_true", help="no progress bar or lines")
    ex = sub.add_parser("export", help="export a checkpoint's actor to ONNX (normaliser "
                        "inside, deterministic action, PolicySpec in the metadata)")
    ex.add_argument("checkpoint", type=Path)
    ex.add_argument("--out", type=Path, required=True, help="policy file to write (.onnx)")
    ex.add_argument("--as-fit", action="store_true", help="a correction run (env.base_policy): "
                    "write its actor as a fit (.npz) for scripts/planner_labels.py --correct "
                    "FIT.npz:GAIN, GAIN its env.action_scale, instead of a policy file")
    ev = sub.add_parser("evaluate", help="in-between clips with the engine; metrics.json and "
                        "plots (Figure 3: reward over normalised time between keys)")
    ev.add_argument("--policy", required=True, help="ONNX policy file, 'planner' (the "
                    "sampling planner) or 'baseline' (the non-learned key tracker)")
    ev.add_argument("--data", required=True, help="cache (.npz), folder of .bvh, or one .bvh")
    ev.add_argument("--interval", type=float, default=1.0, help="seconds between keys (1.0)")
    ev.add_argument("--pushes", default=None, metavar="SPEC", help="'none', 'random:SEED' "
                    "(150–300 N on the chest, 0.2 s, every 2–4 s) or push specs joined by ';' "
                    "(TIME_S:BODY:DX,DY,DZ:NEWTONS[:DURATION_S])")
    ev.add_argument("--baseline", default="tracker", help="comparison: 'tracker' (key "
                    "tracker), 'planner', a policy ONNX file, or 'none'")
    ev.add_argument("--split", default="", help="evaluate only this split file's validation "
                    "clips (or the --set chosen)")
    ev.add_argument("--set", default="validation", dest="split_set",
                    choices=("validation", "heldout_styles", "training"),
                    help="which set of --split to evaluate (heldout_styles: the style split's "
                    "held-out styles; default validation)")
    ev.add_argument("--cmu", default=None, metavar="FOLDER", help="also evaluate the CMU clips "
                    "in FOLDER and its subfolders (or a cache .npz), reported separately under "
                    "'cmu' in metrics.json")
    ev.add_argument("--assist", type=float, default=0.0, metavar="A",
                    help="pelvis assist 0..1 for both controllers (0: the quality figures)")
    ev.add_argument("--budget", type=int, default=None, metavar="SAMPLES",
                    help="the planner's samples per 0.1 s segment (default: its own)")
    ev.add_argument("--reference", choices=("slerp", "kinematic"), default="slerp",
                    help="dense motion a tracking controller (the key tracker, a tracking "
                         "policy) follows: the keys' slerp (the paper's baseline) or the learned "
                         "kinematic in-betweener (--kinematic-model or the bundled one)")
    ev.add_argument("--min-seconds", type=float, default=3.0,
                    help="only clips at least this long (3.0, as the quality gates)")
    ev.add_argument("--max-clips", type=int, default=0, help="at most this many clips")
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--kinematic-model", default=None, metavar="ONNX", help="also evaluate "
                    "this kinematic in-betweener beside slerp on the same clips (L2P, L2Q, "
                    "NPSS, foot skate, penetration) into metrics.json's 'kinematic'")
    ev.add_argument("--out", type=Path, required=True, metavar="RESULTS_DIR")
    cu = sub.add_parser("curves", help="training curves (episode length, falls, reward) of "
                        "runs from their TensorBoard logs: a PNG and the numbers as JSON")
    cu.add_argument("runs", nargs="+", metavar="NAME=RUN_DIR", help="e.g. keys=runs/default")
    cu.add_argument("--out", type=Path, required=True, help="PNG to write (JSON beside it)")
    ga = sub.add_parser("gates", help="the shipped policy's quality gates from two evaluate "
                        "runs (keys every 1 s, clips >= 3 s): without and with random pushes")
    ga.add_argument("no_pushes", type=Path, metavar="RESULTS_DIR", help="evaluate --pushes none")
    ga.add_argument("pushes", type=Path, metavar="PUSHED_RESULTS_DIR",
                    help="evaluate --pushes random:SEED")
    bk = sub.add_parser("bake", help="the sampling planner's physical motion of clips (keys "
                        "every --interval s, the learned reference), one .npz per clip and a "
                        "manifest; resumes where it stopped")
    bk.add_argument("--data", required=True, help="clip cache (.npz) or folder of .bvh files")
    bk.add_argument("--out", type=Path, required=True, help="folder of the bake")
    bk.add_argument("--split", default="", help="a split file: bake one of its sets")
    bk.add_argument("--set", dest="split_set", default="training",
                    help="the split's set to bake (training)")
    bk.add_argument("--interval", type=float, nargs="+", default=[1.0], metavar="S",
                    help="seconds between keys, or a range LO HI drawn per clip (1.0)")
    bk.add_argument("--budget", type=int, default=None, metavar="SAMPLES",
                    help="planner samples per 0.1 s (default: the planner's own)")
    bk.add_argument("--seed", type=int, default=0)
    bk.add_argument("--max-clips", type=int, default=0, help="stop after this many (0: all)")
    bk.add_argument("--feet", choices=("free", "locked"), default="free",
                    help="the learned reference's feet as the model makes them (the planner's "
                         "default), or its stance feet held still")
    bk.add_argument("--kinematic-model", default=None, help="the learned reference's model "
                    "(default: the bundled one)")
    be = sub.add_parser("bench", help="full training loop steps/s beside the physics-only rate")
    be.add_argument("--json", action="store_true", help="print JSON")
    be.add_argument("--config", default=None, help="config (default: default.toml's models "
                    "and PPO on the bundled clip)")
    be.add_argument("--num-envs", type=int, default=0, help="override env.num_envs")
    be.add_argument("--iterations", type=int, default=4, help="timed PPO iterations")
    be.add_argument("--against", default=None, metavar="CONFIG",
                    help="also bench this baseline config, alternated with --config in the same "
                         "run ('default': default.toml's)")
    be.add_argument("--repeats", type=int, default=2,
                    help="with --against: runs of each config, alternated")
    return p


def _progress(desc: str):
    from tqdm import tqdm

    return lambda items: tqdm(items, desc=desc, unit="clip", leave=False)


def cmd_prepare(args) -> int:
    from .data import make_split, retarget_folders, save_cache

    clips = retarget_folders(args.data_dir, args.rig, progress=_progress("retarget"))
    save_cache(clips, args.out)
    print(f"{args.out}: {len(clips)} clips, {clips.total_frames()} frames at 30 fps; "
          f"{len(clips.skipped)} skipped")
    for name, why in clips.skipped:
        print(f"  skipped {name}: {why}")
    if args.split_out:
        _write_split(make_split(clips.names), args.split_out)
    return 0


def _write_split(split: dict, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(split, indent=1) + "\n")
    print(f"{out}: {len(split['training'])} training, {len(split['validation'])} validation "
          "clips")


def _cmu_names(folder: Path) -> tuple[list[str], list[str]]:
    """Names of the BVH files under ``folder`` the core's loader maps (rig auto), and the
    others with the reason."""
    from blender_addon.core.clip import load_bvh_clip

    from .data import _bvh_files

    names, skipped = [], []
    for path in _bvh_files(folder, recursive=True):
        try:
            load_bvh_clip(path, rig="auto")
            names.append(path.stem)
        except Exception as exc:  # noqa: BLE001 - reported, not hidden
            skipped.append(f"{path.name}: {type(exc).__name__}: {exc}")
    return names, skipped


def cmd_split(args) -> int:
    from .data import load_clips, make_split, make_style_split

    names = []
    for item in args.data:
        source = Path(item)
        if source.is_dir():
            names += sorted(p.stem for p in source.iterdir() if p.suffix.lower() == ".bvh")
        else:
            names += list(load_clips(source).names)
    if not args.by_style:
        if args.cmu:
            raise ValueError("--cmu needs --by-style")
        _write_split(make_split(names), args.out)
        return 0
    cmu, skipped = _cmu_names(args.cmu) if args.cmu else ([], [])
    split = make_style_split(names, cmu, cmu_source=str(args.cmu or ""))
    if skipped:
        split["cmu_not_mapped"] = skipped
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(split, indent=1) + "\n")
    print(f"{args.out}: " + ", ".join(f"{v} {k}" for k, v in split["counts"].items())
          + (f"; {len(skipped)} CMU files not mapped" if skipped else ""))
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def cmd_train(args) -> int:
    import torch

    from .checkpoint import load_checkpoint
    from .config import config_from_dict, load_config
    from .runner import Trainer, make_env, world

    rank, size = world()
    if args.config is None and args.resume is not None:
        cfg = config_from_dict(load_checkpoint(args.resume)["config"])
    else:
        cfg = load_config(args.config or CONFIGS / "default.toml")
    run_dir = args.out or Path(cfg.run.out_dir)
    quiet = args.quiet or rank != 0
    env = make_env(cfg, None if quiet else _progress("retarget"))
    trainer = Trainer(env, cfg, run_dir, quiet=quiet)
    if args.resume is not None:
        exact = trainer.resume(args.resume)
        if not quiet:
            print(f"resumed {args.resume} at iteration {trainer.current_learning_iteration}"
                  f"{'' if exact else ' (fresh episodes: other envs or data)'}")
    todo = args.iterations
    if todo is None:
        todo = max(0, cfg.run.max_iterations - trainer.current_learning_iteration)
    if not quiet:
        print(f"training {todo} iterations of {cfg.ppo.num_steps_per_env} x "
              f"{cfg.env.num_envs} x {size} steps on {env.bank.num_frames} frames "
              f"({len(env.bank.names)} clips) -> {run_dir}")
    # SIGTERM (a batch scheduler, `kill`, a background job that ignores Ctrl-C) saves like Ctrl-C
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        trainer.learn(todo)
    except KeyboardInterrupt:
        if rank == 0:
            print(f"interrupted; saved {run_dir / 'interrupted.pt'}", file=sys.stderr)
        return 130
    finally:
        env.close()
        if torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()
    if not quiet:
        print(f"done at iteration {trainer.current_learning_iteration}: {run_dir / 'last.pt'}")
    return 0


def cmd_export(args) -> int:
    from .export import export_checkpoint

    if args.as_fit:
        from .residual import save_checkpoint_fit

        gain = save_checkpoint_fit(args.checkpoint, args.out)
        print(f"{args.out}: the actor as a fit; add it with --correct {args.out}:{gain:g}")
        return 0
    r = export_checkpoint(args.checkpoint, args.out)
    print(f"{r['path']}: {r['spec'].summary()}; ONNX Runtime vs torch max |diff| "
          f"{r['parity_max_abs']:.2e} on {r['batch']} real observations")
    return 0


def cmd_evaluate(args) -> int:
    from .evaluate import evaluate

    m = evaluate(args.policy, args.data, args.out, args.interval, args.pushes, args.baseline,
                 args.split, args.max_clips, args.seed, progress=_progress("evaluate"),
                 kinematic_model=args.kinematic_model, min_seconds=args.min_seconds,
                 assist=args.assist, reference=args.reference, split_set=args.split_set,
                 cmu=args.cmu, budget=args.budget)
    for label, part in ((m.get("split_set") or "", m), ("cmu", m.get("cmu") or {})):
        for role in ("policy", "baseline"):
            if isinstance(part.get(role), dict):  # "baseline" is None with --policy baseline
                a = part[role]["aggregate"]
                print(f"{label:>14} {role:>8} ({m['controllers'][role]}): {a['clips']} clips, "
                      f"falls {100 * a['fall_rate']:.0f} %, key MPJPE "
                      f"{100 * a['key_mpjpe_m']:.1f} cm, in-between MPJPE "
                      f"{100 * a['inbetween_mpjpe_m']:.1f} cm, reward {a['mean_reward']:.3f}")
    if "kinematic" in m:
        k = m["kinematic"]["evaluation"]["methods"]
        print("kinematic: " + ", ".join(f"{x} L2P {k[x]['L2P']:.3f} L2Q {k[x]['L2Q']:.3f} "
                                        f"skate {k[x]['skate_mm_per_frame']:.2f} mm/frame"
                                        for x in ("model", "slerp")))
    print(f"wrote {args.out / 'metrics.json'} and {len(m['plots'])} plots")
    return 0


def cmd_bench(args) -> int:
    from .bench import compare_bench, run_bench
    from .errors import TrainerInputError

    if args.against is None:
        figures = run_bench(args.config, args.iterations, args.num_envs)
        lines = [f"{k}: {v}" for k, v in figures.items()]
    else:
        if args.repeats < 1:
            raise TrainerInputError(f"--repeats {args.repeats}: give 1 or more")
        baseline = None if args.against == "default" else args.against
        figures = compare_bench(args.config, baseline, args.repeats, args.iterations,
                                args.num_envs)
        lines = []
        for name, rates in figures["mean"].items():
            lines.append(f"{name} ({figures['configs'][name]}), mean of {args.repeats} runs:")
            lines += [f"  {k}: {v}" for k, v in rates.items()]
    print(json.dumps(figures, indent=1) if args.json else "\n".join(lines))
    return 0


def cmd_curves(args) -> int:
    from .curves import write_curves
    from .errors import TrainerInputError

    runs = {}
    for item in args.runs:
        name, sep, path = item.partition("=")
        if not sep:
            raise TrainerInputError(f"{item!r}: give runs as NAME=RUN_DIR")
        runs[name] = Path(path)
    print(f"wrote {write_curves(runs, args.out)}")
    return 0


def cmd_gates(args) -> int:
    from .gates import gate_rows, markdown

    runs = [json.loads((d / "metrics.json").read_text()) for d in (args.no_pushes, args.pushes)]
    for d, m in zip((args.no_pushes, args.pushes), runs):
        if not isinstance(m.get("baseline"), dict):
            raise ValueError(f"{d}: evaluated without a baseline; the reward gate needs one")
    print(markdown(gate_rows(*runs)))
    return 0


def cmd_bake(args) -> int:
    from tqdm import tqdm

    from .bake import run_bake
    from .data import load_clips, split_set

    if len(args.interval) not in (1, 2) or min(args.interval) <= 0:
        raise ValueError("--interval takes one positive number of seconds or a range LO HI")
    clips = load_clips(args.data)
    if args.split:
        wanted = set(split_set(args.split, args.split_set))
        clips = clips.select([n for n in clips.names if n in wanted])
    interval = (args.interval[0], args.interval[-1])
    seconds = {n: (len(r) - 1) / 30.0 for n, r in zip(clips.names, clips.root_pos_m)}

    def progress(todo):
        bar = tqdm(total=sum(seconds[clips.names[i]] for i in todo), unit="s", desc="bake",
                   bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s of motion [{elapsed}<"
                              "{remaining}]")
        for i in todo:
            yield i
            bar.update(seconds[clips.names[i]])
        bar.close()

    manifest = run_bake(clips, args.out, interval, args.budget, args.seed, args.kinematic_model,
                        args.max_clips, progress, lock_feet=args.feet == "locked")
    done = manifest["clips"]
    falls = sum(1 for f in done.values() if f["fell"])
    print(f"{args.out}: {len(done)} of {len(clips)} clips baked "
          f"({sum(f['frames'] for f in done.values()) / 30:.0f} s of motion), {falls} fell")
    return 0


COMMANDS = {"prepare": cmd_prepare, "bake": cmd_bake, "split": cmd_split, "train": cmd_train,
            "export": cmd_export, "evaluate": cmd_evaluate, "bench": cmd_bench,
            "curves": cmd_curves, "gates": cmd_gates}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["kinematic"]:  # the learned kinematic in-betweener has its own CLI
        from .kinematic.cli import main as kinematic_main

        return kinematic_main(argv[1:], prog="python -m trainer kinematic")
    args = _parser().parse_args(argv)
    from blender_addon.core.bvh import BvhError
    from blender_addon.core.contract import PolicyError
    from blender_addon.core.keyframes import KeyframeError
    from blender_addon.core.rig_names import RigMappingError
    from blender_addon.core.sim import SimulationBlowUp

    from .errors import TrainerInputError

    try:
        return COMMANDS[args.command](args)
    except SimulationBlowUp as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except (TrainerInputError, BvhError, RigMappingError, KeyframeError, PolicyError,
            ValueError, OSError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
