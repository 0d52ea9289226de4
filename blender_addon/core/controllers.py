"""Controllers behind one interface: ``act(obs, base_ctrl) -> PD targets``.

``KeyTracker`` is the non-learned controller: PD tracking of the keys interpolated in time
(slerp rotations, linear root), usable with no trained policy. ``OnnxPolicy`` runs an exported
policy with ONNX Runtime (CPU provider) after validating its contract.
No bpy or torch here; onnxruntime is imported only when a policy is loaded.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from .contract import (
    INPUT_NAME,
    METADATA_KEY,
    OUTPUT_NAME,
    PolicyError,
    PolicySpec,
    open_onnx_session,
)


class Controller(Protocol):
    name: str
    observation: str | None  # "keys", "tracking", or None when it reads no observation

    def act(self, obs: np.ndarray, base_ctrl: np.ndarray) -> np.ndarray:
        """PD targets [N, nu] from observations [N, obs_dim] and the keys' interpolation as
        PD targets [N, nu]."""
        ...


class KeyTracker:
    """Track the interpolated keys with the PD servos: no learning, no balance."""

    name = "key-tracker (non-learned)"
    observation = None  # needs no observation
    velocity_lead_s = 0.0
    reference = "slerp"  # follows the keys' interpolation unless given another

    def act(self, obs: np.ndarray, base_ctrl: np.ndarray) -> np.ndarray:
        return base_ctrl


class OnnxPolicy:
    """A policy exported by the trainer: ``obs`` → ``actions``, normaliser inside the graph."""

    def __init__(self, path: str | Path, expected: PolicySpec):
        path = Path(path)
        self.session, meta = open_onnx_session(path, PolicyError, "policy")
        if METADATA_KEY not in meta:
            raise PolicyError(f"{path} has no Physics In-between policy spec in its metadata "
                              f"(key {METADATA_KEY!r}); was it exported by `trainer export`?")
        self.spec = PolicySpec.from_json(meta[METADATA_KEY])
        problems = self.spec.mismatches(expected)
        inputs = {i.name: i.shape for i in self.session.get_inputs()}
        outputs = {o.name: o.shape for o in self.session.get_outputs()}
        if INPUT_NAME not in inputs:
            problems.append(f"graph inputs {list(inputs)}, expected {INPUT_NAME!r}")
        elif inputs[INPUT_NAME][-1] not in (expected.obs_dim, None) and not isinstance(
                inputs[INPUT_NAME][-1], str):
            problems.append(f"graph input {INPUT_NAME!r} takes {inputs[INPUT_NAME][-1]} "
                            f"values, expected {expected.obs_dim}")
        if OUTPUT_NAME not in outputs:
            problems.append(f"graph outputs {list(outputs)}, expected {OUTPUT_NAME!r}")
        if problems:
            raise PolicyError(f"policy {path.name} does not fit this build: " + "; ".join(problems))
        self.name = f"policy {path.name}"
        self.observation = self.spec.observation
        self.velocity_lead_s = float(self.spec.velocity_lead_s)
        self.reference = self.spec.reference

    def act(self, obs: np.ndarray, base_ctrl: np.ndarray) -> np.ndarray:
        action = self.session.run([OUTPUT_NAME], {INPUT_NAME: obs.astype(np.float32)})[0]
        action = np.asarray(action, dtype=np.float64) * self.spec.action_scale
        return base_ctrl + action if self.spec.action_mode == "residual" else action
