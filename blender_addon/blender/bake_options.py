"""What a bake is asked to do, and the bpy-free pieces around the engine call.

``BakeOptions`` is what the panel, the operator and the batch script fill in; pushes are given
in scene frames and Blender world axes and converted here to the engine's seconds and canonical
axes. Also: the dense reference a physics bake's tracking controller follows, and the
key-spacing check the panel shows. The bake report's short form is in
``report_text``.
No bpy; mujoco and onnxruntime are imported only when a controller, a kinematic model or the
engine is made.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from ..core.kinematic_model import KinematicSpec
from ..core.reference import REFERENCES
from ..core.rotations import quat_rotate
from ..core.skeleton import JOINT_NAMES

POLICY_AUTO, POLICY_TRACKER = "auto", "tracker"
MODE_PHYSICS, MODE_KINEMATIC = "physics", "kinematic"
MODES = (MODE_PHYSICS, MODE_KINEMATIC)
OUTPUT_SUFFIX = {MODE_PHYSICS: "_physics", MODE_KINEMATIC: "_kinematic"}
REFERENCE_SLERP, REFERENCE_KINEMATIC = REFERENCES
DEFAULT_INTERVAL_S = (1.0, 1.0)  # what the non-learned key tracker is documented for
KINEMATIC_INTERVAL_S: tuple[float, float] = next(
    f.default for f in fields(KinematicSpec) if f.name == "key_interval_s")
"""Key spacing the kinematic models are trained for (``KinematicSpec``'s default, 0.5–2 s)."""


@dataclass(frozen=True)
class PushSpec:
    """A push as an animator gives it."""

    frame: float
    """Scene frame where the push starts."""
    body: str
    """Canonical body it acts on (Hips, Chest, Head, ...)."""
    direction: tuple[float, float, float]
    """Direction in Blender world axes (any length)."""
    strength_n: float
    """Force in newtons."""
    duration_s: float = 0.2
    """How long the force is held, seconds."""


@dataclass(frozen=True)
class RandomPushSpec:
    """Random horizontal chest pushes: spacing 2/3–4/3 of 1/rate, strength 2/3–4/3 of it."""

    seed: int = 0
    rate_per_s: float = 1.0 / 3.0
    """Mean pushes per second (1/3: one every 2–4 s, as the CLI's --random-pushes)."""
    strength_n: float = 225.0
    """Mean strength (225: 150–300 N, as the CLI's)."""


@dataclass(frozen=True)
class BakeOptions:
    policy: str = POLICY_AUTO
    """"auto" (the bundled policy, else the key tracker), "tracker", or a policy file path."""
    seed: int = 0
    """Engine seed (added to the random-push seed)."""
    pushes: tuple[PushSpec, ...] = ()
    random_pushes: RandomPushSpec | None = None
    frame_range: tuple[float, float] | None = None
    """Only keys inside this range (inclusive) are used; None: all keys."""
    in_place: bool = False
    """Write into the assigned action (a backup copy keeps the keys) instead of a new one."""
    bones: dict[str, str] = field(default_factory=dict)
    """The user's mapping {canonical joint: bone}; empty: detect it."""
    rig: str = "auto"
    """Preset to use when ``bones`` is empty: "auto" or a preset name."""
    assist: float = 0.0
    """Pelvis assist from 0 (fully physical, identical to none) to 1 (physics mode only)."""
    mode: str = MODE_PHYSICS
    """"physics" (simulate) or "kinematic" (the learned kinematic preview: no physics, so the
    policy, pushes and assist do not apply)."""
    kinematic_model: str = POLICY_AUTO
    """"auto" (the bundled ``assets/kinematic.onnx``) or a kinematic model file path: the
    kinematic preview's model, and the learned reference's."""
    reference: str | None = None
    """Physics mode: the dense motion a tracking controller follows between the keys (the key
    tracker's PD targets and the assist's target, a tracking policy's observation): "slerp" (the
    keys' interpolation), "kinematic" (the kinematic model's motion), or None: what the
    controller was trained on (``core.reference.preferred_reference``). A keys-only policy
    ignores it."""

    def check(self) -> None:
        """Raise ``ValueError`` on a mode, reference or assist no bake accepts (before anything
        runs)."""
        if self.mode not in MODES:
            raise ValueError(f"mode {self.mode!r} is not one of {', '.join(MODES)}")
        if self.reference is not None and self.reference not in REFERENCES:
            raise ValueError(f"reference {self.reference!r} is not one of "
                             f"{', '.join(REFERENCES)}")
        if self.mode == MODE_KINEMATIC and self.reference not in (None, REFERENCE_SLERP):
            raise ValueError("a reference only applies to the physics mode; the kinematic mode "
                             "simulates nothing")
        if not (np.isfinite(self.assist) and 0.0 <= self.assist <= 1.0):
            raise ValueError(f"assist must be between 0 and 1, got {self.assist:g}")


def engine_pushes(options: BakeOptions, world_to_canonical_wxyz: np.ndarray, first_frame: float,
                  fps: float, duration_s: float) -> list:
    """The engine's ``Push`` list (seconds from the first key, canonical axes)."""
    from ..core.sim import Push, random_pushes

    out = []
    for p in options.pushes:
        if p.body not in JOINT_NAMES:
            raise ValueError(f"push on unknown body {p.body!r}; bodies: {', '.join(JOINT_NAMES)}")
        d = quat_rotate(world_to_canonical_wxyz, np.asarray(p.direction, dtype=np.float64))
        push = Push(p.body, (p.frame - first_frame) / fps, float(p.duration_s),
                    tuple(float(x) for x in d), float(p.strength_n))
        push.force_n()  # validates the direction
        if push.duration_s <= 0 or push.magnitude_n < 0:
            raise ValueError(f"push at frame {p.frame:g}: strength must be ≥ 0 and duration > 0")
        out.append(push)
    rp = options.random_pushes
    if rp is not None:
        if rp.rate_per_s <= 0 or rp.strength_n < 0:
            raise ValueError("random pushes: rate must be > 0 and strength ≥ 0")
        every = 1.0 / rp.rate_per_s
        out += random_pushes(rp.seed + options.seed, duration_s,
                             interval_s=(every * 2 / 3, every * 4 / 3),
                             magnitude_n=(rp.strength_n * 2 / 3, rp.strength_n * 4 / 3))
    return out


def load_controller(policy: str):
    """(controller, humanoid or None, PolicySpec or None) for ``policy`` (raises PolicyError)."""
    from ..core.contract import PolicyError
    from ..core.controllers import KeyTracker, OnnxPolicy
    from ..core.defaults import DEFAULT_POLICY_FILE, default_humanoid, expected_spec

    if not policy:
        raise PolicyError("no policy file chosen")
    path = policy
    if policy == POLICY_AUTO:
        path = str(DEFAULT_POLICY_FILE) if DEFAULT_POLICY_FILE.is_file() else POLICY_TRACKER
    if path == POLICY_TRACKER:
        return KeyTracker(), None, None
    humanoid = default_humanoid()
    controller = OnnxPolicy(Path(path), expected_spec(humanoid))
    return controller, humanoid, controller.spec


def load_kinematic_model(choice: str, purpose: str = "the kinematic preview"):
    """The ``KinematicModel`` for ``choice`` ("auto": the bundled file); raises
    ``KinematicModelError`` naming the file when it is missing or unusable."""
    from ..core import kinematic_model as km

    if not choice:
        raise km.KinematicModelError("no kinematic model file chosen")
    if choice == POLICY_AUTO:
        if not km.DEFAULT_KINEMATIC_FILE.is_file():
            raise km.KinematicModelError(
                f"{purpose} needs a model file: the bundled {km.DEFAULT_KINEMATIC_FILE} "
                "is missing; choose a kinematic model file")
        return km.KinematicModel(km.DEFAULT_KINEMATIC_FILE)
    return km.KinematicModel(Path(choice))


def reference_kind(options: BakeOptions, controller) -> str:
    """The reference a physics bake follows: the user's choice, else what the controller was
    trained on."""
    from ..core.reference import preferred_reference

    return options.reference or preferred_reference(controller)


def engine_reference(options: BakeOptions, keys, key_frames: np.ndarray, fps: float,
                     kind: str) -> tuple[object | None, str, list[str]]:
    """(the engine's ``reference``, the kind followed, warnings) for a physics bake of ``keys``
    (the very keys the engine gets) following reference ``kind`` (``reference_kind``'s).
    "slerp": None (the engine's own default: the keys' slerp for a tracking policy, the keys
    for the key tracker, which interpolates them the same way); "kinematic": the kinematic
    model's motion through the keys (or the slerp where that motion is no body's, see
    ``core.reference.engine_reference``), and a warning naming the key frames whose spacing the
    model was not trained for. Raises ``KinematicModelError`` on a missing or unusable model."""
    from ..core import reference as ref

    if kind != REFERENCE_KINEMATIC:
        return None, kind, []
    model = load_kinematic_model(options.kinematic_model, "the learned reference")
    spacing = key_spacing(key_frames, fps, tuple(model.spec.key_interval_s), "kinematic model")
    notes = [f"learned reference: {spacing.warning()}"] if spacing.warning() else []
    reference, kind, fallback = ref.engine_reference(keys, kind, model)
    return reference, kind, notes + fallback


def engine_kwargs(options: BakeOptions, controller, humanoid, pushes: list,
                  key_frames: np.ndarray, reference=None) -> dict:
    """Keyword arguments of ``core.engine.run_inbetween`` (output at the control rate: the
    bake samples it at the scene's frames itself). ``key_frames`` Shape [K]: the keys' scene
    frames, which the feasibility suggestions name; ``reference``: ``engine_reference``'s."""
    from ..core.defaults import CONTROL_HZ

    return dict(controller=controller, humanoid=humanoid, pushes=pushes, seed=options.seed,
                out_fps=float(CONTROL_HZ), assist=float(options.assist),
                key_frames=np.round(np.asarray(key_frames, dtype=np.float64)).astype(int),
                reference=reference)


def keys_in_range(frames: np.ndarray, frame_range: tuple[float, float] | None) -> np.ndarray:
    frames = np.asarray(frames, dtype=np.float64)
    if frame_range is None:
        return frames
    lo, hi = frame_range
    if hi < lo:
        raise ValueError(f"frame range {lo:g}–{hi:g} is empty")
    return frames[(frames >= lo - 1e-6) & (frames <= hi + 1e-6)]


@dataclass(frozen=True)
class KeySpacing:
    count: int
    first: float
    last: float
    mean_interval_s: float
    off_frames: tuple[float, ...]
    """Frames of the keys ending an interval outside the supported spacing."""
    supported_s: tuple[float, float]
    trained: str = "policy"
    """What was trained for ``supported_s`` (named in the warning)."""

    def warning(self) -> str:
        if not self.off_frames:
            return ""
        lo, hi = self.supported_s
        want = f"{lo:g} s" if lo == hi else f"{lo:g}–{hi:g} s"
        frames = ", ".join(f"{f:g}" for f in self.off_frames[:8])
        more = f" and {len(self.off_frames) - 8} more" if len(self.off_frames) > 8 else ""
        return f"key spacing differs from the {self.trained}'s {want} at frames {frames}{more}"


def key_spacing(frames: np.ndarray, fps: float, supported_s: tuple[float, float] | None = None,
                trained: str = "policy") -> KeySpacing:
    """Count, range and mean interval of the keys; keys whose interval from the previous key is
    off the supported spacing by more than half a frame."""
    f = np.asarray(frames, dtype=np.float64)
    lo, hi = supported_s or DEFAULT_INTERVAL_S
    if len(f) == 0:
        return KeySpacing(0, 0.0, 0.0, 0.0, (), (lo, hi), trained)
    gaps = np.diff(f) / fps
    tol = 0.5 / fps
    off = tuple(float(x) for x in f[1:][(gaps < lo - tol) | (gaps > hi + tol)])
    mean = float(gaps.mean()) if len(gaps) else 0.0
    return KeySpacing(len(f), float(f[0]), float(f[-1]), mean, off, (lo, hi), trained)


def spacing_checks(frames: np.ndarray, fps: float, mode: str, reference: str,
                   policy_interval_s: tuple[float, float] | None) -> tuple[KeySpacing, list[str]]:
    """The panel's key summary and its warnings for a mode: the physics mode checks against the
    policy's spacing (and, with the learned reference, the kinematic model's too); the kinematic
    preview against the kinematic model's (``KINEMATIC_INTERVAL_S``)."""
    if mode == MODE_KINEMATIC:
        info = key_spacing(frames, fps, KINEMATIC_INTERVAL_S, "kinematic model")
        return info, [info.warning()] if info.warning() else []
    info = key_spacing(frames, fps, policy_interval_s)
    out = [info.warning()] if info.warning() else []
    if reference == REFERENCE_KINEMATIC:
        ref = key_spacing(frames, fps, KINEMATIC_INTERVAL_S, "kinematic model").warning()
        out += [f"learned reference: {ref}"] if ref else []
    return info, out
