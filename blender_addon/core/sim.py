"""N independent humanoids stepped together: stable-PD control, pushes, falls and blow-ups.

Characters are stepped on a thread pool (MuJoCo releases the GIL inside ``mj_step``), one
chunk of characters per thread, ``substeps`` physics steps per control step. Pushes are forces
held in ``xfrc_applied`` on a named body. The assist (``core.assist``) is recomputed at every
physics substep: held over a 33 ms control step, its damping on the light pelvis rang
(pelvis yaw rate flipping between ±10 rad/s from one control step to the next). A blow-up
(non-finite state, absurd speeds, MuJoCo's bad-acceleration warning) raises
:class:`SimulationBlowUp` instead of producing garbage.
No bpy or torch here.
"""

from __future__ import annotations

import logging
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .assist import assist_wrench
from .errors import UserError
from .humanoid import FOOT_GEOMS, HINGE_AXES, HumanoidModel
from .kinematics import QposLayout, hinge_angle
from .rotations import axis_angle_from_quat, quat_normalize
from .skeleton import JOINT_INDEX, JOINT_NAMES

MAX_SPEED = 200.0  # rad/s or m/s: any dof faster than this is a blow-up, not motion
_LOG = logging.getLogger("physics_inbetween.mujoco")


def quiet_mujoco_log() -> None:
    """Send MuJoCo's warnings to Python logging: its default handler appends them to
    MUJOCO_LOG.TXT in the user's working folder. Blow-ups are caught by the checks here."""
    import mujoco

    mujoco.set_mju_user_warning(_LOG.warning)


class SimulationBlowUp(RuntimeError):
    """The physics diverged; the message names the character and the time."""


@dataclass(frozen=True)
class Push:
    """A force (N, world frame) on one body from ``start_s`` for ``duration_s``."""

    body: str
    start_s: float
    duration_s: float
    direction: tuple[float, float, float]
    magnitude_n: float

    def force_n(self) -> np.ndarray:
        d = np.asarray(self.direction, dtype=np.float64)
        n = np.linalg.norm(d)
        if not np.isfinite(n) or n < 1e-9:
            raise UserError(f"push on {self.body}: direction {self.direction} has no length")
        return d / n * self.magnitude_n

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.start_s + self.duration_s


def push_seed(random_seed: int, seed: int) -> int:
    """The random pushes' seed from their own and the run's, independent streams."""
    return int(np.random.SeedSequence([random_seed, seed]).generate_state(1)[0])


def random_pushes(seed: int, duration_s: float, interval_s: tuple[float, float] = (2.0, 4.0),
                  magnitude_n: tuple[float, float] = (150.0, 300.0), push_s: float = 0.2,
                  body: str = "Chest", start_s: float = 1.0) -> list[Push]:
    """A random schedule: horizontal pushes every ``interval_s`` seconds (uniform range)."""
    rng = np.random.default_rng(seed)
    pushes, t = [], start_s + rng.uniform(*interval_s) * 0.5
    while t + push_s < duration_s:
        ang = rng.uniform(-np.pi, np.pi)
        pushes.append(Push(body, float(t), push_s, (float(np.cos(ang)), float(np.sin(ang)), 0.0),
                           float(rng.uniform(*magnitude_n))))
        t += rng.uniform(*interval_s)
    return pushes


@dataclass(frozen=True)
class ActuatorLayout:
    """Which actuators drive which canonical joint: balls take an axis-angle target (3
    actuators, gears x, y, z), hinges an angle."""

    joints: tuple[str, ...]
    first: tuple[int, ...]
    nu: int

    @staticmethod
    def of(humanoid: HumanoidModel) -> ActuatorLayout:
        names, first, i = [], [], 0
        for name in JOINT_NAMES:
            kind = humanoid.joint_kind[name]
            if kind in ("ball", "hinge"):
                names.append(name)
                first.append(i)
                i += 3 if kind == "ball" else 1
        return ActuatorLayout(tuple(names), tuple(first), i)

    @cached_property
    def _balls(self) -> tuple[np.ndarray, np.ndarray]:
        """The ball joints' indices in the pose and their actuators' columns, in order."""
        pairs = [(JOINT_INDEX[n], a) for n, a in zip(self.joints, self.first)
                 if n not in HINGE_AXES]
        return (np.array([k for k, _ in pairs]),
                np.array([a + i for _, a in pairs for i in range(3)]))

    def ctrl_from_pose(self, local_quat_wxyz: np.ndarray) -> np.ndarray:
        """PD targets [..., nu] from canonical local rotations [..., J, 4]. Every ball joint in
        one call: the training loop converts 64 characters' poses three times per step."""
        q = quat_normalize(local_quat_wxyz)
        out = np.zeros(q.shape[:-2] + (self.nu,))
        joints, columns = self._balls
        out[..., columns] = axis_angle_from_quat(q[..., joints, :]).reshape(q.shape[:-2] + (-1,))
        for name, a in zip(self.joints, self.first):
            if name in HINGE_AXES:
                out[..., a] = hinge_angle(q[..., JOINT_INDEX[name], :], HINGE_AXES[name])
        return out


def lead_targets(ctrl_now: np.ndarray, ctrl_prev: np.ndarray, ctrl_next: np.ndarray,
                 dt_s: float, lead_s: float) -> np.ndarray:
    """PD targets ``ctrl_now`` led by ``lead_s`` seconds of the base motion's velocity (central
    difference of its targets ``dt_s`` before and after). With ``lead_s`` = kd/kp the position
    actuators' ``kp(target - q) - kd q̇`` becomes ``kp(q̂ - q) + kd(q̂̇ - q̇)``: the damping pulls
    towards the motion's velocity instead of towards rest (which stopped the legs mid-swing)."""
    if lead_s == 0.0:
        return ctrl_now
    return ctrl_now + lead_s * (ctrl_next - ctrl_prev) / (2.0 * dt_s)


class BatchSim:
    """``n`` characters of one humanoid, stepped at ``control_hz`` on ``threads`` threads."""

    def __init__(self, humanoid: HumanoidModel, n: int, control_hz: int = 30,
                 threads: int | None = None):
        import mujoco

        quiet_mujoco_log()
        self._mj = mujoco
        self.humanoid = humanoid
        self.model = humanoid.compile()
        self.n = n
        self.physics_hz = humanoid.config.physics_hz
        if self.physics_hz % control_hz:
            raise ValueError(f"physics rate {self.physics_hz} Hz is not a multiple of the "
                             f"control rate {control_hz} Hz")
        self.control_hz = control_hz
        self.substeps = self.physics_hz // control_hz
        self.dt_control_s = 1.0 / control_hz
        self.datas = [mujoco.MjData(self.model) for _ in range(n)]
        self.layout = QposLayout.of(humanoid, self.model)
        self.actuators = ActuatorLayout.of(humanoid)
        self.time_s = np.zeros(n)
        self.threads = max(1, min(threads or os.cpu_count() or 1, n))
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self._chunks = np.array_split(np.arange(n), self.threads)
        geom_body = self.model.geom_bodyid
        foot_bodies = {mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, b)
                       for b in FOOT_GEOMS}
        self._non_foot_geom = np.array([b not in foot_bodies and b != 0 for b in geom_body])
        self.body_id = {name: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
                        for name in JOINT_NAMES}
        self.pushes: list[list[Push]] = [[] for _ in range(n)]
        self._bad = np.zeros(n, dtype=bool)
        # the assist: level per character (0: off) and its target for the coming step (world
        # frame: root position, rotation wxyz, linear velocity); the mean force it applied
        self.assist_level = np.zeros(n)
        self.assist_target = np.zeros((n, 10))
        self.assist_force_n = np.zeros(n)
        self._external = np.zeros(n, dtype=bool)  # xfrc_applied holds something to clear
        self._bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self.body_ids = np.array([self.body_id[name] for name in JOINT_NAMES])
        self.mass_kg = float(self.model.body_subtreemass[self.body_id["Hips"]])

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __del__(self):
        self.close()

    # -- state -----------------------------------------------------------------------------
    def hips_state(self, i: int) -> tuple[np.ndarray, ...]:
        """Character i's pelvis: world position, quaternion (wxyz), linear and angular
        velocity (world frame), what the assist's PD reads."""
        d, hips = self.datas[i], self.body_id["Hips"]
        vel = np.zeros(6)  # [angular, linear]
        self._mj.mj_objectVelocity(self.model, d, self._mj.mjtObj.mjOBJ_XBODY, hips, vel, 0)
        return d.xpos[hips], d.xquat[hips], vel[3:], vel[:3]

    def reset(self, i: int, qpos: np.ndarray, qvel: np.ndarray | None = None,
              time_s: float = 0.0) -> None:
        d = self.datas[i]
        self._mj.mj_resetData(self.model, d)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0 if qvel is None else qvel
        self.time_s[i] = time_s
        self._mj.mj_forward(self.model, d)

    def qpos(self) -> np.ndarray:
        return np.stack([d.qpos for d in self.datas])

    def qvel(self) -> np.ndarray:
        return np.stack([d.qvel for d in self.datas])

    def body_pos_m(self) -> np.ndarray:
        """Shape [n, J, 3]: world positions of the canonical joints' bodies."""
        ids = [self.body_id[name] for name in JOINT_NAMES]
        return np.stack([d.xpos[ids] for d in self.datas])

    def body_quat_wxyz(self) -> np.ndarray:
        ids = [self.body_id[name] for name in JOINT_NAMES]
        return np.stack([d.xquat[ids] for d in self.datas])

    # -- stepping --------------------------------------------------------------------------
    def set_assist(self, ids: np.ndarray, level: np.ndarray, ref_pos_m: np.ndarray,
                   ref_quat_wxyz: np.ndarray, ref_lin_vel: np.ndarray) -> None:
        """The assist of characters ``ids`` for the next step: level [k] in [0, 1] and the
        pelvis target, world frame: position [k, 3], rotation [k, 4], velocity [k, 3]."""
        self.assist_level[ids] = level
        self.assist_target[ids] = np.concatenate([ref_pos_m, ref_quat_wxyz, ref_lin_vel], -1)

    def _apply_pushes(self, i: int, t_s: float) -> None:
        d = self.datas[i]
        d.xfrc_applied[:] = 0.0
        for p in self.pushes[i]:
            if p.active(t_s + 1e-9):
                d.xfrc_applied[self.body_id[p.body], :3] += p.force_n()

    def _step_assisted(self, i: int) -> None:
        """One control step of character i with the assist's wrench updated every substep."""
        mj, d, hips = self._mj, self.datas[i], self.body_id["Hips"]
        pushed = d.xfrc_applied[hips].copy()  # a push on the pelvis adds to the assist
        target = self.assist_target[i]
        force = 0.0
        for _ in range(self.substeps):
            w = assist_wrench(self.assist_level[i], self.mass_kg, *self.hips_state(i),
                              target[:3], target[3:7], target[7:])
            d.xfrc_applied[hips] = pushed + w
            mj.mj_step(self.model, d, 1)
            force += float(np.linalg.norm(w[:3]))
        self.assist_force_n[i] = force / self.substeps

    def _step_chunk(self, idx: np.ndarray, ctrl: np.ndarray) -> None:
        mj, m, nstep = self._mj, self.model, self.substeps
        for i in idx:
            d = self.datas[i]
            d.ctrl[:] = ctrl[i]
            assisted = self.assist_level[i] > 0.0
            if self.pushes[i] or assisted or self._external[i]:
                # pushes act at control-step resolution (33 ms at 30 Hz)
                self._apply_pushes(i, self.time_s[i])
                self._external[i] = bool(self.pushes[i]) or assisted
            if assisted:
                self._step_assisted(i)
            else:
                self.assist_force_n[i] = 0.0
                mj.mj_step(m, d, nstep)
            self._bad[i] = self._diverged(d)

    def _diverged(self, d) -> bool:
        return bool(d.warning[self._bad_qacc].number > 0 or not np.isfinite(d.qpos).all()
                    or not (np.abs(d.qvel) <= MAX_SPEED).all())

    def step(self, ctrl: np.ndarray) -> None:
        """One control step for every character; ``ctrl`` Shape [n, nu] (PD targets)."""
        ctrl = np.asarray(ctrl, dtype=np.float64)
        if ctrl.shape != (self.n, self.actuators.nu):
            raise ValueError(f"ctrl has shape {ctrl.shape}, expected {(self.n, self.actuators.nu)}")
        if not np.all(np.isfinite(ctrl)):
            bad = int(np.nonzero(~np.isfinite(ctrl).all(axis=1))[0][0])
            raise SimulationBlowUp(f"character {bad}: the controller gave non-finite PD targets "
                                   f"at t = {self.time_s[bad]:.3f} s")
        if self._pool is None:
            self._step_chunk(np.arange(self.n), ctrl)
        else:
            list(self._pool.map(lambda c: self._step_chunk(c, ctrl), self._chunks))
        self.time_s += self.dt_control_s
        self.check_blowup()

    def check_blowup(self) -> None:
        """Raise for the first character whose state diverged in the last step (the workers
        test each character right after stepping it, in parallel)."""
        for i in np.nonzero(self._bad)[0]:
            d = self.datas[i]
            speed = float(np.max(np.abs(d.qvel)))
            raise SimulationBlowUp(
                f"character {i}: the simulation blew up at t = {self.time_s[i]:.3f} s "
                f"(max joint speed {speed:.3g}); nothing was written")

    def fallen(self, min_hips_m: float, min_head_m: float) -> np.ndarray:
        """Shape [n] bool: a non-foot body touches the floor, or hips/head are too low."""
        hips, head = self.body_id["Hips"], self.body_id["Head"]
        out = np.zeros(self.n, dtype=bool)
        # every standing character's contacts in one lookup (per-character lookups were most
        # of this check's time in training)
        owners, geoms = [], []
        for i, d in enumerate(self.datas):
            if d.xpos[hips, 2] < min_hips_m or d.xpos[head, 2] < min_head_m:
                out[i] = True
            elif d.ncon:
                owners.append(i)
                geoms.append(d.contact.geom)
        if geoms:
            starts = np.cumsum([0] + [len(g) for g in geoms[:-1]])
            hit = self._non_foot_geom[np.concatenate(geoms)].any(axis=1)
            out[owners] = np.logical_or.reduceat(hit, starts)
        return out
