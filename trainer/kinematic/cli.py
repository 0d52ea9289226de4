"""``python -m trainer kinematic {prepare,train,export,evaluate}`` (``trainer.cli`` hands
``kinematic ...`` here; ``python -m trainer.kinematic ...`` is the same): thin adapters.

Exit codes: 0 success, 2 bad input (one line on stderr). ``train`` checkpoints
``OUT/last.pt`` every ``--checkpoint-every`` steps; ``--resume OUT/last.pt`` continues it.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from dataclasses import fields
from pathlib import Path

from .config import ModelConfig, TrainConfig, from_overrides

DEFAULT_OUT = "runs/kinematic"
SHIPPED = "blender_addon/assets/kinematic.onnx"


def _add_fields(p: argparse.ArgumentParser, cls, skip=()) -> None:
    for f in fields(cls):
        if f.name in skip:
            continue
        kind = type(f.default)
        if kind is tuple:
            p.add_argument(f"--{f.name.replace('_', '-')}", type=int, nargs=2, default=None,
                           metavar=("LO", "HI"), help=f"default {f.default[0]} {f.default[1]}")
        else:
            p.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=None,
                           help=f"default {f.default}")


def build_parser(prog: str = "python -m trainer.kinematic") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description="Learned kinematic in-betweener: "
                                "train on mocap, export to ONNX, evaluate beside slerp.")
    sub = p.add_subparsers(dest="command", required=True)
    pr = sub.add_parser("prepare", help="retarget a BVH folder onto the default humanoid at "
                        "30 fps once and cache it (.npz) for train / export / evaluate")
    pr.add_argument("source", nargs="+", help="folders of BVH files (e.g. the Bandai-Namco "
                    "ds-2 and ds-1 folders: one cache of both)")
    pr.add_argument("--out", default=TrainConfig.data, help=f"cache (default {TrainConfig.data})")
    pr.add_argument("--rig", default="auto")
    tr = sub.add_parser("train", help="train on the training split; writes OUT/model.pt and "
                        "OUT/train_log.json")
    _add_fields(tr, TrainConfig)
    _add_fields(tr, ModelConfig)
    tr.add_argument("--resume", default=None, metavar="CKPT", help="continue from a resumable "
                    "checkpoint (OUT/last.pt, written every --checkpoint-every steps); give the "
                    "same options as the first call")
    ex = sub.add_parser("export", help="export a checkpoint to ONNX (contract in the metadata) "
                        "and check parity with torch on real gaps")
    ex.add_argument("--checkpoint", default=f"{DEFAULT_OUT}/model.pt")
    ex.add_argument("--out", default=SHIPPED, help=f"ONNX file (default {SHIPPED})")
    ex.add_argument("--data", default=TrainConfig.data, help="clips for the parity check")
    ex.add_argument("--split", default=TrainConfig.split)
    ev = sub.add_parser("evaluate", help="L2P, L2Q, NPSS, foot skate and penetration on the "
                        "validation split, model vs slerp; writes metrics.json, the plot and the "
                        "results page")
    ev.add_argument("--model", default=SHIPPED, help="ONNX file to evaluate")
    ev.add_argument("--data", default=TrainConfig.data)
    ev.add_argument("--split", default=TrainConfig.split)
    ev.add_argument("--set", nargs="+", default=["validation"], dest="sets",
                    choices=("validation", "heldout_styles", "training"), metavar="SET",
                    help="sets of the split to evaluate, each reported on its own: validation "
                    "(default), heldout_styles (style split only), training")
    ev.add_argument("--cmu", default=None, metavar="FOLDER", help="also evaluate the CMU clips "
                    "in FOLDER and its subfolders (any rig the core maps; or a cache .npz) as "
                    "the set 'cmu'")
    ev.add_argument("--by-dataset", action="store_true", help="also report each set's "
                    "Bandai-Namco datasets (dataset-1, dataset-2) on their own")
    ev.add_argument("--interval", type=float, default=1.0, help="seconds between keys")
    ev.add_argument("--out", default=DEFAULT_OUT, help="folder for metrics.json and the plot")
    ev.add_argument("--train-log", default=f"{DEFAULT_OUT}/train_log.json",
                    help="training log to quote (skipped if missing)")
    ev.add_argument("--results-md", default="docs/results.md",
                    help="results page whose 'Kinematic in-betweener' section to write ('' to "
                    "skip); its plot goes beside it")
    return p


def cmd_prepare(args) -> int:
    from trainer.data import retarget_folders, save_cache

    clips = retarget_folders(args.source, args.rig)
    save_cache(clips, args.out)
    print(f"{args.out}: {len(clips)} clips, {clips.total_frames()} frames at 30 fps; "
          f"{len(clips.skipped)} skipped" + "".join(f"\n  {n}: {r}" for n, r in clips.skipped))
    return 0


def cmd_train(args) -> int:
    from .train import run_train

    vals = vars(args)
    tcfg = from_overrides(TrainConfig, {f.name: (tuple(vals[f.name]) if isinstance(
        vals[f.name], list) else vals[f.name]) for f in fields(TrainConfig)})
    mcfg = from_overrides(ModelConfig, {f.name: vals[f.name] for f in fields(ModelConfig)})
    run_train(tcfg, mcfg, resume=args.resume, command=args.command_line)
    return 0


def _validation(data: str, split: str, required: bool = True):
    from .train import split_clips

    train, val, _ = split_clips(TrainConfig(data=data, split=split))
    if val is None and required:
        raise ValueError(f"the split leaves no validation clip in {data}")
    return train, val


def cmd_export(args) -> int:
    from blender_addon.core.defaults import default_humanoid

    from .export import licence_note, run_export, write_licence_note
    from .train import validation_batches

    train, val = _validation(args.data, args.split, required=False)
    b = validation_batches(val or train, default_humanoid().skeleton, 30, limit=256)[0]
    note = licence_note(train.names)
    res = run_export(args.checkpoint, args.out, (b.features, b.tau), note)
    out = Path(args.out).resolve()
    if out == Path(SHIPPED).resolve() or out.parent.name == "candidates":
        res["licence_note"] = str(write_licence_note(args.out, note))
    print(json.dumps(res, indent=1))
    if res["parity_max_abs"] > 1e-4:
        print(f"error: ONNX and torch differ by {res['parity_max_abs']:.2e} (> 1e-4)",
              file=sys.stderr)
        return 1
    return 0


def _eval_sets(data: str, split: str, names, cmu: str | None, by_dataset: bool = False):
    """(training clips, {set name: clips}) for ``evaluate``."""
    from trainer.data import load_clips, load_cmu, split_set

    from .train import split_clips

    train, val, _ = split_clips(TrainConfig(data=data, split=split))
    sets = {}
    for name in names:
        if name == "validation":
            if val is None:
                raise ValueError(f"the split leaves no validation clip in {data}")
            sets[name] = val
        elif name == "training":
            sets[name] = train
        else:
            wanted = set(split_set(split, name))
            every = load_clips(data)
            chosen = [n for n in every.names if n in wanted]
            if not chosen:
                raise ValueError(f"no clip of the {name!r} set of {split} is in {data}")
            sets[name] = every.select(chosen)
    if by_dataset:  # each Bandai-Namco dataset of a set on its own too
        for name, clips in list(sets.items()):
            prefixes = sorted({n.split("_", 1)[0] for n in clips.names})
            for pre in prefixes if len(prefixes) > 1 else ():
                sets[f"{name}/{pre}"] = clips.select(
                    [n for n in clips.names if n.split("_", 1)[0] == pre])
    if cmu:
        sets["cmu"] = load_cmu(cmu)
    return train, sets


def cmd_evaluate(args) -> int:
    from blender_addon.core.defaults import default_humanoid

    from .evaluate import run_evaluate
    from .report import write_outputs

    train, sets = _eval_sets(args.data, args.split, args.sets, args.cmu, args.by_dataset)
    first = next(iter(sets))
    tl = Path(args.train_log) if args.train_log else None
    res = run_evaluate(args.model, train, sets[first], default_humanoid().skeleton,
                       args.interval, train_log=tl if tl and tl.is_file() else None,
                       set_name=first, more_sets={k: v for k, v in sets.items() if k != first})
    res |= {"data": args.data, "split": args.split, "evaluate_command": args.command_line}
    write_outputs(res, args.out, args.results_md or None)
    print(json.dumps({"speed": res["speed"], "acceptance": res["acceptance"],
                      "sets": {k: {"clips": v["clips"], "gaps": v["gaps"],
                                   "methods": v["methods"]} for k, v in res["sets"].items()},
                      "gates_issue_13": res["gates_issue_13"]}, indent=1))
    return 0


COMMANDS = {"prepare": cmd_prepare, "train": cmd_train, "export": cmd_export,
            "evaluate": cmd_evaluate}


def main(argv: list[str] | None = None, prog: str = "python -m trainer.kinematic") -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(prog).parse_args(argv)
    args.command_line = f"{prog} {shlex.join(argv)}"
    from blender_addon.core.contract import PolicyError
    from trainer.errors import TrainerInputError

    try:
        return COMMANDS[args.command](args)
    except (TrainerInputError, PolicyError, ValueError, OSError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
