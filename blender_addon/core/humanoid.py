"""The simulated humanoid: an MJCF model generated from a canonical skeleton.

One body per canonical joint, each frame aligned with the world in the T-pose, so a canonical
local rotation *is* the joint's rotation: balls at the trunk, neck, shoulders, hips and ankles,
hinges at knees, elbows and toes, wrists welded. Capsules between joints, boxes for feet and
toes with flat soles, de Leva mass fractions, position actuators (stable PD with implicit
damping) with ScaDiver's gains, joint armature, ``implicitfast``. Only geoms touch the floor
(no self-collision), which keeps stepping cheap and stable. No bpy or torch here.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from .skeleton import JOINT_INDEX, JOINT_NAMES, MAIN_CHILD, PARENTS, Skeleton

_S = 0.5**0.5
# Elbow hinge axes fitted to the Bandai-Namco mocap (the axis-angle of the forearm rotation
# keeps this direction over whole clips: a carrying angle); knees and toes flex about +Y.
HINGE_AXES: dict[str, tuple[float, float, float]] = {
    "LowerLeg_L": (0.0, 1.0, 0.0), "LowerLeg_R": (0.0, 1.0, 0.0),
    "Toes_L": (0.0, 1.0, 0.0), "Toes_R": (0.0, 1.0, 0.0),
    "LowerArm_L": (0.07, 0.44, -0.895), "LowerArm_R": (-0.07, 0.44, 0.895),
}  # fmt: skip
HINGE_RANGE_DEG: dict[str, tuple[float, float]] = {
    "LowerLeg_L": (-5.0, 150.0), "LowerLeg_R": (-5.0, 150.0),
    "Toes_L": (-60.0, 60.0), "Toes_R": (-60.0, 60.0),
    "LowerArm_L": (-10.0, 160.0), "LowerArm_R": (-10.0, 160.0),
}  # fmt: skip
BALL_RANGE_DEG: dict[str, float] = {
    "Spine": 60.0, "Chest": 60.0, "Neck": 75.0, "Head": 75.0,
    "Shoulder_L": 45.0, "Shoulder_R": 45.0, "UpperArm_L": 170.0, "UpperArm_R": 170.0,
    "UpperLeg_L": 140.0, "UpperLeg_R": 140.0, "Foot_L": 80.0, "Foot_R": 80.0,
}  # fmt: skip
WELDED = ("Hand_L", "Hand_R")
# ScaDiver's stable-PD gains (N·m/rad); kd = 0.1 kp. Torque limits are human-sized.
KP: dict[str, float] = {
    "Spine": 500, "Chest": 500, "Neck": 200, "Head": 200, "Shoulder_L": 400, "Shoulder_R": 400,
    "UpperArm_L": 400, "UpperArm_R": 400, "LowerArm_L": 300, "LowerArm_R": 300,
    "UpperLeg_L": 500, "UpperLeg_R": 500, "LowerLeg_L": 400, "LowerLeg_R": 400,
    "Foot_L": 800, "Foot_R": 800, "Toes_L": 100, "Toes_R": 100,
}  # fmt: skip
TORQUE_LIMIT: dict[str, float] = {
    "Spine": 300, "Chest": 300, "Neck": 100, "Head": 100, "Shoulder_L": 150, "Shoulder_R": 150,
    "UpperArm_L": 200, "UpperArm_R": 200, "LowerArm_L": 150, "LowerArm_R": 150,
    "UpperLeg_L": 300, "UpperLeg_R": 300, "LowerLeg_L": 300, "LowerLeg_R": 300,
    "Foot_L": 300, "Foot_R": 300, "Toes_L": 50, "Toes_R": 50,
}  # fmt: skip
# de Leva (1996) segment mass fractions, merged onto our bodies.
MASS_FRACTION: dict[str, float] = {
    "Hips": 0.142, "Spine": 0.139, "Chest": 0.196, "Neck": 0.02, "Head": 0.061,
    "Shoulder_L": 0.01, "Shoulder_R": 0.01, "UpperArm_L": 0.027, "UpperArm_R": 0.027,
    "LowerArm_L": 0.016, "LowerArm_R": 0.016, "Hand_L": 0.006, "Hand_R": 0.006,
    "UpperLeg_L": 0.100, "UpperLeg_R": 0.100, "LowerLeg_L": 0.0465, "LowerLeg_R": 0.0465,
    "Foot_L": 0.0115, "Foot_R": 0.0115, "Toes_L": 0.003, "Toes_R": 0.003,
}  # fmt: skip
# Capsule radii as fractions of standing height.
RADIUS_FRACTION: dict[str, float] = {
    "Hips": 0.055, "Spine": 0.06, "Chest": 0.065, "Neck": 0.03, "Head": 0.055,
    "Shoulder_L": 0.025, "Shoulder_R": 0.025, "UpperArm_L": 0.027, "UpperArm_R": 0.027,
    "LowerArm_L": 0.022, "LowerArm_R": 0.022, "Hand_L": 0.02, "Hand_R": 0.02,
    "UpperLeg_L": 0.04, "UpperLeg_R": 0.04, "LowerLeg_L": 0.032, "LowerLeg_R": 0.032,
}  # fmt: skip
FOOT_GEOMS = ("Foot_L", "Toes_L", "Foot_R", "Toes_R")


@dataclass(frozen=True)
class HumanoidConfig:
    """Physics settings of the generated model."""

    physics_hz: int = 240
    """Physics rate; 240 (8 substeps per 30 Hz control step) is the cheapest stable rate."""
    armature: float = 0.02
    """Joint armature (kg·m²): needed for stable PD at 240 Hz."""
    ankle_armature: float = 0.2
    """The ankles' armature (kg·m²). At 0.02 the stiff ankles (kp 800, what lets the PD stand
    alone) chattered against the floor: 9-10 rad/s of joint-velocity error five control steps
    after a mocap start, 80 % of the reward's velocity error. 0.2 removes it and the rest pose
    still stands (``python scripts/ankle_check.py``)."""
    kd_ratio: float = 0.1
    """Actuator damping kd = kd_ratio·kp (implicit in ``implicitfast``)."""
    friction: float = 1.0
    mass_kg: float | None = None
    """Total mass; None: 22 kg/m² × height², clipped to 55–80 kg."""


@dataclass
class HumanoidModel:
    """The MJCF text and the index tables the rest of the core needs."""

    xml: str
    skeleton: Skeleton
    config: HumanoidConfig
    joint_kind: dict[str, str] = field(default_factory=dict)  # "free", "ball", "hinge", "weld"
    mass_kg: float = 0.0

    @property
    def model_hash(self) -> str:
        return hashlib.sha256(self.xml.encode()).hexdigest()[:16]

    def compile(self):
        import mujoco

        return mujoco.MjModel.from_xml_string(self.xml)


def _f(v) -> str:
    return " ".join(f"{x:.5g}" for x in np.atleast_1d(v))


def _joint_kind(name: str) -> str:
    if name == "Hips":
        return "free"
    if name in WELDED:
        return "weld"
    return "hinge" if name in HINGE_AXES else "ball"


def _sole_box(name: str, skel: Skeleton, height: float, mass: float, ankle_h: float,
              cls: str) -> str:
    """A foot or toe box whose sole is flat on the floor when the foot stands at the skeleton's
    foot pitch: built in world axes of that standing pose, then expressed in the body frame."""
    pitch = skel.foot_pitch_rad
    side = name[-2:]
    foot_len = float(np.linalg.norm(skel.offsets_m[JOINT_INDEX["Toes" + side]]))
    half_w = 0.045 * height / 1.7
    if name.startswith("Foot"):
        heel = 0.06 * height / 1.7
        front = foot_len * np.cos(pitch)
        half = np.array([(front + heel) / 2, half_w, ankle_h / 2])
        centre_w = np.array([(front - heel) / 2, 0.0, -ankle_h / 2])
    else:
        toe_len = max(float(np.linalg.norm(skel.end_offsets_m[JOINT_INDEX[name]])), 0.03)
        toe_h = max(ankle_h - foot_len * np.sin(pitch), 0.01)  # toe joint above the floor
        half = np.array([toe_len / 2, half_w, toe_h / 2])
        centre_w = np.array([toe_len / 2, 0.0, -toe_h / 2])
    # standing, the body frame is pitched by R_y(pitch); undo it for the box
    c, s_ = np.cos(pitch), np.sin(pitch)
    centre = np.array([c * centre_w[0] - s_ * centre_w[2], centre_w[1],
                       s_ * centre_w[0] + c * centre_w[2]])
    quat = np.array([np.cos(-pitch / 2), 0.0, np.sin(-pitch / 2), 0.0])
    return (f'<geom name="{name}" type="box" size="{_f(half)}" pos="{_f(centre)}" '
            f'quat="{_f(quat)}" mass="{mass:.4g}" {cls}/>')


def _geoms(name: str, skel: Skeleton, height: float, mass: float, ankle_h: float) -> list[str]:
    k = JOINT_INDEX[name]
    out = []
    cls = 'class="foot"' if name in FOOT_GEOMS else 'class="body"'
    if name.startswith(("Foot", "Toes")):
        return [_sole_box(name, skel, height, mass, ankle_h, cls)]
    radius = RADIUS_FRACTION[name] * height
    child = MAIN_CHILD[name]
    end = skel.offsets_m[JOINT_INDEX[child]] if child else skel.end_offsets_m[k]
    if name == "Hips":  # pelvis: across the hip joints
        a = skel.offsets_m[JOINT_INDEX["UpperLeg_L"]]
        b = skel.offsets_m[JOINT_INDEX["UpperLeg_R"]]
        return [f'<geom name="{name}" type="capsule" fromto="{_f(a)} {_f(b)}" '
                f'size="{radius:.4g}" mass="{mass:.4g}" {cls}/>']
    if np.linalg.norm(end) < 1e-4:
        return [f'<geom name="{name}" type="sphere" size="{radius:.4g}" mass="{mass:.4g}" {cls}/>']
    start = end * 0.0
    if name in ("Chest",):  # thorax: between the shoulders
        a = skel.offsets_m[JOINT_INDEX["Shoulder_L"]] * (1, 0.6, 1)
        b = skel.offsets_m[JOINT_INDEX["Shoulder_R"]] * (1, 0.6, 1)
        out.append(f'<geom name="{name}_thorax" type="capsule" fromto="{_f(a)} {_f(b)}" '
                   f'size="{radius:.4g}" mass="{mass * 0.5:.4g}" {cls}/>')
        mass *= 0.5
    # shorten so neighbouring capsules do not meet at the joint (no self-collision anyway)
    out.append(f'<geom name="{name}" type="capsule" fromto="{_f(start)} {_f(end)}" '
               f'size="{radius:.4g}" mass="{mass:.4g}" {cls}/>')
    return out


def _actuators(kinds: dict[str, str], config: HumanoidConfig) -> list[str]:
    """Position actuators (stable PD): three per ball joint (gears x, y, z), one per hinge."""
    out = []
    for name in JOINT_NAMES:
        kp = KP.get(name)
        if kp is None:
            continue
        lim = TORQUE_LIMIT[name]
        attrs = (f'kp="{kp}" kv="{kp * config.kd_ratio:.4g}" forcelimited="true" '
                 f'forcerange="{-lim} {lim}" ctrllimited="false"')
        if kinds[name] == "ball":
            for ax, gear in zip("xyz", ("1 0 0", "0 1 0", "0 0 1")):
                out.append(f'  <position name="{name}_{ax}" joint="{name}" gear="{gear}" '
                           f'{attrs}/>')
        else:
            out.append(f'  <position name="{name}" joint="{name}" {attrs}/>')
    return out


def build_humanoid(skeleton: Skeleton, config: HumanoidConfig = HumanoidConfig()) -> HumanoidModel:
    """Generate the MJCF humanoid of ``skeleton`` (its own bone lengths and height)."""
    height = skeleton.height_m()
    mass = config.mass_kg or float(np.clip(22.0 * height**2, 55.0, 80.0))
    ankle_h = skeleton.ankle_height_m()
    kinds = {n: _joint_kind(n) for n in JOINT_NAMES}
    children: dict[int, list[int]] = {i: [] for i in range(len(JOINT_NAMES))}
    for i, p in enumerate(PARENTS):
        if p >= 0:
            children[p].append(i)

    def body(i: int, depth: int) -> list[str]:
        name = JOINT_NAMES[i]
        ind = "  " * depth
        pos = skeleton.offsets_m[i]
        lines = [f'{ind}<body name="{name}" pos="{_f(pos)}">']
        kind = kinds[name]
        if kind == "free":
            lines.append(f'{ind}  <freejoint name="{name}"/>')
        elif kind == "ball":
            arm = f' armature="{config.ankle_armature}"' if name.startswith("Foot") else ""
            lines.append(f'{ind}  <joint name="{name}" type="ball" '
                         f'range="0 {np.radians(BALL_RANGE_DEG[name]):.4g}"{arm}/>')
        elif kind == "hinge":
            lo, hi = np.radians(HINGE_RANGE_DEG[name])
            lines.append(f'{ind}  <joint name="{name}" type="hinge" axis="{_f(HINGE_AXES[name])}" '
                         f'range="{lo:.4g} {hi:.4g}"/>')
        lines += [ind + "  " + g for g in _geoms(name, skeleton, height, mass * MASS_FRACTION[name],
                                                  ankle_h)]
        for c in children[i]:
            lines += body(c, depth + 1)
        lines.append(f"{ind}</body>")
        return lines

    actuators = _actuators(kinds, config)
    xml = "\n".join([
        '<mujoco model="physics_inbetween_humanoid">',
        '<compiler angle="radian" autolimits="true"/>',
        f'<option timestep="{1.0 / config.physics_hz:.8g}" integrator="implicitfast"/>',
        "<default>",
        f'  <joint armature="{config.armature}" damping="0.5" limited="true"/>',
        f'  <geom friction="{config.friction} 0.02 0.01" condim="3" solref="0.015 1"/>',
        '  <default class="body"><geom contype="0" conaffinity="1" rgba="0.8 0.6 0.4 1"/>'
        "</default>",
        '  <default class="foot"><geom contype="0" conaffinity="1" rgba="0.3 0.3 0.8 1"/>'
        "</default>",
        "</default>",
        "<worldbody>",
        '  <geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="0" '
        'rgba="0.9 0.9 0.9 1"/>',
        *body(0, 1),
        "</worldbody>",
        "<actuator>",
        *actuators,
        "</actuator>",
        "</mujoco>",
    ])  # fmt: skip
    return HumanoidModel(xml, skeleton, config, kinds, mass)
