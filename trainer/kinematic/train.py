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
    from trainer.data import load_clips, make_split, read_split

    clips = load_clips(cfg.data)
    split = read_split(cfg.split) if cfg.split and Path(cfg.split).is_file() \
        else make_split(clips.names)
    held_out = set(split["validation"])
    train = [n for n in clips.names if n not in held_out]
    val = [n for n in clips.names if n in held_out]
    if not train:
        raise ValueError("no training clip left after the split's validation clips")
    return clips.select(train), (clips.select(val) if val else None), split


def to_torch(batch: Batch) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.ascontiguousarray(v)).float() for k, v in vars(batch).items()}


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
    out["total"] = (cfg.w_pos * out["pos"] + cfg.w_rot * out["rot"] + cfg.w_skate * out["skate"]
                    + cfg.w_penetration * out["penetration"] + cfg.w_contact * out["contact"])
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
    return f.mean(0).float(), f.std(0).clamp(min=1e-2).float()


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


def run_train(cfg: TrainConfig, model_cfg: ModelConfig, log=print, clips=None) -> dict:
    """Train and save ``model.pt`` and ``train_log.json`` in ``cfg.out``; returns the log.
    ``clips``: (training ClipSet, validation ClipSet or None), instead of reading ``cfg.data``."""
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    t0 = time.perf_counter()
    train, val, split = split_clips(cfg) if clips is None else (*clips, None)
    skeleton = default_humanoid().skeleton
    sampler = WindowSampler(train, skeleton)
    mean, std = feature_stats(sampler, cfg, rng)
    net = KinematicNet(model_cfg, mean, std)
    offsets = torch.from_numpy(skeleton.offsets_m).float()
    planted = torch.from_numpy(sampler.planted_m).float()
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: min(1.0, (s + 1) / cfg.warmup) * (
        0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * min(s / max(cfg.steps, 1), 1.0)))))
    vbatches = [to_torch(b) for b in validation_batches(val, skeleton, cfg.fixed_gap)] \
        if val is not None else []
    history, window = [], []
    log(f"{len(train)} training clips ({sampler.lengths.sum()} frames), "
        f"{len(val) if val is not None else 0} validation clips; "
        f"{sum(p.numel() for p in net.parameters())} parameters; setup "
        f"{time.perf_counter() - t0:.1f} s")
    if vbatches:  # step 0: the untrained net is exactly the keys' interpolation
        history.append({"step": 0, "val": mean_losses(net, vbatches, offsets, planted, cfg)})
    for step in range(1, cfg.steps + 1):
        gap = cfg.fixed_gap if rng.random() < cfg.fixed_gap_share else int(
            rng.integers(cfg.gap_frames[0], cfg.gap_frames[1] + 1))
        b = to_torch(sampler.sample(rng, cfg.batch, gap, cfg.gap_frames, cfg.same_spacing_share,
                                    cfg.drop_context_share, cfg.mirror_share))
        loss = losses(net, b, offsets, planted, cfg)
        opt.zero_grad(set_to_none=True)
        loss["total"].backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        sched.step()
        window.append({k: float(v.detach()) for k, v in loss.items()})
        if step % cfg.eval_every == 0 or step == cfg.steps:
            row = {"step": step, "wall_s": round(time.perf_counter() - t0, 1),
                   "train": {k: float(np.mean([w[k] for w in window])) for k in window[0]}}
            window = []
            if vbatches:
                row["val"] = mean_losses(net, vbatches, offsets, planted, cfg)
            history.append(row)
            log(json.dumps(row))
    wall = time.perf_counter() - t0
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.save({"state_dict": net.state_dict(), "model_cfg": asdict(model_cfg),
                "train_cfg": asdict(cfg), "skeleton_offsets_m": skeleton.offsets_m.tolist(),
                "skeleton_end_offsets_m": skeleton.end_offsets_m.tolist(),
                "foot_pitch_rad": float(skeleton.foot_pitch_rad)}, out / "model.pt")
    result = {"wall_time_s": round(wall, 1), "threads": cfg.threads, "steps": cfg.steps,
              "train_clips": len(train), "validation_clips": len(val) if val is not None else 0,
              "split_rule": (split or {}).get("rule", "given clips"), "history": history,
              "train_cfg": asdict(cfg), "model_cfg": asdict(model_cfg)}
    (out / "train_log.json").write_text(json.dumps(result, indent=1))
    log(f"trained {cfg.steps} steps in {wall:.0f} s; saved {out / 'model.pt'}")
    return result


def load_checkpoint(path: str | Path) -> tuple[KinematicNet, dict]:
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    cfg = ModelConfig(**ckpt["model_cfg"])
    sd = ckpt["state_dict"]
    net = KinematicNet(cfg, sd["feat_mean"], sd["feat_std"])
    net.load_state_dict(sd)
    net.eval()
    return net, ckpt
