"""The ScaDiver multiplicative imitation reward (Won et al. 2020), batched.

``r = exp(-40 e_pose) · exp(-1 e_vel) · exp(-5 e_ee) · exp(-2.5 e_root) · exp(-2.5 e_com)``,
each error computed as in ScaDiver's released code (see the field notes). It lives in the core
so training, evaluation and the add-on's bake report score motion the same way.
No bpy, mujoco or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .features import Features
from .rotations import axis_angle_from_quat, quat_conj, quat_mul, sum_last, wrap_angle
from .skeleton import JOINT_NAMES

# ScaDiver's joint weights; joints it leaves unnamed get 0.2; wrists (welded here) and toes (a
# hinge whose mocap velocity is mostly ground-contact noise: 20+ rad/s errors) 0.
JOINT_WEIGHT: dict[str, float] = {
    "Hips": 1.0, "UpperLeg_L": 0.5, "UpperLeg_R": 0.5, "LowerLeg_L": 0.3, "LowerLeg_R": 0.3,
    "Foot_L": 0.2, "Foot_R": 0.2, "Spine": 0.4, "Chest": 0.3, "Hand_L": 0.0, "Hand_R": 0.0,
    "Toes_L": 0.0, "Toes_R": 0.0,
}  # fmt: skip
WEIGHTS = np.array([JOINT_WEIGHT.get(n, 0.2) for n in JOINT_NAMES])


@dataclass(frozen=True)
class RewardKernels:
    pose: float = 40.0
    velocity: float = 1.0
    end_effector: float = 5.0
    root: float = 2.5
    com: float = 2.5


@dataclass(frozen=True)
class RewardTerms:
    """Per-character errors and the total, Shape [N] each."""

    pose: np.ndarray
    velocity: np.ndarray
    end_effector: np.ndarray
    root: np.ndarray
    com: np.ndarray
    total: np.ndarray


def imitation_reward(sim: Features, ref: Features, k: RewardKernels = RewardKernels()
                     ) -> RewardTerms:
    """Score simulated characters against the reference at the same instants (batched)."""
    w = WEIGHTS / WEIGHTS.sum()
    rot_err = axis_angle_from_quat(quat_mul(quat_conj(sim.local_quat_wxyz), ref.local_quat_wxyz))
    e_pose = (sum_last(rot_err**2) * w).sum(axis=-1)
    e_vel = (sum_last((sim.local_ang_vel - ref.local_ang_vel) ** 2) * w).sum(axis=-1)
    e_ee = np.mean(sum_last((sim.end_effectors_facing_m - ref.end_effectors_facing_m) ** 2),
                   axis=-1)
    dp = sum_last((sim.body_pos_m[:, 0] - ref.body_pos_m[:, 0]) ** 2)
    dth = sum_last(axis_angle_from_quat(quat_mul(quat_conj(sim.body_quat_wxyz[:, 0]),
                                                 ref.body_quat_wxyz[:, 0])) ** 2)
    dv = sum_last((sim.body_lin_vel[:, 0] - ref.body_lin_vel[:, 0]) ** 2)
    dw = sum_last((sim.body_ang_vel[:, 0] - ref.body_ang_vel[:, 0]) ** 2)
    e_root = dp + 0.1 * dth + 0.01 * dv + 0.001 * dw
    e_com = sum_last((sim.com_m - ref.com_m) ** 2) + 0.1 * sum_last(
        (sim.com_vel - ref.com_vel) ** 2)
    terms = RewardTerms(e_pose, e_vel, e_ee, e_root, e_com, np.zeros_like(e_pose))
    return replace(terms, total=product_reward(terms, k))


def product_reward(terms: RewardTerms, k: RewardKernels = RewardKernels()) -> np.ndarray:
    """``prod_i exp(-k_i e_i)`` of the errors in ``terms``: the reported figure with the default
    kernels; training may soften one (``env.velocity_kernel``) and still report this."""
    return np.exp(-(k.pose * terms.pose + k.velocity * terms.velocity
                    + k.end_effector * terms.end_effector + k.root * terms.root
                    + k.com * terms.com))


# Shares of the additive variant (DeepMimic's kind of sum; pose first, then balance terms).
ADDITIVE_SHARES = {"pose": 0.5, "velocity": 0.1, "end_effector": 0.15, "root": 0.15, "com": 0.1}


def additive_reward(terms: RewardTerms, k: RewardKernels = RewardKernels()) -> np.ndarray:
    """The same errors and kernels summed instead of multiplied: sum_i share_i exp(-k_i e_i).

    A training option, not the figure reported: the product is ~0 whenever any one term is bad
    (measured: 0.008 per step for a keys-only policy early in training), so a policy far from
    the reference gets almost no signal; the sum keeps partial credit for what it gets right.
    """
    return sum(share * np.exp(-getattr(k, name) * getattr(terms, name))
               for name, share in ADDITIVE_SHARES.items())


def heading_error_rad(sim_yaw: np.ndarray, ref_yaw: np.ndarray) -> np.ndarray:
    return np.abs(wrap_angle(sim_yaw - ref_yaw))
