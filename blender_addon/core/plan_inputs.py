"""What ``SamplingPlanner.plan`` takes for one clip, for the whole clip or a window of it.

The engine plans a whole clip from its first control step. A window from a later step plans
on from a state the body reached another way (under a policy, say): the same reference, PD
base, keys and guide, cut to the window, with the keys' and the guide's steps counted from its
start.
No bpy or torch here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .defaults import CONTROL_HZ
from .features import reference_qpos_qvel


@dataclass
class PlanInputs:
    base_ctrl: np.ndarray  # [steps, nu] the reference's PD targets at every step's end
    ref_qpos: np.ndarray  # [steps + 1, nq] the reference at every control step from 0
    ref_qvel: np.ndarray  # [steps + 1, nv]
    key_steps: np.ndarray  # [K] the control step ending on each key after the first
    key_joints: np.ndarray | None  # [K, J] the joints each key sets, None: all
    xfrc: np.ndarray | None  # [steps × substeps, nbody × 6] pushes per physics step
    substeps: int
    guide: object | None  # a ``PolicyGuide`` or None

    @property
    def steps(self) -> int:
        return len(self.base_ctrl)

    def window(self, start: int, length: int | None = None) -> dict:
        """``SamplingPlanner.plan``'s arguments (but the start state and seed) for the control
        steps ``start`` .. ``start + length`` (None: to the end)."""
        end = self.steps if length is None else min(self.steps, start + length)
        inside = (self.key_steps >= start) & (self.key_steps < end)
        sub = self.substeps
        return {"base_ctrl": self.base_ctrl[start:end],
                "ref_qpos": self.ref_qpos[start + 1:end + 1],
                "ref_qvel": self.ref_qvel[start + 1:end + 1],
                "key_steps": self.key_steps[inside] - start,
                "key_joints": None if self.key_joints is None else self.key_joints[inside],
                "xfrc": None if self.xfrc is None else self.xfrc[start * sub:end * sub],
                "guide": None if self.guide is None else self.guide.from_step(start)}


def plan_inputs(run, planner, xfrc: np.ndarray | None) -> PlanInputs:
    """The inputs of an engine run (``engine._Run``) for ``planner``; its guide observes what
    the guiding policy observes when it drives alone."""
    sim, steps = run.sim, run.steps
    root, rot = run.motion.sample(np.arange(steps + 1) / CONTROL_HZ)
    ref_qpos, ref_qvel = reference_qpos_qvel(sim.model, sim.layout, root, rot, CONTROL_HZ)
    key_steps = np.round(run.sim_keys.times_s[1:] * CONTROL_HZ).astype(int) - 1
    joint_set = run.sim_keys.joint_set
    key_joints = None if joint_set is None else np.asarray(joint_set[1:])
    guide = None
    policy = getattr(planner, "guide_policy", None)
    if policy is not None:
        from .planner_guide import PolicyGuide

        obs_keys = run.motion if policy.observation == "tracking" else run.sim_keys
        guide = PolicyGuide(policy, planner.model, planner.layout, obs_keys, run.base_ctrl)
    return PlanInputs(run.base_ctrl, ref_qpos, ref_qvel, key_steps, key_joints, xfrc,
                      sim.substeps, guide)
