"""Measure the sampling planner on whole BVH clips, keys every 1 s, fully physical.

    python scripts/planner_eval.py CLIP.bvh ... [--samples 400] [--noise 1.0] [--seconds S]
        [--key-retries N] [--offset-memory RHO] [--lock-feet] [--seed N] [--random-pushes SEED]
        [--refine-samples N [--refine-noise SCALE] [--refine-smooth S] [--refine-memory RHO]]
        [--restarts N] [--restart-above M] [--fall-restarts N]
        [--guide [--policy FILE]]
        [--out results.json]

Per clip: falls, key MPJPE and key root error, in-between MPJPE against the mocap and the keys'
slerp's, foot skate and jerk against the mocap's, penetration, wall time and physics steps;
then the means. The reference is the learned kinematic motion through the keys (the planner's
default), with its slerp fallback; each clip is one ``core.request`` run, as the add-on makes
it. Figures are the ones the gates of the planner issue name.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from blender_addon.core.clip import load_bvh_clip  # noqa: E402
from blender_addon.core.defaults import default_humanoid  # noqa: E402
from blender_addon.core.engine import inbetween_result  # noqa: E402
from blender_addon.core.keyframes import keys_every  # noqa: E402
from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE  # noqa: E402
from blender_addon.core.metrics import motion_metrics  # noqa: E402
from blender_addon.core.motion import without_bind_pose  # noqa: E402
from blender_addon.core.planner import KNEES, NOISE_RAD, PlannerConfig  # noqa: E402
from blender_addon.core.reference import slerp_reference  # noqa: E402
from blender_addon.core.request import InbetweenRequest, RandomPushes, run  # noqa: E402


def evaluate_clip(path: Path, config: PlannerConfig, seconds: float | None,
                  push_seed: int | None, model_file: Path, seed: int = 0,
                  guide: bool = False, policy_file: Path | None = None) -> dict:
    clip = without_bind_pose(load_bvh_clip(path).clip)
    if seconds is not None:
        n = min(clip.num_frames, int(round(seconds * clip.fps)) + 1)
        clip = clip.cut(0, n)
    keys = keys_every(clip, 1.0)
    humanoid = default_humanoid()
    request = InbetweenRequest(
        keys, planner_config=config, kinematic_model_file=str(model_file), seed=seed, guide=guide,
        policy_file=str(policy_file) if policy_file else None,
        random_pushes=RandomPushes(push_seed) if push_seed is not None else None)
    t0 = time.perf_counter()
    res = inbetween_result(run(request))
    wall = time.perf_counter() - t0
    kind = res.report.extra["reference"]
    rep = res.report.to_dict()
    truth = clip.resampled(30.0)  # every figure at 30 fps, whatever the file's rate
    got = motion_metrics(res.clip.resampled(30.0), humanoid, keys, truth)
    mocap = motion_metrics(truth, humanoid)
    slerp = slerp_reference(keys, 30.0)
    slerp_m = motion_metrics(slerp, humanoid, keys, truth)
    return {"clip": path.stem, "duration_s": keys.duration_s, "reference": kind,
            "fell": res.report.fell, "fall_times_s": rep["fall_times_s"],
            "key_mpjpe_m": got["key_mpjpe_m"], "key_root_error_m": got["key_root_error_m"],
            "inbetween_mpjpe_m": got["inbetween_mpjpe_m"],
            "slerp_inbetween_mpjpe_m": slerp_m["inbetween_mpjpe_m"],
            "skate_mm_per_frame": got["skate_mm_per_frame"],
            "mocap_skate_mm_per_frame": mocap["skate_mm_per_frame"],
            "jerk_m_per_s3": got["jerk_m_per_s3"], "mocap_jerk_m_per_s3": mocap["jerk_m_per_s3"],
            "max_penetration_mm": rep["max_penetration_m"] * 1000,
            "penetration_mm_mean": got["penetration_mm_mean"],
            "mocap_penetration_mm_mean": mocap["penetration_mm_mean"], "wall_s": wall,
            **rep["planner"]}


def summary(rows: list[dict]) -> dict:
    mean = lambda k: float(np.mean([r[k] for r in rows]))  # noqa: E731
    return {"clips": len(rows), "falls": sum(r["fell"] for r in rows),
            "key_mpjpe_cm": 100 * mean("key_mpjpe_m"),
            "key_root_error_cm": 100 * mean("key_root_error_m"),
            "inbetween_over_slerp": mean("inbetween_mpjpe_m") / mean("slerp_inbetween_mpjpe_m"),
            "skate_over_mocap": mean("skate_mm_per_frame") / mean("mocap_skate_mm_per_frame"),
            "jerk_over_mocap": mean("jerk_m_per_s3") / mean("mocap_jerk_m_per_s3"),
            "max_penetration_mm": max(r["max_penetration_mm"] for r in rows),
            "mean_penetration_mm": mean("penetration_mm_mean"),
            "wall_s_per_motion_s": sum(r["wall_s"] for r in rows)
            / sum(r["duration_s"] for r in rows),
            "physics_steps_per_motion_s": sum(r["physics_steps"] for r in rows)
            / sum(r["duration_s"] for r in rows)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("clips", nargs="+", type=Path)
    p.add_argument("--samples", type=int, default=PlannerConfig().samples)
    p.add_argument("--noise", type=float, default=PlannerConfig().noise_scale)
    p.add_argument("--knee-noise", type=float, default=None,
                   help="the knees' sampling noise, rad (default: the planner's, "
                        f"{NOISE_RAD[KNEES[0]][0]:g})")
    p.add_argument("--key-retries", type=int, default=PlannerConfig().key_retries)
    p.add_argument("--lock-feet", action="store_true",
                   help="follow the learned reference with its stance feet held still")
    p.add_argument("--lock-max-speed", type=float, default=PlannerConfig().lock_max_speed_m_s,
                   help="with --lock-feet: root speed, m/s, above which the feet are not held")
    p.add_argument("--offset-memory", type=float, default=PlannerConfig().offset_memory)
    p.add_argument("--segment-steps", type=int, default=PlannerConfig().segment_steps,
                   help="control steps per planned segment (30 Hz)")
    p.add_argument("--contact-timeconst", type=float, default=PlannerConfig().contact_timeconst_s,
                   help="contact time constant of the planner's simulation, s")
    p.add_argument("--refine-samples", type=int, default=PlannerConfig().refine_samples,
                   help="samples per segment of a second, smoother pass (0: none)")
    p.add_argument("--refine-noise", type=float, default=PlannerConfig().refine_noise_scale)
    p.add_argument("--refine-smooth", type=float, default=PlannerConfig().refine_smooth_s,
                   help="seconds (Gaussian sigma) over which the first plan's offsets are "
                   "low-passed")
    p.add_argument("--refine-memory", type=float, default=PlannerConfig().refine_offset_memory,
                   help="the second pass's offset memory")
    p.add_argument("--refine-jerk", type=float, default=PlannerConfig().refine_jerk,
                   help="weight of the second pass's jerk cost")
    p.add_argument("--refine-jerk-share", type=float,
                   default=PlannerConfig().refine_jerk_kept_share,
                   help="share of the second pass's kept states chosen with its jerk cost")
    p.add_argument("--kept", type=int, default=PlannerConfig().kept,
                   help="states kept per segment (0: samples / 10)")
    p.add_argument("--restarts", type=int, default=PlannerConfig().restarts,
                   help="whole plans per clip at most, from consecutive seeds, the closest to "
                        "the keys kept")
    p.add_argument("--restart-above", type=float, default=PlannerConfig().restart_above_m,
                   help="key MPJPE (m) a plan must miss by for another to be made (0: always)")
    p.add_argument("--fall-restarts", type=int, default=PlannerConfig().fall_restarts,
                   help="further whole plans, beyond --restarts, while every plan fell")
    p.add_argument("--guided-jerk", type=float, default=PlannerConfig().guided_jerk,
                   help="weight of a jerk cost in a guided plan's selection")
    p.add_argument("--guided-share", type=float, default=PlannerConfig().guided_share,
                   help="samples of the first, policy-guided plan as a share of --samples "
                        "(0: none)")
    p.add_argument("--guided-noise", type=float, default=PlannerConfig().guided_noise_scale,
                   help="the guided first plan's sampling noise as a share of --noise")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seconds", type=float, default=None, help="cut each clip to this length")
    p.add_argument("--random-pushes", type=int, default=None, metavar="SEED")
    p.add_argument("--kinematic-model", type=Path, default=DEFAULT_KINEMATIC_FILE,
                   help="the learned reference's model (default: the bundled one)")
    p.add_argument("--guide", action="store_true",
                   help="a policy corrects the planner's base from each candidate's state")
    p.add_argument("--policy", type=Path, default=None,
                   help="the guide's policy file (default: the bundled one)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    config = PlannerConfig(samples=args.samples, noise_scale=args.noise,
                           key_retries=args.key_retries, offset_memory=args.offset_memory,
                           contact_timeconst_s=args.contact_timeconst,
                           knee_noise_rad=args.knee_noise, lock_feet=args.lock_feet,
                           lock_max_speed_m_s=args.lock_max_speed,
                           segment_steps=args.segment_steps,
                           refine_samples=args.refine_samples,
                           refine_noise_scale=args.refine_noise,
                           refine_smooth_s=args.refine_smooth,
                           refine_offset_memory=args.refine_memory,
                           refine_jerk=args.refine_jerk,
                           refine_jerk_kept_share=args.refine_jerk_share,
                           kept=args.kept, restarts=args.restarts,
                           restart_above_m=args.restart_above,
                           fall_restarts=args.fall_restarts, threads=args.threads,
                           guided_share=args.guided_share, guided_jerk=args.guided_jerk,
                           guided_noise_scale=args.guided_noise)
    rows = []
    for path in args.clips:
        row = evaluate_clip(path, config, args.seconds, args.random_pushes, args.kinematic_model,
                            args.seed, args.guide, args.policy)
        rows.append(row)
        print(f"{row['clip']}: {row['duration_s']:.1f} s, falls {row['fall_times_s'] or 'none'}, "
              f"key {100 * row['key_mpjpe_m']:.1f} cm (root {100 * row['key_root_error_m']:.1f}), "
              f"in-between {100 * row['inbetween_mpjpe_m']:.1f} cm (slerp "
              f"{100 * row['slerp_inbetween_mpjpe_m']:.1f}), skate {row['skate_mm_per_frame']:.1f} "
              f"(mocap {row['mocap_skate_mm_per_frame']:.1f}), jerk {row['jerk_m_per_s3']:.0f} "
              f"(mocap {row['mocap_jerk_m_per_s3']:.0f}), {row['wall_s']:.1f} s", flush=True)
        if args.out:
            args.out.write_text(json.dumps({"config": vars(args) | {"clips": None},
                                            "rows": rows, "summary": summary(rows)},
                                           indent=1, default=str))
    print(json.dumps(summary(rows), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
