"""Dense references: keys at every control frame, for controllers that track a dense motion.

The paper's baseline (a tracking policy) and the key tracker follow a dense reference; the
keys-only policy does not need one. Two sources: the keys' slerp (root linear), as the paper's
baseline is fed, or the learned kinematic in-betweener, a natural motion through the
same keys. No bpy or torch here.
"""

from __future__ import annotations

import numpy as np

from .errors import UserError
from .motion import Motion

REFERENCES = ("slerp", "kinematic")


def preferred_reference(controller) -> str:
    """The reference a controller follows unless the user picks another: what a policy was
    trained on (its spec's ``reference``); the key tracker's is the slerp."""
    return getattr(controller, "reference", "slerp")


def slerp_reference(keys: Motion, fps: float = 30.0) -> Motion:
    """The keys' interpolation at every frame from the first key to the last."""
    frames = int(round(keys.duration_s * fps))
    t = keys.times_s[0] + np.arange(frames + 1) / fps
    root, rot = keys.sample(t)
    return Motion(t, root, rot, keys.skeleton)


def kinematic_reference(keys: Motion, model, fps: float = 30.0) -> Motion:
    """The kinematic in-betweener's motion through ``keys`` (a ``KinematicModel``)."""
    return model.inbetween(keys, out_fps=fps).clip


def engine_reference(keys: Motion, kind: str, model=None, fps: float = 30.0,
                     lock_feet: bool = False, lock_max_speed_m_s: float | None = None
                     ) -> tuple[Motion | None, str, list[str]]:
    """(the engine's ``reference``, the kind followed, warnings) for reference ``kind``.
    "slerp": None (the engine's own). "kinematic": the model's motion through the keys, unless
    no body could make it (the model extrapolating on a rig or keys unlike its training data,
    ``implausible_motion``): then the keys' slerp, with the reason, rather than a simulation
    chasing a root metres under the floor. ``lock_feet``: the motion's stance feet held still
    over the model's predicted contacts (``foot_lock``), the keys untouched, where the root
    is no faster than ``lock_max_speed_m_s`` (None: everywhere)."""
    if kind == "slerp":
        return None, kind, []
    if kind != "kinematic":
        raise UserError(f"reference must be one of {', '.join(REFERENCES)}, got {kind!r}")
    result = model.inbetween(keys, out_fps=fps, lock_feet=lock_feet,
                             lock_max_speed_m_s=lock_max_speed_m_s)
    if result.implausible:
        return None, "slerp", [f"learned reference not used: {result.implausible}; followed "
                               "the keys' slerp instead"]
    return result.clip, kind, []


def dense_reference(keys: Motion, kind: str = "slerp", kinematic_model=None,
                    fps: float = 30.0) -> Motion:
    if kind == "slerp":
        return slerp_reference(keys, fps)
    if kind == "kinematic":
        if kinematic_model is None:
            raise UserError("a kinematic reference needs a kinematic model")
        return kinematic_reference(keys, kinematic_model, fps)
    raise UserError(f"reference must be one of {', '.join(REFERENCES)}, got {kind!r}")
