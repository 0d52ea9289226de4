"""Supervised training of the kinematic in-betweener on the training split.

Loss: L1 on global joint positions (differentiable forward kinematics) + L1 on local
quaternions + foot skate (horizontal foot speed where the truth is in contact) + penetration
(foot joints below their planted height) + contact BCE.
The checkpoint holds the weights, both configs, the feature statistics and the skeleton.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from blender_addon.core.defaults import default_humanoid

from .config import ModelConfig, TrainConfig
from .net import KinematicNet, compose, forward_kinematics
from .windows import CONTACT_IDX, Batch, WindowSampler


def split_clips(cfg: TrainConfig):
    """(training clips, validation clips, the split) from ``cfg.data`` and ``cfg.split``."""
    from trainer.data import held_out_names, load_clips, make_split, read_split

    clips = load_clips(cfg.data)
    split = read_split(cfg.split) if cfg.split and Path(cfg.split).is_file() \
        else make_split(clips.names)
    held_out = held_out_names(split)  # a style split also holds out its styles and CMU
    train = [n for n in clips.names if n not in held_out]
    val = [n for n in clips.names if n in set(split["validation"])]
    if not train:
        raise ValueError("no training clip left after the split's validation clips")
    return clips.select(train), (clips.select(val) if val else None), split


def speed_copies(clips, speed_range: float, copies: int):
    """``clips`` plus ``copies`` re-timed copies of each, played at speeds spread over
    1 ± ``speed_range`` (resampled back to 30 fps with the core's interpolation: root linear,
    rotations slerped); copies too short for a gap of 2 frames are left out."""
    if copies <= 0 or speed_range <= 0:
        return clips
    from blender_addon.core.motion import Motion
    from trainer.data import ClipSet

    speeds = [float(v) for v in np.linspace(1 - speed_range, 1 + speed_range, copies + 1)
              if abs(v - 1.0) > 1e-9][:copies]
    skeleton = default_humanoid().skeleton
    names, roots, rots = list(clips.names), list(clips.root_pos_m), list(clips.local_quat_wxyz)
    for v in speeds:
        for n, r, q in zip(clips.names, clips.root_pos_m, clips.local_quat_wxyz):
            c = Motion.at_rate(r, q, 30.0, skeleton, n).played_at(v)
            if c.num_frames >= 3:
                names.append(f"{n}@x{v:.2f}")
                roots.append(c.root_pos_m)
                rots.append(c.local_quat_wxyz)
    return ClipSet(tuple(names), tuple(roots), tuple(rots), clips.skipped)


def reversed_copies(clips, contents: str):
    """``clips`` plus a time-reversed copy of each clip whose Bandai-Namco content
    (``BANDAI_NAME``) is listed in ``contents`` (comma-separated)."""
    wanted = {c.strip() for c in contents.split(",") if c.strip()}
    if not wanted:
        return clips
    from trainer.data import BANDAI_NAME, ClipSet

    names, roots, rots = list(clips.names), list(clips.root_pos_m), list(clips.local_quat_wxyz)
    for n, r, q in zip(clips.names, clips.root_pos_m, clips.local_quat_wxyz):
        m = BANDAI_NAME.match(n)
        if m is not None and m["content"] in wanted:
            names.append(f"{n}@reversed")
            roots.append(np.ascontiguousarray(r[::-1]))
            rots.append(np.ascontiguousarray(q[::-1]))
    return ClipSet(tuple(names), tuple(roots), tuple(rots), clips.skipped)


def parse_weights(text: str) -> dict[str, float]:
    """ "dataset-1=2,dataset-2=1" -> {"dataset-1": 2.0, "dataset-2": 1.0}."""
    out = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"source_weight {text!r}: give PREFIX=WEIGHT[,PREFIX=WEIGHT]")
        out[key] = float(value)
    return out


def to_torch(batch: Batch) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.ascontiguousarray(v)).float() for k, v in vars(batch).items()}


def _third_diff(pos: torch.Tensor) -> torch.Tensor:
    """Third differences along the frames of [B, N, J, 3] positions."""
    return pos[:, 3:] - 3 * pos[:, 2:-1] + 3 * pos[:, 1:-2] - pos[:, :-3]


def losses(net: KinematicNet, b: dict[str, torch.Tensor], offsets: torch.Tensor,
           planted: torch.Tensor, cfg: TrainConfig) -> dict[str, torch.Tensor]:
    rot_res, root_res, logits = net(b["features"], b["tau"])
    root, rot = compose(b["base_root"], b["base_rot"], root_res, rot_res)
    pos = forward_kinematics(offsets, root, rot)
    sign = torch.where((rot * b["gt_rot"]).sum(-1, keepdim=True) < 0, -1.0, 1.0)
    feet = pos[:, :, CONTACT_IDX]
    speed = (feet[:, 1:, :, :2] - feet[:, :-1, :, :2]).norm(dim=-1)
    held = b["gt_contact"][:, 1:] * b["gt_contact"][:, :-1]
    out = {"pos": (pos - b["gt_pos"]).abs().mean(),
           "rot": (rot - sign * b["gt_rot"]).abs().mean(),
           "skate": (speed * held).sum() / held.sum().clamp(min=1.0),
           "penetration": torch.relu(planted - feet[..., 2]).mean(),
           "contact": F.binary_cross_entropy_with_logits(logits, b["gt_contact"])}
    if cfg.w_jerk > 0:
        out["jerk"] = (_third_diff(pos) - _third_diff(b["gt_pos"])).abs().mean()
    if cfg.w_clearance > 0:
        peak_true = b["gt_pos"][:, :, CONTACT_IDX, 2].amax(dim=1)
        out["clearance"] = (feet[..., 2].amax(dim=1) - peak_true).abs().mean()
    out["total"] = (cfg.w_pos * out["pos"] + cfg.w_rot * out["rot"] + cfg.w_skate * out["skate"]
                    + cfg.w_penetration * out["penetration"] + cfg.w_contact * out["contact"]
                    + cfg.w_jerk * out.get("jerk", 0.0)
                    + cfg.w_clearance * out.get("clearance", 0.0))
    return out


def mean_losses(net: KinematicNet, batches: list[dict], offsets: torch.Tensor,
                planted: torch.Tensor, cfg: TrainConfig) -> dict[str, float]:
    with torch.no_grad():
        rows = [losses(net, b, offsets, planted, cfg) for b in batches]
    return {k: float(np.mean([float(r[k]) for r in rows])) for k in rows[0]}


def feature_stats(sampler: WindowSampler, cfg: TrainConfig, rng: np.random.Generator
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    feats = []
    for _ in range(8):
        gap = int(rng.integers(cfg.gap_frames[0], cfg.gap_frames[1] + 1))
        clip, k0, space = sampler.draw(rng, 512, gap, cfg.gap_frames, cfg.same_spacing_share,
                                       cfg.drop_context_share)
        feats.append(sampler.batch(clip, k0, gap, space).features)
    f = torch.from_numpy(np.concatenate(feats)).double()
    return f.mean(0).float(), f.std(0).clamp(min=cfg.feat_std_floor).float()


def validation_batches(clips, skeleton, gap: int, limit: int = 1024) -> list[Batch]:
    """Every gap of keys every ``gap`` frames in the validation clips (fixed, no draws)."""
    sampler = WindowSampler(clips, skeleton)
    rows = [(c, k0) for c, n in enumerate(sampler.lengths) for k0 in range(0, n - gap, gap)]
    rows = rows[:limit]
    out = []
    for i in range(0, len(rows), 256):
        c, k0 = (np.array(x) for x in zip(*rows[i:i + 256]))
        space = np.stack([np.where(k0 - gap >= 0, gap, 0),
                          np.where(k0 + 2 * gap <= sampler.lengths[c] - 1, gap, 0)], axis=1)
        out.append(sampler.batch(c, k0, gap, space))
    return out


def _schedule(cfg: TrainConfig):
    """Linear warm-up to ``cfg.lr``, then cosine decay to 1 % of it at ``cfg.steps``."""
    return lambda s: min(1.0, (s + 1) / cfg.warmup) * (
        0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * min(s / max(cfg.steps, 1), 1.0))))


def _model_entries(net: KinematicNet, cfg: TrainConfig, model_cfg: ModelConfig,
                   skeleton) -> dict:
    """What ``load_checkpoint`` (and so the export) needs from a checkpoint."""
    return {"state_dict": net.state_dict(), "model_cfg": asdict(model_cfg),
            "train_cfg": asdict(cfg), "skeleton_offsets_m": skeleton.offsets_m.tolist(),
            "skeleton_end_offsets_m": skeleton.end_offsets_m.tolist(),
            "foot_pitch_rad": float(skeleton.foot_pitch_rad)}


def save_state(path: Path, step: int, net, opt, sched, rng: np.random.Generator,
               progress: dict, cfg: TrainConfig, model_cfg: ModelConfig, skeleton) -> None:
    """A resumable checkpoint (written to a temporary file, then renamed over ``path``):
    the model entries plus the step, optimiser, schedule, both random states and ``progress``
    (the log so far: history, window, wall_s, commands)."""
    state = _model_entries(net, cfg, model_cfg, skeleton) | {
        "step": step, "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
        "numpy_rng": json.dumps(rng.bit_generator.state), "torch_rng": torch.get_rng_state(),
        "progress": json.dumps(progress)}
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def load_state(path: str | Path, net, opt, sched, rng: np.random.Generator
               ) -> tuple[int, dict]:
    """Restore ``save_state``'s checkpoint into the given objects; returns (step, progress)."""
    state = torch.load(path, map_location="cpu", weights_only=True)
    if "optimizer" not in state:
        raise ValueError(f"{path} is not a resumable checkpoint (no optimiser state); "
                         "resume from OUT/last.pt")
    net.load_state_dict(state["state_dict"])
    opt.load_state_dict(state["optimizer"])
    sched.load_state_dict(state["scheduler"])
    rng.bit_generator.state = json.loads(state["numpy_rng"])
    torch.set_rng_state(state["torch_rng"])
    if "progress" in state:
        return int(state["step"]), json.loads(state["progress"])
    return int(state["step"]), {  # written before "progress" held the log
        "history": json.loads(state["history"]), "window": json.loads(state["window"]),
        "wall_s": float(state["wall_s"]), "commands": []}


def run_train(cfg: TrainConfig, model_cfg: ModelConfig, log=print, clips=None,
              resume: str | Path | None = None, command: str | None = None) -> dict:
    """Train and save ``model.pt`` and ``train_log.json`` in ``cfg.out``; returns the log.
    ``clips``: (training ClipSet, validation ClipSet or None), instead of reading ``cfg.data``.
    Every ``cfg.checkpoint_every`` steps ``OUT/last.pt`` holds a resumable state; ``resume``
    (such a file) continues from it, bit for bit as if uninterrupted. ``command``: the command
    line, kept in the log (with those of earlier calls when resumed)."""
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    t0 = time.perf_counter()
    train, val, split = split_clips(cfg) if clips is None else (*clips, None)
    skeleton = default_humanoid().skeleton
    augmented = speed_copies(reversed_copies(train, cfg.reverse_contents), cfg.speed_range,
                             cfg.speed_copies)
    sampler = WindowSampler(augmented, skeleton,
                            parse_weights(cfg.source_weight))
    mean, std = feature_stats(sampler, cfg, rng)
    net = KinematicNet(model_cfg, mean, std)
    offsets = torch.from_numpy(skeleton.offsets_m).float()
    planted = torch.from_numpy(sampler.planted_m).float()
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, _schedule(cfg))
    vbatches = [to_torch(b) for b in validation_batches(val, skeleton, cfg.fixed_gap)] \
        if val is not None else []
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    done, prog = 0, {"history": [], "window": [], "wall_s": 0.0, "commands": []}
    if resume is not None:
        done, prog = load_state(resume, net, opt, sched, rng)
    history, window, wall_before = prog["history"], prog["window"], prog["wall_s"]
    best = prog.get("best")  # {"step", "val_pos"} of OUT/best.pt (keep_best)
    commands = prog["commands"] + ([command] if command else [])
    log(f"{len(train)} training clips ({sampler.lengths.sum()} frames), "
        f"{len(val) if val is not None else 0} validation clips; "
        f"{sum(p.numel() for p in net.parameters())} parameters; setup "
        f"{time.perf_counter() - t0:.1f} s" + (f"; resumed at step {done}" if done else ""))
    if vbatches and not done:  # step 0: the untrained net is exactly the keys' interpolation
        history.append({"step": 0, "val": mean_losses(net, vbatches, offsets, planted, cfg)})
    wall = lambda: wall_before + time.perf_counter() - t0  # noqa: E731
    for step in range(done + 1, cfg.steps + 1):
        gap = cfg.fixed_gap if rng.random() < cfg.fixed_gap_share else int(
            rng.integers(cfg.gap_frames[0], cfg.gap_frames[1] + 1))
        b = to_torch(sampler.sample(rng, cfg.batch, gap, cfg.gap_frames, cfg.same_spacing_share,
                                    cfg.drop_context_share, cfg.mirror_share))
        if cfg.feature_noise > 0:
            b["features"] = b["features"] + cfg.feature_noise * net.feat_std * torch.randn_like(
                b["features"])
        loss = losses(net, b, offsets, planted, cfg)
        opt.zero_grad(set_to_none=True)
        loss["total"].backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        sched.step()
        window.append({k: float(v.detach()) for k, v in loss.items()})
        if step % cfg.eval_every == 0 or step == cfg.steps:
            row = {"step": step, "wall_s": round(wall(), 1),
                   "train": {k: float(np.mean([w[k] for w in window])) for k in window[0]}}
            window = []
            if vbatches:
                net.eval()
                row["val"] = mean_losses(net, vbatches, offsets, planted, cfg)
                net.train()
                if cfg.keep_best and (best is None or row["val"]["pos"] < best["val_pos"]):
                    best = {"step": step, "val_pos": row["val"]["pos"]}
                    torch.save(_model_entries(net, cfg, model_cfg, skeleton) | {"step": step},
                               out / "best.pt")
                    row["best"] = True
            history.append(row)
            log(json.dumps(row))
        if cfg.checkpoint_every and (step % cfg.checkpoint_every == 0 or step == cfg.steps):
            save_state(out / "last.pt", step, net, opt, sched, rng,
                       {"history": history, "window": window, "wall_s": wall(),
                        "commands": commands, "best": best}, cfg, model_cfg, skeleton)
    total = wall()
    torch.save(_model_entries(net, cfg, model_cfg, skeleton), out / "model.pt")
    result = {"wall_time_s": round(total, 1), "threads": cfg.threads, "steps": cfg.steps,
              "resumed_at_step": done or None, "commands": commands,
              "train_clips": len(train), "validation_clips": len(val) if val is not None else 0,
              "best": best,
              "split_rule": (split or {}).get("rule", "given clips"), "history": history,
              "train_cfg": asdict(cfg), "model_cfg": asdict(model_cfg)}
    (out / "train_log.json").write_text(json.dumps(result, indent=1))
    log(f"trained {cfg.steps} steps in {total:.0f} s; saved {out / 'model.pt'}")
    return result


def load_checkpoint(path: str | Path) -> tuple[KinematicNet, dict]:
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    cfg = ModelConfig(**ckpt["model_cfg"])
    sd = ckpt["state_dict"]
    net = KinematicNet(cfg, sd["feat_mean"], sd["feat_std"])
    net.load_state_dict(sd)
    net.eval()
    return net, ckpt
