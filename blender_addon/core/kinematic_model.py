"""Learned kinematic in-betweening: keys -> a dense canonical motion, with a small ONNX model.

The model sees, for each gap between two keys, up to four keys (the one before, the two
bounding keys, the one after) expressed in the first bounding key's facing frame, and returns a
residual over the keys' slerp/linear interpolation at the requested normalised times ``tau`` in
[0, 1] of the gap. The graph builds that residual from sine modes, so it is zero at ``tau`` = 0
and 1 by construction: the output passes through the keys (frames at key times are the keys,
exactly). The features are built here, by the one function the trainer also uses.
The contract (``KinematicSpec``) travels in the ONNX metadata and is checked on load.
No bpy, mujoco or torch here; onnxruntime is imported only when a model is loaded.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from .contract import CONVENTIONS, METADATA_KEY, PolicyError, open_onnx_session
from .motion import Motion
from .rotations import (
    heading_angle,
    matrix_from_quat,
    quat_from_axis_angle,
    quat_from_yaw,
    quat_mul,
    quat_normalize,
    quat_rotate,
)
from .skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS, Skeleton

DEFAULT_KINEMATIC_FILE = Path(__file__).resolve().parent.parent / "assets" / "kinematic.onnx"
KINEMATIC_SPEC_VERSION = 1
KINEMATIC_METADATA_KEY = "physics_inbetween.kinematic_spec"
FEATURE_VERSION = 1
KEYS_INPUT, TAU_INPUT = "keys", "tau"
OUTPUT_NAMES = ("rot_residual", "root_residual", "contact")
CONTACT_JOINTS = ("Foot_L", "Toes_L", "Foot_R", "Toes_R")
CONTEXT_KEYS = ("key_prev", "key_0", "key_1", "key_next")
POSE_DIM = 3 + 6 + 6 * (NUM_JOINTS - 1)  # root position, root 6D, the other joints' local 6D
FEATURE_LAYOUT: tuple[tuple[str, int], ...] = (
    *((name, POSE_DIM) for name in CONTEXT_KEYS), ("intervals_s", 3), ("context_valid", 2))
FEATURE_DIM = sum(n for _, n in FEATURE_LAYOUT)


class KinematicModelError(PolicyError):
    """A kinematic model file that cannot be used; the message lists every problem found."""


@dataclass(frozen=True)
class KinematicSpec:
    """What a kinematic in-betweening model was trained for (the ONNX file's metadata)."""

    skeleton_offsets_m: tuple[tuple[float, float, float], ...]
    """The training character's bone offsets [J, 3]; keys are mapped onto it and back."""
    skeleton_end_offsets_m: tuple[tuple[float, float, float], ...]
    foot_pitch_rad: float = 0.0
    joint_names: tuple[str, ...] = JOINT_NAMES
    parents: tuple[int, ...] = tuple(int(p) for p in PARENTS)
    feature_layout: tuple[tuple[str, int], ...] = FEATURE_LAYOUT
    feature_version: int = FEATURE_VERSION
    key_interval_s: tuple[float, float] = (0.5, 2.0)
    """Smallest and largest key spacing trained for; other spacings run with a warning."""
    fps: float = 30.0
    """Frame rate of the training data (the model itself is continuous in time)."""
    contact_joints: tuple[str, ...] = CONTACT_JOINTS
    conventions: dict = field(default_factory=lambda: dict(CONVENTIONS))
    kind: str = "kinematic"
    spec_version: int = KINEMATIC_SPEC_VERSION
    notes: str = ""

    @property
    def skeleton(self) -> Skeleton:
        return Skeleton(np.array(self.skeleton_offsets_m, dtype=np.float64),
                        np.array(self.skeleton_end_offsets_m, dtype=np.float64),
                        float(self.foot_pitch_rad))

    @staticmethod
    def for_skeleton(skeleton: Skeleton, **kw) -> KinematicSpec:
        rows = lambda a: tuple(tuple(round(float(x), 6) for x in r) for r in a)  # noqa: E731
        return KinematicSpec(rows(skeleton.offsets_m), rows(skeleton.end_offsets_m),
                             round(float(skeleton.foot_pitch_rad), 6), **kw)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @staticmethod
    def from_json(text: str) -> KinematicSpec:
        try:
            raw = json.loads(text)
            for key in ("skeleton_offsets_m", "skeleton_end_offsets_m"):
                raw[key] = tuple(tuple(float(x) for x in r) for r in raw[key])
            raw["feature_layout"] = tuple((str(n), int(s)) for n, s in raw["feature_layout"])
            for key, kind in (("joint_names", str), ("parents", int), ("contact_joints", str),
                              ("key_interval_s", float)):
                raw[key] = tuple(kind(x) for x in raw[key])
            return KinematicSpec(**raw)
        except (KeyError, TypeError, ValueError) as exc:
            raise KinematicModelError(f"kinematic spec in the file is malformed: {exc}") from exc

    def mismatches(self, expected: KinematicSpec) -> list[str]:
        """Every way this spec differs from what the running build needs (the skeleton's
        proportions may differ; its topology and the feature layout may not)."""
        out = []
        if self.kind != "kinematic":
            out.append(f"model kind {self.kind!r}, expected 'kinematic'")
        if self.spec_version != expected.spec_version:
            out.append(f"spec version {self.spec_version}, this build reads "
                       f"{expected.spec_version}")
        if self.joint_names != expected.joint_names or self.parents != expected.parents:
            out.append(f"skeleton of {len(self.joint_names)} joints "
                       f"({', '.join(self.joint_names[:3])}, ...), this build uses "
                       f"{len(expected.joint_names)} ({', '.join(expected.joint_names[:3])}, ...)"
                       " or another hierarchy")
        offsets = np.asarray(self.skeleton_offsets_m)
        if offsets.shape != (len(expected.joint_names), 3) or not np.all(np.isfinite(offsets)):
            out.append(f"skeleton offsets of shape {offsets.shape}, expected "
                       f"({len(expected.joint_names)}, 3) finite values")
        if (self.feature_version != expected.feature_version
                or self.feature_layout != expected.feature_layout):
            out.append(f"features v{self.feature_version} with "
                       f"{sum(n for _, n in self.feature_layout)} values, this build builds "
                       f"v{expected.feature_version} with {FEATURE_DIM}")
        if self.contact_joints != expected.contact_joints:
            out.append(f"contacts for {self.contact_joints}, expected {expected.contact_joints}")
        if self.conventions != expected.conventions:
            out.append(f"conventions {self.conventions}, expected {expected.conventions}")
        return out


def rot6d(q_wxyz: np.ndarray) -> np.ndarray:
    """The first two columns of each rotation matrix (Zhou et al. 2019). [..., 4] -> [..., 6]."""
    m = matrix_from_quat(q_wxyz)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def window_features(root_pos_m: np.ndarray, local_quat_wxyz: np.ndarray, times_s: np.ndarray,
                    valid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Model inputs for G gaps, each with its four context keys (prev, k0, k1, next).

    ``root_pos_m`` Shape [G, 4, 3] (world); ``local_quat_wxyz`` [G, 4, J, 4]; ``times_s`` [G, 4];
    ``valid`` [G, 4] (bool; k0 and k1 must be valid; a missing key holds any finite pose).
    Returns the features [G, FEATURE_DIM] (float32), and each gap's facing frame: the yaw
    [G] (rad) of k0's hips and its origin [G, 3] (k0's root on the floor)."""
    g = root_pos_m.shape[0]
    yaw = heading_angle(local_quat_wxyz[:, 1, 0])
    origin = root_pos_m[:, 1].copy()
    origin[:, 2] = 0.0
    inv = quat_from_yaw(-yaw)[:, None]  # [G, 1, 4]
    root_f = quat_rotate(inv, root_pos_m - origin[:, None])
    hips = local_quat_wxyz[:, :, 0]
    hips_f = quat_mul(np.broadcast_to(inv, hips.shape), hips)
    pose = np.concatenate([root_f, rot6d(hips_f), rot6d(local_quat_wxyz[:, :, 1:]).reshape(
        g, 4, -1)], axis=-1)
    valid = np.asarray(valid, dtype=bool)
    t = np.asarray(times_s, dtype=np.float64)
    intervals = np.diff(t, axis=1) * np.array([valid[:, 0], np.ones(g), valid[:, 3]]).T
    extra = np.concatenate([intervals, valid[:, [0, 3]].astype(np.float64)], axis=1)
    return (np.concatenate([pose.reshape(g, -1), extra], axis=1).astype(np.float32),
            yaw, origin)


def key_windows(keys: Motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``window_features`` of every gap between consecutive keys (G = K - 1), each with the
    key before and after it where there is one."""
    idx = np.arange(keys.num_frames - 1)[:, None] + np.arange(-1, 3)[None]  # [G, 4]
    valid = (idx >= 0) & (idx < keys.num_frames)
    idx = np.clip(idx, 0, keys.num_frames - 1)
    return window_features(keys.root_pos_m[idx], keys.local_quat_wxyz[idx], keys.times_s[idx],
                           valid)


def compose(base_root_m: np.ndarray, base_local_quat_wxyz: np.ndarray, yaw_rad: np.ndarray,
            root_residual_f: np.ndarray, rot_residual: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """The model's pose: the interpolation plus its residual. Root: base + the facing frame's
    offset turned to the world; rotations: base ⊗ exp(residual) (body frame, axis-angle).
    Shapes [..., 3], [..., J, 4], [...], [..., 3], [..., J, 3]."""
    root = base_root_m + quat_rotate(quat_from_yaw(yaw_rad), root_residual_f)
    return root, quat_normalize(quat_mul(base_local_quat_wxyz, quat_from_axis_angle(rot_residual)))


@dataclass
class KinematicResult:
    clip: Motion  # dense, on the keys' skeleton, from the first key to the last
    contact: np.ndarray  # [T, len(contact_joints)] contact probability of each foot joint
    contact_joints: tuple[str, ...]
    model_time_s: float  # features + ONNX Runtime + composition
    warnings: list[str]
    implausible: str = ""  # why no body could make this motion ('' if one could)


# A plausible in-between, in hips heights: on all 184 Bandai validation clips the model's root
# stays within 0.08 of the keys' height range and moves under 4.8 per second; on the CMU test
# rigs (unlike its training data) it left that range by 0.6-5.4 and moved at 14-192 per second.
MAX_ROOT_HEIGHT_EXCESS_HIPS = 0.3
MAX_ROOT_SPEED_HIPS_PER_S = 8.6  # twice the fastest 1 s of the training set


def implausible_motion(clip: Motion, keys: Motion) -> str:
    """Why ``clip`` (the model's motion through ``keys``, same skeleton) is no body's motion:
    its root far above or below the keys' heights, or faster than any run; '' if plausible."""
    hips = float(keys.skeleton.offsets_m[0, 2])
    z, key_z = clip.root_pos_m[:, 2], keys.root_pos_m[:, 2]
    excess = max(float(key_z.min() - z.min()), float(z.max() - key_z.max())) / hips
    steps = np.linalg.norm(np.diff(clip.root_pos_m, axis=0), axis=1) * clip.fps / hips
    speed = float(steps.max()) if len(steps) else 0.0
    if excess <= MAX_ROOT_HEIGHT_EXCESS_HIPS and speed <= MAX_ROOT_SPEED_HIPS_PER_S:
        return ""
    return (f"the kinematic model's motion is no body's (root {excess:.1f} hips heights beyond "
            f"the keys' heights, {speed:.0f} hips heights per second at its fastest): these "
            f"keys or this rig are unlike its training data")


class KinematicModel:
    """An exported kinematic in-betweener: ``keys`` [G, F], ``tau`` [G, N] -> residuals."""

    def __init__(self, path: str | Path, expected: KinematicSpec | None = None):
        path = Path(path)
        self.session, meta = open_onnx_session(path, KinematicModelError, "kinematic model")
        if KINEMATIC_METADATA_KEY not in meta:
            what = ("a physics policy (use it with --mode physics / --policy)"
                    if METADATA_KEY in meta else "not a Physics In-between kinematic model")
            raise KinematicModelError(f"{path} is {what}: no {KINEMATIC_METADATA_KEY!r} in its "
                                      "metadata; was it exported by `trainer kinematic export`?")
        self.spec = KinematicSpec.from_json(meta[KINEMATIC_METADATA_KEY])
        expected = expected or KinematicSpec.for_skeleton(self.spec.skeleton)
        problems = self.spec.mismatches(expected)
        inputs = {i.name: i.shape for i in self.session.get_inputs()}
        outputs = {o.name: o.shape for o in self.session.get_outputs()}
        if set(inputs) != {KEYS_INPUT, TAU_INPUT}:
            problems.append(f"graph inputs {sorted(inputs)}, expected {[KEYS_INPUT, TAU_INPUT]}")
        elif isinstance(inputs[KEYS_INPUT][-1], int) and inputs[KEYS_INPUT][-1] != FEATURE_DIM:
            problems.append(f"graph input {KEYS_INPUT!r} takes {inputs[KEYS_INPUT][-1]} values, "
                            f"the features have {FEATURE_DIM}")
        if not set(OUTPUT_NAMES) <= set(outputs):
            problems.append(f"graph outputs {sorted(outputs)}, expected {list(OUTPUT_NAMES)}")
        if problems:
            raise KinematicModelError(f"kinematic model {path.name} does not fit this build: "
                                      + "; ".join(problems))
        self.path = path
        self.name = f"kinematic model {path.name}"

    def run(self, features: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, ...]:
        """Raw outputs for [G, F] features and [G, N] times: rot [G, N, J, 3], root [G, N, 3]
        (facing frame, m), contact [G, N, C]."""
        out = self.session.run(list(OUTPUT_NAMES), {KEYS_INPUT: features.astype(np.float32),
                                                    TAU_INPUT: tau.astype(np.float32)})
        return tuple(np.asarray(o, dtype=np.float64) for o in out)

    def inbetween(self, keys: Motion, out_fps: float = 30.0, lock_feet: bool = False,
                  lock_max_speed_m_s: float | None = None) -> KinematicResult:
        """Dense motion at ``out_fps`` from the first key to the last, on the keys' skeleton;
        ``lock_feet``: its stance feet held still over the predicted contacts (``foot_lock``),
        the keys untouched, where the root is no faster than ``lock_max_speed_m_s`` (None:
        everywhere)."""
        if not (np.isfinite(out_fps) and out_fps > 0):
            raise KinematicModelError(f"output frame rate must be a positive number, got {out_fps}")
        t_start = time.perf_counter()
        warnings = []
        lo, hi = self.spec.key_interval_s
        gaps = keys.intervals_s()
        if np.any(gaps < lo - 1e-6) or np.any(gaps > hi + 1e-6):
            warnings.append(f"key spacing {gaps.min():.2f}–{gaps.max():.2f} s is outside the "
                            f"{lo:g}–{hi:g} s the kinematic model was trained for")
        model_sk = self.spec.skeleton
        mkeys = replace(keys.on_skeleton(model_sk), times_s=keys.times_s - keys.times_s[0])
        n = int(np.floor(mkeys.duration_s * out_fps + 1e-6)) + 1
        t = np.arange(n) / out_fps
        # gap of each frame: [t_i, t_i+1), the last frame in the last gap
        gap = np.clip(np.searchsorted(mkeys.times_s, t, side="right") - 1, 0, keys.num_frames - 2)
        feats, yaw, _ = key_windows(mkeys)
        tau = np.clip((t - mkeys.times_s[gap]) / gaps[gap], 0.0, 1.0)
        counts = np.bincount(gap, minlength=keys.num_frames - 1)
        slot = np.arange(n) - np.concatenate([[0], np.cumsum(counts)[:-1]])[gap]
        tau_g = np.zeros((keys.num_frames - 1, max(int(counts.max()), 1)))
        tau_g[gap, slot] = tau
        rot_res, root_res, contact = self.run(feats, tau_g)
        base_root, base_rot = mkeys.sample(t)
        root, rot = compose(base_root, base_rot, yaw[gap], root_res[gap, slot],
                            rot_res[gap, slot])
        out = Motion.at_rate(root, rot, float(out_fps), model_sk, "kinematic-inbetween",
                             float(keys.times_s[0]))
        out = out.on_skeleton(keys.skeleton)
        at_key = np.abs(t[:, None] - mkeys.times_s[None]) < 1e-6
        frame, key = np.nonzero(at_key)
        out.root_pos_m[frame] = keys.root_pos_m[key]  # the keys, exactly
        out.local_quat_wxyz[frame] = quat_normalize(keys.local_quat_wxyz[key])
        if lock_feet:
            from .foot_lock import lock_feet as lock

            out = lock(out, contact[gap, slot], self.spec.contact_joints, at_key.any(axis=1),
                       max_speed_m_s=lock_max_speed_m_s)
        if not (np.all(np.isfinite(out.root_pos_m)) and np.all(np.isfinite(out.local_quat_wxyz))):
            raise KinematicModelError(f"{self.path.name} produced non-finite poses")
        problem = implausible_motion(out, keys)
        return KinematicResult(out, contact[gap, slot], self.spec.contact_joints,
                               time.perf_counter() - t_start, warnings + ([problem] if problem
                                                                          else []), problem)
