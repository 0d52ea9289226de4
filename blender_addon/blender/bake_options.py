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

import numpy as np

from ..core.errors import UserError
from ..core.key_spacing import DEFAULT_INTERVAL_S, KeySpacing, key_spacing  # noqa: F401
from ..core.kinematic_model import KinematicSpec
from ..core.reference import REFERENCES
from ..core.rotations import quat_rotate
from ..core.skeleton import JOINT_NAMES

POLICY_AUTO, POLICY_TRACKER = "auto", "tracker"
MODE_PHYSICS, MODE_KINEMATIC = "physics", "kinematic"
MODES = (MODE_PHYSICS, MODE_KINEMATIC)
ONTO_CONTROLS, ONTO_DEFORM = "controls", "deform"
OUTPUT_SUFFIX = {MODE_PHYSICS: "_physics", MODE_KINEMATIC: "_kinematic"}
REFERENCE_SLERP, REFERENCE_KINEMATIC = REFERENCES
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
    controller: str = "planner"
    """"planner" (sampling, fully physical: the default), "policy" or "tracker"."""
    policy: str = POLICY_AUTO
    """The policy controller's file: "auto" (the bundled one) or a path. "tracker" or a path
    given with the default controller choose that controller."""
    budget: int | None = None
    """The planner's samples per 0.1 s segment; None: its default."""
    guided_plan: bool | None = None
    """The planner's first plan guided by the policy (``InbetweenRequest.guided_plan``); None:
    its default (on)."""
    refine: bool = False
    """The planner's second, smoothing pass (``InbetweenRequest.refine``)."""
    restarts: int | None = None
    """The planner's whole plans at most (``InbetweenRequest.restarts``); None: its default."""
    fall_restarts: int | None = None
    """The planner's further plans while they fall (``InbetweenRequest.fall_restarts``)."""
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
    onto: str = ONTO_CONTROLS
    """On a control rig (Rigify): write the result onto its FK controls (switched to FK), so it
    stays an editable rig animation, or onto the deform bones ("deform", for export: their
    constraints override those keys inside Blender). Plain armatures: the mapped bones."""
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
            raise UserError(f"mode {self.mode!r} is not one of {', '.join(MODES)}")
        if self.onto not in (ONTO_CONTROLS, ONTO_DEFORM):
            raise UserError(f"onto {self.onto!r} is not one of {ONTO_CONTROLS}, {ONTO_DEFORM}")
        if self.reference is not None and self.reference not in REFERENCES:
            raise UserError(f"reference {self.reference!r} is not one of "
                             f"{', '.join(REFERENCES)}")
        if self.mode == MODE_KINEMATIC and self.reference not in (None, REFERENCE_SLERP):
            raise UserError("a reference only applies to the physics mode; the kinematic mode "
                             "simulates nothing")
        from ..core.request import check_assist

        check_assist(self.controller_choice()[0] if self.mode == MODE_PHYSICS else "none",
                     self.assist)

    def controller_choice(self) -> tuple[str, str | None]:
        """(controller, policy file or None for the bundled one)."""
        if self.policy == POLICY_TRACKER:
            return "tracker", None
        if self.policy != POLICY_AUTO and self.controller == "planner":
            return "policy", self.policy  # a file given: the user means that policy
        if self.controller == "policy" and not self.policy:
            raise UserError("no policy file chosen")
        return self.controller, None if self.policy == POLICY_AUTO else self.policy


def engine_pushes(options: BakeOptions, world_to_canonical_wxyz: np.ndarray,
                  first_frame: float, fps: float) -> tuple[tuple, object | None]:
    """The authored pushes as the core's ``Push`` (seconds from the first key, canonical
    axes) and the random pushes as the core's ``RandomPushes``."""
    from ..core.request import RandomPushes
    from ..core.sim import Push

    out = []
    for p in options.pushes:
        if p.body not in JOINT_NAMES:
            raise UserError(f"push on unknown body {p.body!r}; bodies: {', '.join(JOINT_NAMES)}")
        d = quat_rotate(world_to_canonical_wxyz, np.asarray(p.direction, dtype=np.float64))
        push = Push(p.body, (p.frame - first_frame) / fps, float(p.duration_s),
                    tuple(float(x) for x in d), float(p.strength_n))
        push.force_n()  # validates the direction
        if push.duration_s <= 0 or push.magnitude_n < 0:
            raise UserError(f"push at frame {p.frame:g}: strength must be ≥ 0 and duration > 0")
        out.append(push)
    rp = options.random_pushes
    if rp is None:
        return tuple(out), None
    if rp.rate_per_s <= 0 or rp.strength_n < 0:
        raise UserError("random pushes: rate must be > 0 and strength ≥ 0")
    every = 1.0 / rp.rate_per_s
    return tuple(out), RandomPushes(rp.seed, (every * 2 / 3, every * 4 / 3),
                                    (rp.strength_n * 2 / 3, rp.strength_n * 4 / 3))


def physics_request(options: BakeOptions, keys, key_frames: np.ndarray, fps: float,
                    world_to_canonical_wxyz: np.ndarray):
    """The core's ``InbetweenRequest`` for a physics bake of ``keys`` (their scene frames
    ``key_frames``; output at the control rate: the bake samples it at the scene's frames)."""
    from ..core.defaults import CONTROL_HZ
    from ..core.request import InbetweenRequest

    controller, policy = options.controller_choice()
    pushes, random = engine_pushes(options, world_to_canonical_wxyz, float(key_frames[0]), fps)
    kinematic = None if options.kinematic_model == POLICY_AUTO else options.kinematic_model
    return InbetweenRequest(
        keys, controller=controller, policy_file=policy, reference=options.reference,
        kinematic_model_file=kinematic, assist=float(options.assist), pushes=pushes,
        random_pushes=random, seed=options.seed, budget=options.budget, refine=options.refine,
        guided_plan=options.guided_plan,
        restarts=options.restarts, fall_restarts=options.fall_restarts,
        out_fps=float(CONTROL_HZ), key_frames=tuple(float(f) for f in key_frames),
        frame_rate=fps)


def load_kinematic_model(choice: str, purpose: str = "the kinematic preview"):
    """The ``KinematicModel`` for ``choice`` ("auto": the bundled file); raises
    ``KinematicModelError`` naming the file when it is missing or unusable."""
    from ..core.request import load_kinematic_model as load

    if not choice:
        from ..core.kinematic_model import KinematicModelError

        raise KinematicModelError("no kinematic model file chosen")
    return load(None if choice == POLICY_AUTO else choice, purpose)


def keys_in_range(frames: np.ndarray, frame_range: tuple[float, float] | None) -> np.ndarray:
    frames = np.asarray(frames, dtype=np.float64)
    if frame_range is None:
        return frames
    lo, hi = frame_range
    if hi < lo:
        raise UserError(f"frame range {lo:g}–{hi:g} is empty")
    return frames[(frames >= lo - 1e-6) & (frames <= hi + 1e-6)]


def spacing_checks(frames: np.ndarray, fps: float, mode: str, reference: str,
                   policy_interval_s: tuple[float, float] | None,
                   trained: bool = True) -> tuple[KeySpacing, list[str]]:
    """The panel's key summary and its warnings for a mode: the physics mode checks against the
    policy's spacing (``trained``: the controller was trained for a spacing; the planner was
    not) and, with the learned reference, the kinematic model's; the kinematic preview against
    the kinematic model's (``KINEMATIC_INTERVAL_S``)."""
    if mode == MODE_KINEMATIC:
        info = key_spacing(frames, fps, KINEMATIC_INTERVAL_S, "kinematic model")
        return info, [info.warning()] if info.warning() else []
    info = key_spacing(frames, fps, policy_interval_s)
    out = [info.warning()] if info.warning() and trained else []
    if reference == REFERENCE_KINEMATIC:
        ref = key_spacing(frames, fps, KINEMATIC_INTERVAL_S, "kinematic model").warning()
        out += [f"learned reference: {ref}"] if ref else []
    return info, out
