"""Configuration of the kinematic in-betweener: frozen dataclasses, a docstring per field.

The defaults are the shipped model's. No torch here.
"""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass(frozen=True)
class ModelConfig:
    hidden: int = 448
    """Width of the MLP's hidden layers."""
    layers: int = 3
    """Number of hidden layers."""
    modes: int = 12
    """Sine modes sin(k·pi·tau), k = 1..modes, that make up the residual over a gap (zero at
    both keys by construction)."""
    contact_modes: int = 6
    """Cosine modes cos(k·pi·tau), k = 0..contact_modes-1, for the foot-contact logits."""
    input_clip: float = 0.0
    """Clamp of the normalised key features to ±this many standard deviations, inside the graph
    (bounds what another rig's out-of-range rotations can do); 0: none (the shipped model)."""
    dropout: float = 0.0
    """Dropout after each hidden layer in training (0: none, and the shipped model's layer
    layout); off in the exported graph."""


@dataclass(frozen=True)
class TrainConfig:
    data: str = "cache/bandai.npz"
    """Clips: a cache written by ``trainer.data.save_cache`` (.npz; the physics trainer's
    ``python -m trainer prepare ... --out cache/bandai.npz`` is the same) or a folder of BVH
    files."""
    split: str = "trainer/splits/bandai_split.json"
    """Split file; if it does not exist, ``trainer.data.make_split`` of the clip names."""
    out: str = "runs/kinematic"
    """Folder for the checkpoint and the training log."""
    steps: int = 5000
    """Optimiser steps."""
    batch: int = 256
    """Gaps per step."""
    lr: float = 1e-3
    """Peak learning rate (AdamW), reached after ``warmup`` steps, cosine-decayed to 1 %."""
    warmup: int = 200
    """Linear warm-up steps."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    gap_frames: tuple[int, int] = (15, 60)
    """Smallest and largest gap (frames at 30 fps) drawn for a step: 0.5–2 s."""
    fixed_gap_share: float = 0.5
    """Share of steps that use the evaluation gap (``fixed_gap`` frames) instead of a draw."""
    fixed_gap: int = 30
    """The evaluation gap: keys every 1 s."""
    same_spacing_share: float = 0.7
    """Share of context keys (before / after) spaced like the gap; the rest get a random one."""
    drop_context_share: float = 0.1
    """Share of context keys dropped (as at a clip's ends) even where the clip has them."""
    mirror_share: float = 0.5
    """Share of gaps mirrored left-right (the default skeleton is symmetric, so exactly)."""
    speed_range: float = 0.0
    """Playback-speed augmentation: the training clips are also played at speeds spread over
    1 ± ``speed_range`` (0.2: ±20 %), ``speed_copies`` copies besides the original. A random
    root heading needs no augmentation: the features and the loss are in the gap's facing
    frame, so a motion turned about the vertical gives the same window exactly."""
    feat_std_floor: float = 1e-2
    """Smallest feature standard deviation the normaliser divides by. The shipped model's
    1e-2 turns a rotation component the training data barely moves (an elbow's twist) into
    inputs 30-150 standard deviations out on another rig (the CMU clips); 0.1 bounds that."""
    feature_noise: float = 0.0
    """Gaussian noise added to the key features in training, in units of each feature's
    standard deviation (after the floor); 0: none."""
    source_weight: str = ""
    """Draw weights by clip-name prefix, e.g. "dataset-1=2" (dataset 1's clips drawn twice as
    often per frame as the rest); empty: by frames only."""
    speed_copies: int = 0
    """Number of re-timed copies (speeds ``linspace(1 - r, 1 + r, copies + 1)`` without 1)."""
    reverse_contents: str = ""
    """Bandai-Namco contents (e.g. "walk,walk-left") whose training clips are also played
    backwards in time, before the speed copies: a forward walk reversed lands toes first and
    steps backwards, as a walk back does (the data has few walks back); empty: none."""
    w_pos: float = 2.0
    """Weight of the L1 loss on global joint positions (m), through forward kinematics."""
    w_rot: float = 1.0
    """Weight of the L1 loss on local quaternions (sign-aligned)."""
    w_skate: float = 1.0
    """Weight of the foot-skate term: horizontal foot speed (m/frame) where the truth is in
    contact."""
    w_penetration: float = 5.0
    """Weight of the penetration term: depth (m) of foot joints below their planted height."""
    w_contact: float = 0.1
    """Weight of the contact head's binary cross-entropy."""
    w_jerk: float = 0.0
    """Weight of the L1 loss on the third frame differences of global joint positions (m per
    frame³) against the mocap's: penalises the high sine modes' wobble; 0: none."""
    w_clearance: float = 0.0
    """Weight of the L1 loss on each foot joint's highest point over the gap (m) against the
    mocap's: a model unsure of a step's timing averages the swing foot low, and a foot that
    barely lifts trips the simulated body; 0: none (2 lifted the feet at more times than the
    mocap does and doubled the jerk: docs/training-log.md)."""
    seed: int = 0
    """Seed of the window draws and the initial weights."""
    threads: int = 1
    """torch threads (1: on a shared 2-core machine a second thread that waits for a busy core
    made steps ~10x slower)."""
    eval_every: int = 500
    """Steps between validation losses in the log."""
    checkpoint_every: int = 250
    """Steps between resumable checkpoints (``OUT/last.pt``); 0: none."""
    keep_best: bool = False
    """Early stopping on the validation set: also write ``OUT/best.pt`` (model entries) at each
    validation pass whose position loss is the lowest so far; the log names its step."""


def from_overrides(cls, values: dict):
    """``cls`` with the given fields replaced (None values ignored); unknown names are errors."""
    known = {f.name: f for f in fields(cls)}
    unknown = [k for k in values if k not in known]
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields {unknown}; known: {sorted(known)}")
    return cls(**{k: v for k, v in values.items() if v is not None})
