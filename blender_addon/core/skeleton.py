"""The canonical 22-joint humanoid skeleton every rig and the simulator meet on.

Canonical world frame: right-handed, +Z up, metres; the character's rest pose is a T-pose
facing +X with its left side towards +Y. At rest every joint frame is aligned with the world, so
a canonical joint rotation is directly the rotation of that joint's ball/hinge in the humanoid.
No bpy, mujoco or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "Hips", "Spine", "Chest", "Neck", "Head",
    "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
    "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R",
    "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
    "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R",
)  # fmt: skip
# With the training data's constant top joint (joint_Root: the origin) this is its 22-joint layout;
# a pose is the root translation (on Hips) plus one rotation per joint listed here.
NUM_JOINTS = len(JOINT_NAMES)
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}

PARENT_NAMES: dict[str, str | None] = {
    "Hips": None, "Spine": "Hips", "Chest": "Spine", "Neck": "Chest", "Head": "Neck",
    "Shoulder_L": "Chest", "UpperArm_L": "Shoulder_L", "LowerArm_L": "UpperArm_L",
    "Hand_L": "LowerArm_L",
    "Shoulder_R": "Chest", "UpperArm_R": "Shoulder_R", "LowerArm_R": "UpperArm_R",
    "Hand_R": "LowerArm_R",
    "UpperLeg_L": "Hips", "LowerLeg_L": "UpperLeg_L", "Foot_L": "LowerLeg_L", "Toes_L": "Foot_L",
    "UpperLeg_R": "Hips", "LowerLeg_R": "UpperLeg_R", "Foot_R": "LowerLeg_R", "Toes_R": "Foot_R",
}  # fmt: skip
PARENTS = np.array(
    [-1 if PARENT_NAMES[n] is None else JOINT_INDEX[PARENT_NAMES[n]] for n in JOINT_NAMES]
)

# The child that defines each joint's bone direction (None: the bone ends at an end site).
MAIN_CHILD: dict[str, str | None] = {
    "Hips": "Spine", "Spine": "Chest", "Chest": "Neck", "Neck": "Head", "Head": None,
    "Shoulder_L": "UpperArm_L", "UpperArm_L": "LowerArm_L", "LowerArm_L": "Hand_L", "Hand_L": None,
    "Shoulder_R": "UpperArm_R", "UpperArm_R": "LowerArm_R", "LowerArm_R": "Hand_R", "Hand_R": None,
    "UpperLeg_L": "LowerLeg_L", "LowerLeg_L": "Foot_L", "Foot_L": "Toes_L", "Toes_L": None,
    "UpperLeg_R": "LowerLeg_R", "LowerLeg_R": "Foot_R", "Foot_R": "Toes_R", "Toes_R": None,
}  # fmt: skip

_UP, _DOWN = (0.0, 0.0, 1.0), (0.0, 0.0, -1.0)
_LEFT, _RIGHT, _FWD = (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (1.0, 0.0, 0.0)
# Bone direction of each joint in the canonical T-pose (for end bones: the end site's).
TPOSE_DIRECTION: dict[str, tuple[float, float, float]] = {
    "Hips": _UP, "Spine": _UP, "Chest": _UP, "Neck": _UP, "Head": _UP,
    "Shoulder_L": _LEFT, "UpperArm_L": _LEFT, "LowerArm_L": _LEFT, "Hand_L": _LEFT,
    "Shoulder_R": _RIGHT, "UpperArm_R": _RIGHT, "LowerArm_R": _RIGHT, "Hand_R": _RIGHT,
    "UpperLeg_L": _DOWN, "LowerLeg_L": _DOWN, "Foot_L": _FWD, "Toes_L": _FWD,
    "UpperLeg_R": _DOWN, "LowerLeg_R": _DOWN, "Foot_R": _FWD, "Toes_R": _FWD,
}  # fmt: skip

FEET = ("Foot_L", "Toes_L", "Foot_R", "Toes_R")
END_EFFECTORS = ("Hand_L", "Hand_R", "Foot_L", "Foot_R")


@dataclass(frozen=True)
class Skeleton:
    """Bone lengths and directions of one character in the canonical T-pose.

    ``offsets_m``: Shape [J, 3], each joint's position in its parent's frame at rest (metres,
    canonical axes); the Hips entry is the hips' rest height above the floor.
    ``end_offsets_m``: Shape [J, 3], the end site of each joint with no canonical child (head
    top, hand tip, toe tip); zero for the others.
    """

    offsets_m: np.ndarray
    end_offsets_m: np.ndarray
    foot_pitch_rad: float = 0.0
    """How far the ankle-to-toe bone points below horizontal when the foot stands flat (the
    T-pose draws it horizontal); the humanoid's soles are built flat for that pitch."""

    def rest_positions_m(self) -> np.ndarray:
        """Shape [J, 3]: global joint positions in the T-pose (frames are world-aligned)."""
        pos = np.zeros((NUM_JOINTS, 3))
        for j in range(NUM_JOINTS):
            p = PARENTS[j]
            pos[j] = self.offsets_m[j] + (pos[p] if p >= 0 else 0.0)
        return pos

    def height_m(self) -> float:
        """Standing height in the T-pose: floor to the top of the head end site."""
        top = self.rest_positions_m()[JOINT_INDEX["Head"], 2] + self.end_offsets_m[
            JOINT_INDEX["Head"], 2
        ]
        return float(top)

    def leg_length_m(self) -> float:
        """Hip joint to ankle in the T-pose (legs straight down)."""
        idx = [JOINT_INDEX[n] for n in ("UpperLeg_L", "LowerLeg_L", "Foot_L")]
        return float(-self.offsets_m[idx, 2].sum())

    def ankle_height_m(self) -> float:
        """Height of the ankle above the floor in the T-pose (the sole's depth)."""
        return float(self.offsets_m[0, 2] - self.leg_length_m())

    def scaled(self, factor: float) -> Skeleton:
        return Skeleton(self.offsets_m * factor, self.end_offsets_m * factor, self.foot_pitch_rad)
