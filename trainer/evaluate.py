"""``trainer evaluate``: run the core's in-between request over clips, write metrics and plots.

Keys every ``interval`` seconds are taken from each clip; the controller (an exported ONNX
policy file, "planner": the sampling planner, or "tracker"/"baseline": the key tracker)
in-betweens them, and so does the comparison baseline, each as one ``core.request`` run: the
same choices of reference, pushes and seeds as the add-on's. ``reference`` "slerp" feeds a
tracking policy the keys' interpolation (the paper's baseline). Writes ``metrics.json`` (per
clip and aggregated, for the policy and the baseline) and PNG plots, among them
``figure3.png``. Given a kinematic model, ``metrics.json`` also holds its figures beside slerp
on the same clips under "kinematic" (``trainer.kinematic.evaluate``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from blender_addon.core.defaults import default_humanoid
from blender_addon.core.engine import inbetween_result
from blender_addon.core.keyframes import keys_every
from blender_addon.core.kinematics import QposLayout
from blender_addon.core.motion import Motion
from blender_addon.core.request import InbetweenRequest, RandomPushes, load_policy, run

from .data import ClipSet, held_out_names, load_clips, load_cmu, read_split
from .data import split_set as names_of_set
from .metrics import aggregate, binned_curve, clip_metrics, phase_of_frames


def controller_fields(which: str, budget: int | None = None) -> dict:
    """The request's controller for "baseline"/"tracker" (the key tracker), "planner", or an
    ONNX policy file (checked against this build's contract here, before any clip runs)."""
    if which in ("baseline", "tracker"):
        return {"controller": "tracker"}
    if which == "planner":
        return {"controller": "planner", "budget": budget}
    load_policy(which)
    return {"controller": "policy", "policy_file": str(which)}


def parse_pushes(spec: str | None):
    """(pushes, random seed): "none", "random:SEED", or push specs joined by ';'."""
    if not spec or spec == "none":
        return [], None
    if spec.startswith("random"):
        _, _, seed = spec.partition(":")
        try:
            return [], int(seed or 0)
        except ValueError:
            raise ValueError(f"--pushes {spec!r}: expected random:SEED with an integer SEED"
                             ) from None
    from blender_addon.cli_args import parse_push

    return [parse_push(s) for s in spec.split(";") if s.strip()], None


def run_clip(name, root, rot, fields, interval_s, pushes, push_seed, seed, model, layout,
             assist=0.0, reference="slerp", kinematic_model=None):
    humanoid = default_humanoid()
    clip = Motion.at_rate(root, rot, 30.0, humanoid.skeleton, name)
    keys = keys_every(clip, interval_s)
    key_frames = np.round(keys.times_s * 30).astype(int)
    request = InbetweenRequest(
        keys, **fields, reference=reference, kinematic_model_file=kinematic_model,
        assist=assist, pushes=tuple(pushes), seed=seed,
        random_pushes=RandomPushes(push_seed) if push_seed is not None else None)
    t0 = time.perf_counter()
    res = inbetween_result(run(request))
    wall = time.perf_counter() - t0
    sim = res.sim_clip
    n = sim.num_frames
    slerp_root, slerp_rot = keys.sample(np.arange(n) / 30.0)
    figures, reward = clip_metrics(humanoid.skeleton, model, layout, key_frames,
                                   sim.root_pos_m, sim.local_quat_wxyz, root[:n], rot[:n],
                                   slerp_root, slerp_rot)
    rep = res.report
    figures.update(clip=name, controller=rep.controller, fell=rep.fell,
                   fall_time_s=rep.fall_times_s[0] if rep.fell else None,
                   wall_time_s=wall, realtime_factor=(n - 1) / 30.0 / max(wall, 1e-9))
    return figures, reward, phase_of_frames(key_frames, n)


def kinematic_figures(model_path: str | Path, every: ClipSet, clips: ClipSet,
                      interval_s: float, split: str = "", set_name: str = "validation",
                      more_sets: dict | None = None) -> dict:
    """The kinematic model's evaluation beside slerp on ``clips`` (and ``more_sets``); L2P is
    normalised over the split's training clips in ``every`` (without a split: the clips of
    ``every`` not evaluated), or over ``clips`` if there are none."""
    from .kinematic.evaluate import run_evaluate

    held_out = held_out_names(read_split(split)) if split else set(clips.names)
    rest = [n for n in every.names if n not in held_out]
    return run_evaluate(model_path, every.select(rest) if rest else clips, clips,
                        default_humanoid().skeleton, interval_s, log=lambda *_: None,
                        set_name=set_name, more_sets=more_sets)


def evaluate(policy: str, data: str, out: str | Path, interval_s: float = 1.0,
             pushes: str | None = None, baseline: str = "tracker", split: str = "",
             max_clips: int = 0, seed: int = 0, progress=None, min_seconds: float = 0.0,
             kinematic_model: str | None = None, assist: float = 0.0,
             reference: str = "slerp", split_set: str = "validation",
             cmu: str | Path | None = None, budget: int | None = None) -> dict:
    """``split_set``: which set of ``split`` to evaluate (validation, heldout_styles,
    training). ``cmu``: a folder (or cache) of CMU clips evaluated the same way and reported
    separately under "cmu". ``budget``: the planner's samples per segment (None: its
    default)."""
    clips: ClipSet = load_clips(data)
    every = clips
    if split:
        wanted = set(names_of_set(split, split_set))
        clips = clips.select([n for n in clips.names if n in wanted])

    def usable(c: ClipSet, what: str) -> ClipSet:
        if min_seconds > 0:  # the quality gates are measured on clips of at least 3 s
            c = c.select([n for i, n in enumerate(c.names)
                          if (len(c.root_pos_m[i]) - 1) / 30.0 >= min_seconds])
        if not c.names:
            raise ValueError(f"no clips of {what} left to evaluate (at least "
                             f"{min_seconds:g} s)")
        return c.select(c.names[:max_clips]) if max_clips else c

    clips = usable(clips, f"{data} (split {split or 'none'}, set {split_set})")
    cmu_clips = usable(load_cmu(cmu), str(cmu)) if cmu else None
    push_list, push_seed = parse_pushes(pushes)
    runs = {"policy": controller_fields(policy, budget)}
    if policy not in ("baseline", "tracker") and baseline != "none":
        runs["baseline"] = controller_fields(baseline, budget)
    humanoid = default_humanoid()
    model = humanoid.compile()
    layout = QposLayout.of(humanoid, model)
    if reference not in ("slerp", "kinematic"):
        raise ValueError(f"--reference must be slerp or kinematic, got {reference!r}")
    def run_set(c: ClipSet) -> dict:
        results = {}
        work = [(role, i) for role in runs for i in range(len(c))]
        for role, i in (progress(work) if progress else work):
            fig, reward, phase = run_clip(c.names[i], c.root_pos_m[i], c.local_quat_wxyz[i],
                                          runs[role], interval_s, push_list, push_seed, seed,
                                          model, layout, assist, reference,
                                          kinematic_model if reference == "kinematic" else None)
            r = results.setdefault(role, {"per_clip": [], "reward": [], "phase": []})
            r["per_clip"].append(fig)
            r["reward"].append(reward)
            r["phase"].append(phase)
        return results

    def summary(results: dict) -> dict:
        out = {}
        for role, r in results.items():
            phase, reward = np.concatenate(r["phase"]), np.concatenate(r["reward"])
            out[role] = {"aggregate": aggregate(r["per_clip"]), "per_clip": r["per_clip"],
                         "figure3_reward_by_phase": binned_curve(phase, reward)}
        return out

    results = run_set(clips)
    metrics = {"policy": policy, "baseline": baseline if "baseline" in runs else None,
               "controllers": {role: results[role]["per_clip"][0]["controller"]
                               for role in runs},
               "interval_s": interval_s, "pushes": pushes or "none", "seed": seed,
               "data": str(data), "split": split or None,
               "split_set": split_set if split else None, "cmu": None,
               "min_seconds": min_seconds, "assist": assist, "reference": reference,
               "budget": budget}
    metrics |= summary(results)
    if cmu_clips is not None:  # the cross-dataset set, on its own
        metrics["cmu"] = {"data": str(cmu), **summary(run_set(cmu_clips))}
    if kinematic_model:
        metrics["kinematic"] = kinematic_figures(
            kinematic_model, every, clips, interval_s, split, split_set if split else "clips",
            {"cmu": cmu_clips} if cmu_clips is not None else None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1))
    from .plots import write_plots

    metrics["plots"] = write_plots(metrics, results, out)
    if kinematic_model:
        from .kinematic.report import PLOT_NAME, plot

        png = plot(metrics["kinematic"], out / PLOT_NAME)
        metrics["plots"] += [str(png)] if png else []
    return metrics
