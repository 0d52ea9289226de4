"""Evaluation of an exported kinematic model beside slerp on the validation split.

Keys every ``interval`` s on each validation clip; the model runs through the core's runner
(ONNX Runtime: exactly what ships), slerp is ``Motion.sample`` of the same keys.
Benchmark metrics on the transition frames of every gap; foot skate and penetration over each
clip from its first key to its last (for the truth too, as a reference). No torch here.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from blender_addon.core.keyframes import keys_every
from blender_addon.core.kinematic_model import KinematicModel
from blender_addon.core.kinematics import forward_kinematics
from blender_addon.core.metrics import jerk
from blender_addon.core.motion import Motion
from blender_addon.core.rotations import heading_angle, quat_from_yaw, quat_rotate

from . import metrics
from .windows import CONTACT_IDX, planted_heights_m

METHODS = ("model", "slerp")


def _facing(pos: np.ndarray, hips_quat: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Positions [N, J, 3] into the frame of a key: yaw of its hips, origin under its root."""
    o = origin.copy()
    o[2] = 0.0
    return quat_rotate(quat_from_yaw(-heading_angle(hips_quat)), pos - o)


def gap_frames(num_frames: int, gap: int) -> list[tuple[int, int]]:
    return [(a, a + gap) for a in range(0, num_frames - gap, gap)]


def position_stats(clips, skeleton, gap: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std [J * 3] of global positions in each gap's facing frame over the training
    clips (LaFAN1's x_mean / x_std, here over gaps of keys every ``gap`` frames)."""
    rows = []
    for root, rot in zip(clips.root_pos_m, clips.local_quat_wxyz):
        grot, pos = forward_kinematics(skeleton, root, rot)
        for a, b in gap_frames(len(root), gap):
            rows.append(_facing(pos[a:b + 1], grot[a, 0], pos[a, 0]).reshape(b + 1 - a, -1))
    x = np.concatenate(rows)
    return x.mean(axis=0), x.std(axis=0)


def _dense(model: KinematicModel, clip: Motion, interval_s: float):
    keys = keys_every(clip, interval_s)
    n = int(round(keys.times_s[-1] * clip.fps)) + 1
    t = np.arange(n) / clip.fps
    out = {"truth": (clip.root_pos_m[:n], clip.local_quat_wxyz[:n]),
           "slerp": keys.sample(t)}
    res = model.inbetween(keys, out_fps=clip.fps)
    out["model"] = (res.clip.root_pos_m, res.clip.local_quat_wxyz)
    return out, np.round(keys.times_s * clip.fps).astype(int), res.model_time_s


def evaluate(model_path, val_clips, skeleton, pos_mean: np.ndarray, pos_std: np.ndarray,
             interval_s: float = 1.0, log=print) -> dict:
    model = KinematicModel(model_path)
    planted = planted_heights_m(skeleton)
    gq = {m: [] for m in ("truth", *METHODS)}
    gp = {m: [] for m in gq}
    feet = {m: {"skate": [], "pen": [], "jerk": [], "frames": []} for m in gq}
    skipped = []
    err_by_tau = {m: [] for m in METHODS}
    for name, root, rot in zip(val_clips.names, val_clips.root_pos_m, val_clips.local_quat_wxyz):
        clip = Motion.at_rate(root, rot, 30.0, skeleton, name)
        if clip.duration_s < 2 * interval_s:
            skipped.append(name)
            continue
        dense, key_frames, _ = _dense(model, clip, interval_s)
        fk = {m: forward_kinematics(skeleton, *dense[m]) for m in dense}
        for m, (_, pos) in fk.items():
            feet[m]["skate"].append(metrics.foot_skate_mm(pos[:, CONTACT_IDX], planted))
            feet[m]["pen"].append(metrics.penetration_mm(pos[:, CONTACT_IDX], planted))
            feet[m]["jerk"].append(jerk(pos, clip.fps))
            feet[m]["frames"].append(max(len(pos) - 3, 0))
        t_grot, t_pos = fk["truth"]
        for a, b in zip(key_frames[:-1], key_frames[1:]):
            for m, (grot, pos) in fk.items():
                gq[m].append(grot[a + 1:b])
                gp[m].append(_facing(pos[a + 1:b], t_grot[a, 0], t_pos[a, 0]))
    n_gaps = len(gq["truth"])
    if not n_gaps:
        raise ValueError(f"no validation clip is at least {2 * interval_s:g} s long")
    lengths = {len(g) for g in gq["truth"]}
    if len(lengths) != 1:
        raise ValueError(f"gaps of unequal lengths {sorted(lengths)}; use keys on whole frames")
    q = {m: np.stack(v) for m, v in gq.items()}
    p = {m: np.stack(v) for m, v in gp.items()}
    res = {"interval_s": interval_s, "gap_frames": int(lengths.pop()) + 1, "gaps": n_gaps,
           "clips": len(feet["truth"]["skate"]), "too_short": skipped, "methods": {}}
    for m in ("truth", *METHODS):
        row = {}
        if m != "truth":
            err = np.linalg.norm(p[m] - p["truth"], axis=-1).mean(axis=-1)  # [G, N]
            err_by_tau[m] = err.mean(axis=0)
            row.update({"L2Q": metrics.l2q(q["truth"], q[m]),
                        "L2P": metrics.l2p(p["truth"], p[m], pos_mean, pos_std),
                        "NPSS": metrics.npss_quat(q["truth"], q[m]),
                        "mpjpe_cm": float(err.mean() * 100)})
        sk = feet[m]["skate"]
        steps = np.array([s["contact_steps"] for s in sk])
        row["skate_mm_per_frame"] = float(np.average([s["skate_mm_per_frame"] for s in sk],
                                                     weights=np.maximum(steps, 1e-9)))
        row["skate_ratio"] = float(np.mean([s["skate_ratio"] for s in sk]))
        row["penetration_mean_mm"] = float(np.mean([x["penetration_mean_mm"]
                                                    for x in feet[m]["pen"]]))
        row["penetration_max_mm"] = float(np.max([x["penetration_max_mm"]
                                                  for x in feet[m]["pen"]]))
        row["jerk_m_per_s3"] = float(np.average(feet[m]["jerk"], weights=np.maximum(
            feet[m]["frames"], 1e-9)))
        res["methods"][m] = row
        log(f"{m}: " + ", ".join(f"{k} {v:.4g}" for k, v in row.items()))
    res["mpjpe_cm_by_frame"] = {m: (v * 100).round(3).tolist() for m, v in err_by_tau.items()}
    return res


def gates(ev: dict) -> dict:
    """Issue 13's gates on one set's evaluation: the model's figure over slerp's (or the
    mocap's), and whether the gate holds."""
    m, s, t = ev["methods"]["model"], ev["methods"]["slerp"], ev["methods"]["truth"]
    r = {"mpjpe_over_slerp": m["mpjpe_cm"] / s["mpjpe_cm"],
         "skate_over_slerp": m["skate_mm_per_frame"] / max(s["skate_mm_per_frame"], 1e-9),
         "skate_over_mocap": m["skate_mm_per_frame"] / max(t["skate_mm_per_frame"], 1e-9),
         "L2P_over_slerp": m["L2P"] / s["L2P"], "L2Q_over_slerp": m["L2Q"] / s["L2Q"],
         "jerk_over_mocap": m["jerk_m_per_s3"] / max(t["jerk_m_per_s3"], 1e-9)}
    r["holds"] = {"mpjpe_le_0.85_slerp": r["mpjpe_over_slerp"] <= 0.85,
                  "skate_le_slerp": r["skate_over_slerp"] <= 1.0,
                  "L2P_L2Q_below_slerp": r["L2P_over_slerp"] < 1 and r["L2Q_over_slerp"] < 1,
                  "jerk_le_1.5_mocap": r["jerk_over_mocap"] <= 1.5}
    return r


def runner_speed(model_path, clip: Motion, seconds: float = 10.0, repeats: int = 20
                 ) -> dict:
    """Model time to in-between the first ``seconds`` of ``clip`` with keys every 1 s."""
    n = int(round(seconds * clip.fps)) + 1
    if clip.num_frames < n:
        raise ValueError(f"clip {clip.name} is {clip.duration_s:.1f} s, need {seconds:g} s")
    part = clip.cut(0, n)
    model = KinematicModel(model_path)
    keys = keys_every(part, 1.0)
    model.inbetween(keys)  # warm-up
    model_s, wall_s = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = model.inbetween(keys, out_fps=clip.fps)
        wall_s.append(time.perf_counter() - t0)
        model_s.append(res.model_time_s)
    return {"clip": clip.name, "seconds": seconds, "keys": keys.num_frames, "frames": n,
            "repeats": repeats, "model_time_s_median": float(np.median(model_s)),
            "model_time_s_max": float(np.max(model_s)), "wall_s_median": float(np.median(wall_s))}


def run_evaluate(model_path, train_clips, val_clips, skeleton, interval_s: float = 1.0,
                 train_log: str | Path | None = None, log=print, set_name: str = "validation",
                 more_sets: dict | None = None) -> dict:
    """Everything ``metrics.json`` holds under "kinematic": the evaluation, the runner's speed on
    the longest validation clip (its first 10 s), its acceptance checks, the L2P
    normalisation and, given its log, the training figures. ``val_clips`` is the set named
    ``set_name``; ``more_sets`` ({name: clips}, e.g. the held-out styles and CMU) are evaluated
    the same way (L2P normalised over the same training clips) and, with the first, reported
    one by one under "sets"."""
    mean, std = position_stats(train_clips, skeleton, int(round(interval_s * 30)))
    log(f"-- {set_name}: {len(val_clips)} clips")
    ev = evaluate(model_path, val_clips, skeleton, mean, std, interval_s, log=log)
    sets = {set_name: ev}
    for name, clips in (more_sets or {}).items():
        log(f"-- {name}: {len(clips)} clips")
        sets[name] = evaluate(model_path, clips, skeleton, mean, std, interval_s, log=log)
    longest = max(range(len(val_clips)), key=lambda i: len(val_clips.root_pos_m[i]))
    clip = Motion.at_rate(val_clips.root_pos_m[longest], val_clips.local_quat_wxyz[longest], 30.0,
                          skeleton, val_clips.names[longest])
    res = {"model": str(model_path), "evaluation": ev, "set": set_name, "sets": sets,
           "speed": runner_speed(model_path, clip, min(10.0, clip.duration_s)),
           "l2p_normalisation": {"mean": mean.round(5).tolist(), "std": std.round(5).tolist()}}
    m = ev["methods"]
    res["acceptance"] = {"L2P_below_slerp": m["model"]["L2P"] < m["slerp"]["L2P"],
                         "L2Q_below_slerp": m["model"]["L2Q"] < m["slerp"]["L2Q"],
                         "skate_below_slerp": m["model"]["skate_mm_per_frame"]
                         < m["slerp"]["skate_mm_per_frame"],
                         "runner_10s_under_0.2s": res["speed"]["model_time_s_median"] < 0.2}
    res["gates_issue_13"] = {name: gates(e) for name, e in sets.items()}
    if train_log is not None:
        tl = json.loads(Path(train_log).read_text())
        res["training"] = {k: tl[k] for k in ("wall_time_s", "threads", "steps", "train_clips",
                                              "commands", "command", "resumed_at_step") if k in tl}
        res["training"]["out"] = tl.get("train_cfg", {}).get("out", "runs/kinematic")
        val = [r["val"]["pos"] for r in tl.get("history", []) if "val" in r]
        if val:  # step 0 is the untrained net, i.e. exactly slerp
            res["training"]["val_pos_l1_m_first_last"] = [val[0], val[-1]]
    return res
