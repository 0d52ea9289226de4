"""What the sampling planner scores: a sensor-equipped copy of the humanoid and its cost.

The planner rolls thousands of candidates out with ``mujoco.rollout``, which returns states and
sensor values, so everything its cost reads (end effectors, head, centre of mass and its
velocity, non-foot contact with the floor) is a MuJoCo sensor. The sensors change nothing in
the dynamics: the planner's model simulates exactly what ``BatchSim`` simulates. The reference
goes through the same sensors (``reference_readings``), so a reference scored against itself
costs zero. Sensor values are those of the state at the start of the last physics substep
(MuJoCo computes sensors before it integrates): 1/240 s behind the state they are paired with.
No bpy or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .humanoid import FOOT_GEOMS, HumanoidModel
from .kinematics import QposLayout
from .reward import JOINT_WEIGHT
from .rotations import heading_angle, quat_rotate, wrap_angle
from .skeleton import JOINT_NAMES

COST_EE = ("Hand_L", "Hand_R", "Foot_L", "Foot_R")


@dataclass(frozen=True)
class CostWeights:
    """Weights of the per-control-step cost (errors in rad and m, velocities per second)."""

    pose: float = 5.0
    """× Σ_j w_j θ_j² over the joints (ScaDiver's joint weights)."""
    root_rot: float = 5.0
    """× θ² of the pelvis orientation."""
    ee_height: float = 20.0
    """× Σ Δz² of wrists and ankles."""
    balance: float = 100.0
    """× Σ |Δ(end effector − COM)_xy|²: where the feet are under the body."""
    com: float = 50.0
    """× (|ΔCOM|² + 0.1 |ΔCOM velocity|²)."""
    upright: float = 10.0
    """× (|Δ pelvis up|² + 4 Δ head height²)."""
    root_world: float = 50.0
    """× (|Δ root xy|² + 0.1 |Δ root xy velocity|²): without it the root drifts behind."""
    heading: float = 0.0
    """× (yaw error of the pelvis)²: heading errors turn into sideways drift."""
    fall: float = 1000.0
    """Per control step spent fallen."""
    key_root: float = 300.0
    """× |Δ root|² at a key's time: aim at the keys, not only the reference (3000 pulled the
    kept states towards the key harder than they could stay balanced: falls)."""
    key_pose: float = 20.0
    """× Σ_j w_j θ_j² at a key's time."""


@dataclass(frozen=True)
class SensorLayout:
    """Where each quantity sits in ``sensordata``."""

    ee: slice  # 4 × 3 world positions
    head: slice  # 3
    com: slice  # 3
    com_vel: slice  # 3
    contact: slice  # one "found" count per non-foot body
    bodies: slice  # 3 world coordinates per skeleton joint's body, in ``JOINT_NAMES`` order


def _non_foot_bodies() -> list[str]:
    return [n for n in JOINT_NAMES if n not in FOOT_GEOMS]


def planner_xml(humanoid: HumanoidModel) -> tuple[str, SensorLayout]:
    """The humanoid's MJCF with the planner's sensors appended (dynamics unchanged)."""
    lines = [f'  <framepos objtype="xbody" objname="{n}"/>' for n in (*COST_EE, "Head")]
    lines += ['  <subtreecom body="Hips"/>', '  <subtreelinvel body="Hips"/>']
    lines += [f'  <contact body1="{n}" geom2="floor" data="found" num="1"/>'
              for n in _non_foot_bodies()]
    lines += [f'  <framepos objtype="xbody" objname="{n}"/>' for n in JOINT_NAMES]
    xml = humanoid.xml.replace("</mujoco>", "<sensor>\n" + "\n".join(lines)
                               + "\n</sensor>\n</mujoco>")
    n_ee = 3 * len(COST_EE)
    n_contact = n_ee + 9 + len(_non_foot_bodies())
    layout = SensorLayout(slice(0, n_ee), slice(n_ee, n_ee + 3), slice(n_ee + 3, n_ee + 6),
                          slice(n_ee + 6, n_ee + 9), slice(n_ee + 9, n_contact),
                          slice(n_contact, n_contact + 3 * len(JOINT_NAMES)))
    return xml, layout


@dataclass(frozen=True)
class Readings:
    """What the cost compares, batched: Shape [..., ...] with the leading axes of the states."""

    qpos: np.ndarray  # [..., nq]
    qvel: np.ndarray  # [..., nv]
    sensors: np.ndarray  # [..., nsensordata]


def reference_readings(model, qpos: np.ndarray, qvel: np.ndarray) -> Readings:
    """The planner model's sensor values at reference states qpos [T, nq], qvel [T, nv]."""
    import mujoco

    d = mujoco.MjData(model)
    out = np.empty((len(qpos), model.nsensordata))
    for t in range(len(qpos)):
        d.qpos[:] = qpos[t]
        d.qvel[:] = qvel[t]
        mujoco.mj_forward(model, d)
        out[t] = d.sensordata
    return Readings(qpos, qvel, out)


def jerk_cost(tail: np.ndarray, bodies: np.ndarray, weight: float, scale_m_s3: float,
              fps: float = 30.0) -> np.ndarray:
    """[n, L]: ``weight`` × the mean over joints of (|third difference| / ``scale_m_s3``)² at
    each of the L new control steps; ``tail`` [n, 3, 3J] the three steps before (NaN where
    there is no history: no cost), ``bodies`` [n, L, 3J] the new steps' joint positions."""
    seq = np.concatenate([tail, bodies], axis=1)
    d3 = np.diff(seq, n=3, axis=1)[:, -bodies.shape[1]:] * fps**3
    d3 = d3.reshape(d3.shape[:2] + (-1, 3))
    cost = weight * np.mean(np.sum(d3**2, axis=-1), axis=-1) / scale_m_s3**2
    return np.nan_to_num(cost, nan=0.0)


def rms_jerk_m_s3(bodies: np.ndarray, fps: float = 30.0) -> float:
    """Root mean square over steps and joints of the joints' jerk; ``bodies`` [T, 3J]."""
    if len(bodies) < 4:
        return 0.0
    return float(np.sqrt(jerk_cost(bodies[None, :3], bodies[None, 3:], 1.0, 1.0, fps).mean()))


class StepCost:
    """Cost of simulated states against the reference at the same control steps."""

    def __init__(self, layout: QposLayout, sensors: SensorLayout, rest_hips_m: float,
                 weights: CostWeights = CostWeights(), min_hips_fraction: float = 0.45):
        self.w = weights
        self.s = sensors
        g = layout.gather
        self.ball_qpos, self.hinge_adr = g.ball_qpos, g.hinge_qpos
        self.ball_j, self.hinge_j = g.ball_joints, g.hinge_joints
        self.ball_w = np.array([JOINT_WEIGHT.get(JOINT_NAMES[j], 0.2) for j in g.ball_joints])
        self.hinge_w = np.array([JOINT_WEIGHT.get(JOINT_NAMES[j], 0.2) for j in g.hinge_joints])
        self.root_adr = layout.qpos_adr["Hips"]
        self.root_vel_adr = layout.qvel_adr["Hips"]
        self.min_hips_m = min_hips_fraction * rest_hips_m
        self.min_head_m = 0.5 * rest_hips_m

    def pose_error(self, sim: Readings, ref: Readings, joints: np.ndarray | None = None
                   ) -> np.ndarray:
        """Σ_j w_j θ_j² of the joint rotations (not the root); ``joints`` [..., J] bool: only
        those (a partial key's)."""
        qs = sim.qpos[..., self.ball_qpos]
        qr = ref.qpos[..., self.ball_qpos]
        dot = np.clip(np.abs(np.sum(qs * qr, axis=-1)), 0.0, 1.0)
        ball = (2.0 * np.arccos(dot)) ** 2
        hinge = (sim.qpos[..., self.hinge_adr] - ref.qpos[..., self.hinge_adr]) ** 2
        if joints is None:
            return ball @ self.ball_w + hinge @ self.hinge_w
        return (np.sum(ball * self.ball_w * joints[..., self.ball_j], axis=-1)
                + np.sum(hinge * self.hinge_w * joints[..., self.hinge_j], axis=-1))

    def fallen(self, sim: Readings) -> np.ndarray:
        """Bool [...]: a non-foot body touches the floor, or hips or head are too low."""
        s = self.s
        touching = np.any(sim.sensors[..., s.contact] > 0, axis=-1)
        hips_z = sim.qpos[..., self.root_adr + 2]
        head_z = sim.sensors[..., s.head][..., 2]
        return touching | (hips_z < self.min_hips_m) | (head_z < self.min_head_m)

    def terms(self, sim: Readings, ref: Readings) -> dict[str, np.ndarray]:
        """Each weighted term of the per-step cost (without the key-time terms), [...]."""
        w, s, r = self.w, self.s, self.root_adr
        qs, qr = sim.qpos[..., r + 3:r + 7], ref.qpos[..., r + 3:r + 7]
        root_dot = np.clip(np.abs(np.sum(qs * qr, axis=-1)), 0.0, 1.0)
        ee_s = sim.sensors[..., s.ee].reshape(sim.sensors.shape[:-1] + (len(COST_EE), 3))
        ee_r = ref.sensors[..., s.ee].reshape(ref.sensors.shape[:-1] + (len(COST_EE), 3))
        com_s, com_r = sim.sensors[..., s.com], ref.sensors[..., s.com]
        rel = (ee_s - com_s[..., None, :])[..., :2] - (ee_r - com_r[..., None, :])[..., :2]
        z = np.array([0.0, 0.0, 1.0])
        up = np.sum((quat_rotate(qs, z) - quat_rotate(qr, z)) ** 2, axis=-1)
        head = (sim.sensors[..., s.head][..., 2] - ref.sensors[..., s.head][..., 2]) ** 2
        v = self.root_vel_adr
        return {
            "pose": w.pose * self.pose_error(sim, ref),
            "root_rot": w.root_rot * (2.0 * np.arccos(root_dot)) ** 2,
            "ee_height": w.ee_height * np.sum((ee_s[..., 2] - ee_r[..., 2]) ** 2, axis=-1),
            "balance": w.balance * np.sum(rel**2, axis=(-1, -2)),
            "com": w.com * (np.sum((com_s - com_r) ** 2, axis=-1) + 0.1 * np.sum(
                (sim.sensors[..., s.com_vel] - ref.sensors[..., s.com_vel]) ** 2, axis=-1)),
            "upright": w.upright * (up + 4.0 * head),
            "root_world": w.root_world * (
                np.sum((sim.qpos[..., r:r + 2] - ref.qpos[..., r:r + 2]) ** 2, axis=-1)
                + 0.1 * np.sum((sim.qvel[..., v:v + 2] - ref.qvel[..., v:v + 2]) ** 2, axis=-1)),
            "heading": w.heading * wrap_angle(heading_angle(qs) - heading_angle(qr)) ** 2,
            "fall": w.fall * self.fallen(sim),
        }

    def __call__(self, sim: Readings, ref: Readings, at_key: np.ndarray,
                 key_joints: np.ndarray | None = None) -> np.ndarray:
        """Cost [...] of ``sim`` against ``ref`` (broadcast over leading axes); ``at_key`` bool,
        broadcastable: which control steps fall on a key; ``key_joints`` [..., J] bool or None:
        the joints each key sets (a partial key's root counts when it sets the hips)."""
        r, w = self.root_adr, self.w
        cost = sum(self.terms(sim, ref).values())
        key_root = np.sum((sim.qpos[..., r:r + 3] - ref.qpos[..., r:r + 3]) ** 2, axis=-1)
        if key_joints is not None:
            key_root = key_root * key_joints[..., 0]
        return cost + at_key * (w.key_root * key_root
                                + w.key_pose * self.pose_error(sim, ref, key_joints))
