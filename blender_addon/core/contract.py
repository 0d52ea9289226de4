"""The policy contract: a versioned ``PolicySpec`` carried in the ONNX file's metadata.

On load every mismatch between the file and this build (humanoid hash, observation layout,
action size, rates, graph input/output names) is collected and reported in one error.
No bpy, mujoco or torch here; the ``onnx`` package is not needed to read a spec.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .errors import UserError

SPEC_VERSION = 1
METADATA_KEY = "physics_inbetween.policy_spec"
INPUT_NAME = "obs"
OUTPUT_NAME = "actions"
CONVENTIONS = {"quaternion": "wxyz", "up": "+Z", "forward": "+X", "units": "m",
               "euler": "intrinsic"}


class PolicyError(UserError):
    """A policy file that cannot be used; the message lists every problem found."""


@dataclass(frozen=True)
class PolicySpec:
    humanoid_hash: str
    obs_layout: tuple[tuple[str, int], ...]
    obs_version: int
    action_dim: int
    action_mode: str = "residual"
    """"residual": PD targets = the keys' interpolation + action_scale·action; "absolute":
    PD targets = action_scale·action."""
    action_scale: float = 1.0
    control_hz: int = 30
    physics_hz: int = 240
    key_interval_s: tuple[float, float] = (1.0, 1.0)
    """Smallest and largest key spacing the policy was trained for."""
    velocity_lead_s: float = 0.0
    """The residual base's PD targets lead the base motion by this many seconds of its velocity
    (``core.sim.lead_targets``; kd/kp = 0.1 s makes the PD track the motion's velocity)."""
    observation: str = "keys"
    """"keys": the paper's keyframe state; "tracking": the baseline fed interpolated frames."""
    reference: str = "slerp"
    """The dense motion a tracking policy was trained to follow: "slerp" (the keys'
    interpolation) or "kinematic" (the learned in-betweener's motion through the keys). The
    add-on feeds it unless the user picks another; older files read as "slerp"."""
    conventions: dict = field(default_factory=lambda: dict(CONVENTIONS))
    spec_version: int = SPEC_VERSION
    notes: str = ""

    @property
    def obs_dim(self) -> int:
        return sum(n for _, n in self.obs_layout)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @staticmethod
    def from_json(text: str) -> PolicySpec:
        try:
            raw = json.loads(text)
            raw["obs_layout"] = tuple((str(n), int(s)) for n, s in raw["obs_layout"])
            raw["key_interval_s"] = tuple(float(x) for x in raw["key_interval_s"])
            return PolicySpec(**raw)
        except (KeyError, TypeError, ValueError) as exc:
            raise PolicyError(f"policy spec in the file is malformed: {exc}") from exc

    def summary(self) -> str:
        lo, hi = self.key_interval_s
        keys = f"{lo:g} s" if lo == hi else f"{lo:g}–{hi:g} s"
        return (f"{self.observation} policy v{self.spec_version}, keys every {keys}, "
                f"{self.control_hz} Hz control, {self.obs_dim} obs → {self.action_dim} "
                f"({self.action_mode}), humanoid {self.humanoid_hash}")

    def mismatches(self, expected: PolicySpec) -> list[str]:
        """Every way this spec differs from what the running build needs."""
        out = []
        if self.spec_version != expected.spec_version:
            out.append(f"spec version {self.spec_version}, this build reads "
                       f"{expected.spec_version}")
        if self.humanoid_hash != expected.humanoid_hash:
            out.append(f"trained for humanoid {self.humanoid_hash}, this build simulates "
                       f"{expected.humanoid_hash}")
        if self.obs_version != expected.obs_version or self.obs_layout != expected.obs_layout:
            out.append(f"observation v{self.obs_version} with {self.obs_dim} values, this build "
                       f"builds v{expected.obs_version} with {expected.obs_dim}")
        if self.action_dim != expected.action_dim:
            out.append(f"{self.action_dim} actions, the humanoid has {expected.action_dim} "
                       "actuators")
        if self.control_hz != expected.control_hz or self.physics_hz != expected.physics_hz:
            out.append(f"{self.control_hz} Hz control over {self.physics_hz} Hz physics, this "
                       f"build runs {expected.control_hz} over {expected.physics_hz}")
        if self.action_mode not in ("residual", "absolute"):
            out.append(f"unknown action mode {self.action_mode!r}")
        if self.reference not in ("slerp", "kinematic"):
            out.append(f"unknown reference {self.reference!r} (this build has slerp, kinematic)")
        if self.conventions != expected.conventions:
            out.append(f"conventions {self.conventions}, expected {expected.conventions}")
        return out


def open_onnx_session(path: Path, error: type[Exception], what: str):
    """A single-threaded CPU ONNX Runtime session on ``path`` (deterministic and cheap at batch
    1) and its custom metadata; a missing or unreadable file raises ``error`` naming it."""
    if not path.is_file():
        raise error(f"{what} file {path} does not exist")
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    try:
        session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own types for corrupt files
        raise error(f"{path} is not a readable ONNX model: {exc}") from exc
    return session, session.get_modelmeta().custom_metadata_map
