"""``trainer bake``: the planner's physically feasible motion of clips, for training on it.

Per clip: keys every ``interval_s`` (or an interval drawn per clip from a range), the learned
reference through them, the sampling planner at ``budget`` (what the add-on runs), and one
compressed ``.npz`` with the simulated states at 30 Hz (``qpos``, ``qvel``, float32), the key
frames and what made them (seed, budget, interval, the kinematic model's and the humanoid's
hashes). ``manifest.json`` lists the clips done with their figures, written after every clip:
a bake stopped at any point resumes where it was, and a later session can extend it. The
reference itself is not stored: the same keys through the same kinematic model give it back.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

MANIFEST = "manifest.json"
# One plan per clip: a bake is one seed's plan, whatever its key error (the teacher data
# records what the planner made, and a second plan would double the bake where it misses;
# a baked fall is cut off by the trainer's reference, so no plans after falls either, and no
# guided plan: a bake is the unguided planner's, whatever policy is installed)
BAKE_RESTARTS = 1


def bake_config(budget: int, lock_feet: bool = False):
    """The planner configuration a bake plans with and its manifest records."""
    from blender_addon.core.planner import PlannerConfig

    return PlannerConfig(samples=budget, lock_feet=lock_feet, restarts=BAKE_RESTARTS,
                         fall_restarts=0, guided_share=0.0)


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def clip_interval(name: str, interval_s: tuple[float, float], seed: int) -> float:
    """The key interval of a clip: fixed, or drawn from the range by the clip's name and the
    seed (so a resumed or extended bake draws the same)."""
    lo, hi = interval_s
    if lo == hi:
        return float(lo)
    digest = int(hashlib.sha256(f"{seed}:{name}".encode()).hexdigest()[:8], 16)
    return float(lo + (hi - lo) * digest / 0xFFFFFFFF)


def bake_clip(name: str, root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray,
              interval_s: float, budget: int, seed: int, kinematic_file: str | None,
              lock_feet: bool = False) -> dict:
    """Plan one clip (on the default humanoid, 30 fps); the arrays and figures to store."""
    from blender_addon.core.defaults import default_humanoid
    from blender_addon.core.keyframes import keys_every
    from blender_addon.core.motion import Motion
    from blender_addon.core.request import InbetweenRequest, run

    clip = Motion.at_rate(root_pos_m, local_quat_wxyz, 30.0, default_humanoid().skeleton, name)
    keys = keys_every(clip, interval_s)
    t0 = time.perf_counter()
    config = bake_config(budget, lock_feet)
    *_, result = run(InbetweenRequest(keys, planner_config=config, seed=seed,
                                      kinematic_model_file=kinematic_file))
    rep = result.report.to_dict()
    return {"qpos": result.sim_qpos.astype(np.float32),
            "qvel": result.sim_qvel.astype(np.float32),
            "key_frames": np.round(keys.times_s * 30).astype(np.int32),
            "figures": {"frames": int(len(result.sim_qpos)), "interval_s": interval_s,
                        "reference": rep["reference"], "fell": rep["fell"],
                        "fall_times_s": rep["fall_times_s"],
                        "mean_key_mpjpe_m": rep["mean_key_mpjpe_m"],
                        "backtracks": rep["planner"]["backtracks"],
                        "physics_steps": rep["planner"]["physics_steps"],
                        "wall_s": time.perf_counter() - t0}}


def read_manifest(out_dir: Path) -> dict:
    path = out_dir / MANIFEST
    return json.loads(path.read_text()) if path.is_file() else {"clips": {}}


def _write_manifest(out_dir: Path, manifest: dict) -> None:
    tmp = out_dir / (MANIFEST + ".partial")
    tmp.write_text(json.dumps(manifest, indent=1, sort_keys=True))
    tmp.replace(out_dir / MANIFEST)


def _planner_record(config) -> dict:
    """A ``PlannerConfig`` as the manifest records it (JSON values, no thread count: the
    result is the same on any number)."""
    record = asdict(config)
    record.pop("threads")
    return json.loads(json.dumps(record))


def run_bake(clips, out_dir: str | Path, interval_s: tuple[float, float] = (1.0, 1.0),
             budget: int | None = None, seed: int = 0, kinematic_file: str | None = None,
             max_clips: int = 0, progress=None, lock_feet: bool = False) -> dict:
    """Bake every clip of the ``ClipSet`` not in the manifest yet (at most ``max_clips``, 0:
    all); returns the manifest."""
    from blender_addon.core.defaults import default_humanoid
    from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE
    from blender_addon.core.planner import DEFAULT_SAMPLES, PlannerConfig, sampling_noise_rad

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    manifest = read_manifest(out)
    humanoid = default_humanoid()
    budget = DEFAULT_SAMPLES if budget is None else budget
    config = bake_config(budget, lock_feet)
    made_with = {"humanoid_hash": humanoid.model_hash, "budget": budget,
                 "seed": seed, "interval_s": list(interval_s),
                 "kinematic_hash": _file_hash(Path(kinematic_file or DEFAULT_KINEMATIC_FILE)),
                 "planner": _planner_record(config),
                 # the sampling noise is a table in the planner's code, not a config field
                 "noise_rad": [round(float(x), 6) for x in sampling_noise_rad(humanoid, config)]}
    before = json.loads(json.dumps(manifest.get("made_with", made_with)))
    if "noise_rad" not in before:
        raise ValueError(f"{out} holds a bake whose manifest does not record the planner's "
                         "sampling noise (made before it was recorded), so it cannot be "
                         "checked against today's planner: bake into another folder")
    # a planner option added after a bake was made is off by default, as the bake was made;
    # bakes made before restarts existed planned each clip once
    before["planner"].setdefault("restarts", 1)
    before["planner"].setdefault("fall_restarts", 0)
    before["planner"].setdefault("guided_share", 0.0)
    defaults = _planner_record(PlannerConfig())
    for k, v in defaults.items():
        before["planner"].setdefault(k, v)
    for k, v in defaults["weights"].items():
        before["planner"]["weights"].setdefault(k, v)
    if before != made_with:
        raise ValueError(f"{out} holds a bake made with {manifest['made_with']}; this one "
                         f"would be {made_with}: bake into another folder")
    manifest["made_with"] = made_with
    todo = [i for i, n in enumerate(clips.names) if n not in manifest["clips"]]
    todo = todo[:max_clips] if max_clips else todo
    for i in (progress(todo) if progress else todo):
        name = clips.names[i]
        baked = bake_clip(name, clips.root_pos_m[i], clips.local_quat_wxyz[i],
                          clip_interval(name, interval_s, seed), budget, seed, kinematic_file,
                          lock_feet)
        np.savez_compressed(out / f"{name}.npz", qpos=baked["qpos"], qvel=baked["qvel"],
                            key_frames=baked["key_frames"])
        manifest["clips"][name] = baked["figures"]
        _write_manifest(out, manifest)
    return manifest
