"""The shipped defaults: the policy's humanoid (skeleton asset) and the contract it implies.

The default skeleton is the canonical skeleton of a Bandai-Namco take (the training data), kept
as a small JSON asset so the extension needs no mocap to build its humanoid.
No bpy or torch here.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from .contract import PolicySpec
from .humanoid import HumanoidConfig, HumanoidModel, build_humanoid
from .observation import OBS_LAYOUT, OBS_VERSION
from .sim import ActuatorLayout
from .skeleton import Skeleton

ASSETS = Path(__file__).resolve().parent.parent / "assets"
DEFAULT_SKELETON_FILE = ASSETS / "default_skeleton.json"
DEFAULT_POLICY_FILE = ASSETS / "policy.onnx"
CONTROL_HZ = 30


def save_skeleton(skeleton: Skeleton, path: Path) -> None:
    path.write_text(json.dumps({"offsets_m": np.round(skeleton.offsets_m, 6).tolist(),
                                "end_offsets_m": np.round(skeleton.end_offsets_m, 6).tolist(),
                                "foot_pitch_rad": round(float(skeleton.foot_pitch_rad), 6)},
                               indent=1))


@lru_cache(maxsize=1)
def default_skeleton() -> Skeleton:
    raw = json.loads(DEFAULT_SKELETON_FILE.read_text())
    return Skeleton(np.array(raw["offsets_m"]), np.array(raw["end_offsets_m"]),
                    float(raw["foot_pitch_rad"]))


@lru_cache(maxsize=4)
def default_humanoid(physics_hz: int = 240) -> HumanoidModel:
    return build_humanoid(default_skeleton(), HumanoidConfig(physics_hz=physics_hz))


def expected_spec(humanoid: HumanoidModel, **overrides) -> PolicySpec:
    """The contract a policy must meet to drive ``humanoid`` in this build."""
    base = dict(humanoid_hash=humanoid.model_hash, obs_layout=OBS_LAYOUT, obs_version=OBS_VERSION,
                action_dim=ActuatorLayout.of(humanoid).nu, control_hz=CONTROL_HZ,
                physics_hz=humanoid.config.physics_hz)
    base.update(overrides)
    return PolicySpec(**base)
