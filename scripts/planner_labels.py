"""The planner's corrections on a policy's own states (DAgger-style labels), and how much of
them the state decides.

    python scripts/planner_labels.py CLIP.bvh ... --out DIR [--seconds 4] [--every 0.1]
        [--horizon 0.5] [--seeds 0 1] [--label chosen|improvement] [--candidates 256]
        [--samples 550] [--policy FILE] [--threads 1] [--random-pushes SEED] [--speed LO HI]
    python scripts/planner_labels.py --fit DIR
    python scripts/planner_labels.py CLIP.bvh ... --evaluate [--correct DIR:GAIN ...]
    python scripts/planner_labels.py --fit-mlp DIR [DIR ...] --out FIT.npz
    python scripts/planner_labels.py --export FILE.onnx --correct DIR:GAIN ...
    python scripts/planner_labels.py --distil DIR ... --correct DIR:GAIN ... --out FIT.npz

Per clip (keys every 1 s, the learned reference, assist 0): the policy drives the body; from
every ``--every`` s of its run until 0.4 s before its fall, the planner, guided by the same
policy, plans ``--horizon`` s on at each seed. A label is the first 0.1 s segment's chosen
offset over the policy's PD targets, in units of the sampling noise, on the sampled joints:
what the search would add to the policy there. With ``--label improvement`` it is instead the
policy's one-step improvement there (``core.improvement``: ``--candidates`` offsets held for
0.1 s, the policy alone to the horizon, weighted by the planner's cost). With
``--random-pushes`` the policy's run is pushed at random and the windows feel the same pushes; with
``--speed LO HI`` each clip is played at its own speed in [LO, HI] (slowed walks). One
``DIR/<clip>.npz`` per clip (the policy's observation at each state too); clips already there
are skipped, so a run resumes.

``--correct DIR:GAIN`` (repeatable) drives and guides with the policy plus a ridge fit of
DIR's labels × GAIN (``FIT.npz:GAIN``: a saved fit, e.g. ``--fit-mlp``'s): label the corrected
policy's own states and fit again, and that is DAgger's loop; ``--evaluate`` only runs the
(corrected) policy on the clips and prints the time to its fall; ``--export`` writes it as one
policy file (the fits folded into the graph); ``--distil`` fits one network to the whole
stack's correction on the label folders' states, to use as one ``--correct FIT.npz:1``.

``--fit`` reads them all: the labels' power (1 = the sampling noise), the part two seeds
share (the state-decided part; the rest is the search's chance), and a ridge regression from
the observation fitted on the other clips, scored on each clip in turn.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import zlib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from blender_addon.core.clip import load_bvh_clip  # noqa: E402
from blender_addon.core.defaults import (  # noqa: E402
    CONTROL_HZ,
    default_humanoid,
)
from blender_addon.core.engine import inbetween, planner_inputs  # noqa: E402
from blender_addon.core.improvement import improvement  # noqa: E402
from blender_addon.core.keyframes import keys_every  # noqa: E402
from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE  # noqa: E402
from blender_addon.core.motion import KeyframeError, without_bind_pose  # noqa: E402
from blender_addon.core.planner import (  # noqa: E402
    PlannerConfig,
    SamplingPlanner,
    sampling_noise_rad,
)
from blender_addon.core.request import InbetweenRequest, prepare  # noqa: E402
from blender_addon.core.sim import push_seed  # noqa: E402
from trainer.correction import (  # noqa: E402
    CorrectedPolicy,
    distil_targets,
    label_parts,
    parse_correction,
    ridge_fit,
    save_fit,
    stacked,
)

# the policy every label folder here was made on (the add-on's own may be a corrected one)
BASE_POLICY_FILE = Path(__file__).resolve().parent.parent / "trainer/labels/base_policy.onnx"
BEFORE_FALL_S = 0.4  # states this close to the policy's fall are lost: every plan dead-ends


def _clip_push_seed(path: Path, args) -> int | None:
    """``--random-pushes``: each clip's own random schedule, the same on every run."""
    if args.random_pushes is None:
        return None
    return push_seed(args.random_pushes, zlib.crc32(path.stem.encode()))


def _drive(keys, args, random_push_seed: int | None = None):
    """(the request's plan, the driving policy, its stepped run) at assist 0, pushed at
    random where a seed is given."""
    request = InbetweenRequest(keys, controller="policy", policy_file=str(args.policy),
                               kinematic_model_file=str(DEFAULT_KINEMATIC_FILE),
                               reference="kinematic")
    plan = prepare(request)
    policy = plan.controller
    if args.fits:
        policy = CorrectedPolicy(policy, args.fits, sampling_noise_rad(plan.humanoid,
                                                                       PlannerConfig()))
    return plan, policy, inbetween(keys, controller=policy, humanoid=plan.humanoid,
                                   reference=plan.reference, random_push_seed=random_push_seed)


def _clip_speed(path: Path, args) -> float:
    """``--speed LO HI``: each clip's own playback speed, drawn evenly in [LO, HI] from its
    name, the same on every run (1 without the option)."""
    if args.speed is None:
        return 1.0
    lo, hi = args.speed
    return lo + (hi - lo) * (zlib.crc32(path.stem.encode()) % 10007) / 10006


def _keys(path: Path, seconds: float, speed: float = 1.0):
    clip = without_bind_pose(load_bvh_clip(path).clip)
    if speed != 1.0:
        clip = clip.played_at(speed)
    clip = clip.cut(0, min(clip.num_frames, int(round(seconds * clip.fps)) + 1))
    return keys_every(clip, 1.0)


def evaluate(paths: list[Path], args) -> None:
    """Each clip's time to the (corrected) policy's fall, then the mean."""
    times, falls = [], 0
    for path in paths:
        keys = _keys(path, args.seconds, _clip_speed(path, args))
        fall = _drive(keys, args, _clip_push_seed(path, args))[2].report.fall_times_s
        times.append(fall[0] if fall else float(keys.times_s[-1] - keys.times_s[0]))
        falls += bool(fall)
        print(f"{path.stem}: {'fell at' if fall else 'stood for'} {times[-1]:.2f} s", flush=True)
    print(f"falls {falls}/{len(times)}, mean time to the fall or the end {np.mean(times):.2f} s")


def export(args) -> None:
    """The corrected policy as one ONNX file (``trainer.correction_export``)."""
    if not args.fits:
        raise SystemExit("--export needs one --correct DIR:GAIN or more")
    from trainer.correction_export import export_corrected

    obs = np.concatenate([fit.probe_obs for _, fit in args.fits])
    done = export_corrected(args.policy, args.fits, sampling_noise_rad(default_humanoid(),
                                                                       PlannerConfig()),
                            args.export, obs)
    print(f"wrote {done['path']}: correction rms {done['correction_rms']:.4f} (action units) "
          f"on {len(obs)} labelled states, ONNX parity {done['parity_max_abs']:.2g}")


def fit_mlp_file(folders: list[Path], out: Path) -> None:
    """``--fit-mlp``: the MLP fit of the folders' labels (seeds averaged), saved for --correct."""
    from trainer.correction_mlp import fit_mlp

    obs, labels = stacked(label_parts(*folders))
    save_fit(fit_mlp(obs, labels.mean(1)), out)
    print(f"wrote {out}: an MLP fit of {len(obs)} states of {' + '.join(map(str, folders))}")


def distil_file(folders: list[Path], fits: list, out: Path) -> None:
    """``--distil``: one MLP for the ``--correct`` stack, on every folder's states."""
    from trainer.correction_mlp import distil_mlp

    obs, target = distil_targets(folders, fits)
    net = distil_mlp(obs, target)
    z_clip = fits[0][1].z_clip
    predicted = dataclasses.replace(net, z_clip=z_clip).predict(obs)
    r2 = 1 - np.sum((predicted - target) ** 2) / np.sum((target - target.mean(0)) ** 2)
    save_fit(net, out)
    print(f"wrote {out}: {len(fits)} fits distilled on {len(obs)} states of {len(folders)} "
          f"folders, R² {r2:.3f} (with the inputs clipped at ±{z_clip:g} sd)")


def label_clip(path: Path, args) -> dict:
    speed = _clip_speed(path, args)
    keys = _keys(path, args.seconds, speed)
    pushes_seed = _clip_push_seed(path, args)
    plan, policy, driven = _drive(keys, args, pushes_seed)
    fall = driven.report.fall_times_s
    config = PlannerConfig(samples=args.samples, restarts=1, fall_restarts=0, key_retries=0,
                           max_backtracks=2, backtrack_growth=1.0, threads=args.threads)
    planner = SamplingPlanner(plan.humanoid, config, guide_policy=policy)
    # the labels' windows feel the pushes the policy's run felt
    inputs = planner_inputs(keys, planner, plan.humanoid, plan.reference, driven.report.pushes)
    sampled = planner.sigma > 0
    last = inputs.steps - config.segment_steps  # a window needs a whole segment
    end = int((fall[0] - BEFORE_FALL_S) * CONTROL_HZ) if fall else last
    every = max(1, int(round(args.every * CONTROL_HZ)))
    horizon = int(round(args.horizon * CONTROL_HZ))
    rows = {"t_s": [], "obs": [], "labels": [], "dead_ends": [], "wall_s": []}
    for k in range(every, end, every):
        t0 = time.perf_counter()
        window = inputs.window(k, horizon)
        labels, dead = [], []
        for seed in args.seeds:
            if args.label == "improvement":
                offset = improvement(planner, driven.sim_qpos[k], driven.sim_qvel[k],
                                     args.candidates, seed, **window)
                dead.append(0)
            else:
                *_, planned = planner.plan(driven.sim_qpos[k], driven.sim_qvel[k], seed=seed,
                                           **window)
                offset = planned.offsets[0]
                dead.append(len(planned.stats.dead_ends_s))
            labels.append(offset[sampled] / planner.sigma[sampled])
        state = planner.start_state(driven.sim_qpos[k], driven.sim_qvel[k])
        rows["obs"].append(window["guide"].observation(state[None], 0)[0])
        rows["t_s"].append(k / CONTROL_HZ)
        rows["labels"].append(labels)
        rows["dead_ends"].append(dead)
        rows["wall_s"].append(time.perf_counter() - t0)
    out = {name: np.asarray(v, dtype=np.float32 if name == "obs" else None)
           for name, v in rows.items()}
    return {**out, "policy_fall_s": np.float64(fall[0] if fall else -1.0),
            "seeds": np.asarray(args.seeds), "label": np.asarray(args.label),
            "horizon_s": np.float64(args.horizon), "speed": np.float64(speed),
            "push_seed": np.int64(-1 if pushes_seed is None else pushes_seed),
            "push_start_s": np.asarray([p.start_s for p in driven.report.pushes], np.float64)}


def fit(folder: Path) -> None:
    parts = label_parts(folder)
    obs, lab = stacked(parts)
    clip = np.concatenate([np.full(len(p["t_s"]), i) for i, p in enumerate(parts)])
    to_fall = np.concatenate([np.where(p["policy_fall_s"] > 0, p["policy_fall_s"] - p["t_s"],
                                       np.inf) for p in parts])
    a, b = lab[:, 0], lab[:, 1]
    power = 0.5 * (np.mean(a**2) + np.mean(b**2))
    shared = np.mean(a * b)
    print(f"{len(obs)} states of {len(parts)} clips; label power {power:.3f} (sampling noise "
          f"1), shared by two seeds {shared:.3f}: the state decides {shared / power:.1%}")
    for lo, hi in ((0.0, 0.7), (0.7, 1.2), (1.2, np.inf)):
        m = (to_fall > lo) & (to_fall <= hi)
        if m.any():
            p = 0.5 * (np.mean(a[m]**2) + np.mean(b[m]**2))
            print(f"  {lo}-{hi} s before the policy's fall: {m.sum()} states, shared "
                  f"{np.mean(a[m] * b[m]):.3f} of {p:.3f}")
    if len(parts) < 2:
        print("  (the regression needs two clips or more: it is scored on clips it did not see)")
        return
    for lam in (0.1, 1.0, 10.0, 100.0):
        err = total = 0.0
        for c in np.unique(clip):
            train, test = clip != c, clip == c
            predicted = ridge_fit(obs[train], lab[train].mean(1), lam).predict(obs[test])
            err += float(np.sum((lab[test] - predicted[:, None]) ** 2))
            total += float(np.sum(lab[test] ** 2))
        print(f"  ridge λ {lam:g}, held-out clips: R² {1 - err / total:+.3f} of one seed's label "
              f"(the state-decided ceiling {shared / power:.3f})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("clips", nargs="*", type=Path)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--fit", type=Path, help="a folder of labels to measure")
    ap.add_argument("--fit-mlp", type=Path, nargs="+", metavar="DIR", help="fit a small MLP "
                    "to the folders' labels together and save it to --out FIT.npz (needs "
                    "torch: the trainer's venv)")
    ap.add_argument("--distil", type=Path, nargs="+", metavar="DIR",
                    help="fit one MLP to the --correct stack on these folders' states and save "
                    "it to --out FIT.npz (the trainer's venv)")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--every", type=float, default=0.1)
    ap.add_argument("--horizon", type=float, default=0.5)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--label", choices=("chosen", "improvement"), default="chosen",
                    help="chosen: the guided plan's first offset; improvement: the cost-weighted "
                    "mean of --candidates offsets held 0.1 s, the policy alone after "
                    "(core/improvement.py)")
    ap.add_argument("--candidates", type=int, default=256)
    ap.add_argument("--samples", type=int, default=550)
    ap.add_argument("--policy", type=Path, default=BASE_POLICY_FILE,
                    help="ONNX policy the corrections are added to (default: the one every "
                    "label folder here was made on, trainer/labels/base_policy.onnx)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--correct", action="append", default=[], metavar="DIR:GAIN",
                    help="add the ridge fit of DIR's labels × GAIN to the policy (repeatable: "
                    "DAgger's rounds, each labelled on the policy corrected by the ones before)")
    ap.add_argument("--z-clip", type=float, default=0.0, metavar="SD",
                    help="clip each fit's standardised inputs at ±SD (0: no clip)")
    ap.add_argument("--random-pushes", type=int, default=None, metavar="SEED",
                    help="push the driving policy at random (150-300 N, 0.2 s, every 2-4 s; "
                    "each clip its own schedule from SEED), the labels' windows too")
    ap.add_argument("--speed", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                    help="play each clip at its own speed in [LO, HI] (0.5: half speed), "
                         "drawn from its name")
    ap.add_argument("--evaluate", action="store_true",
                    help="only run the (corrected) policy on the clips: time to its fall")
    ap.add_argument("--export", type=Path, metavar="FILE.onnx",
                    help="write the policy with the --correct fits folded into its graph")
    args = ap.parse_args(argv)
    if args.speed is not None and not 0 < args.speed[0] <= args.speed[1]:
        ap.error(f"--speed needs 0 < LO <= HI, not {args.speed[0]:g} {args.speed[1]:g}")
    # once per run, not per clip: a ridge fit reads its whole label folder
    args.fits = [parse_correction(c, args.z_clip) for c in args.correct]
    if args.fit:
        fit(args.fit)
        return 0
    if args.fit_mlp:
        if not args.out:
            ap.error("--fit-mlp needs --out FIT.npz")
        fit_mlp_file(args.fit_mlp, args.out)
        return 0
    if args.distil:
        if not args.out:
            ap.error("--distil needs --out FIT.npz")
        distil_file(args.distil, args.fits, args.out)
        return 0
    if args.export:
        export(args)
        return 0
    if args.evaluate:
        if not args.clips:
            ap.error("--evaluate needs clips")
        evaluate(args.clips, args)
        return 0
    if not args.out or not args.clips:
        ap.error("give clips and --out, or --fit DIR")
    if len(args.seeds) < 2:
        ap.error("--seeds needs two or more: the seeds' agreement is the measurement")
    args.out.mkdir(parents=True, exist_ok=True)
    for path in args.clips:
        target = args.out / f"{path.stem}.npz"
        if target.exists():
            continue
        t0 = time.perf_counter()
        try:
            labelled = label_clip(path, args)
        except KeyframeError as err:  # a clip under 1 s has one key
            print(f"{path.stem}: skipped ({err})", flush=True)
            continue
        np.savez_compressed(target, **labelled)
        print(f"{path.stem}: {len(labelled['t_s'])} states, policy fall "
              f"{float(labelled['policy_fall_s']):.2f} s, {time.perf_counter() - t0:.0f} s",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
