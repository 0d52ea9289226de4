"""A policy as the sampling planner's guide: its PD targets become the candidates' base.

The planner's unguided base is the reference's PD targets, the same for every candidate; it
has no feedback, so the samples must find every correction. A guide adds the policy's own
correction at every control step, computed from each candidate's own state (``residual``),
and the sampled offsets go on top. The policy observes what it observes when it drives the
body alone (the keys, or the dense reference for a tracking policy), so any exported policy
that fits this build can guide.
No bpy or torch here.
"""

from __future__ import annotations

import numpy as np

from .defaults import CONTROL_HZ
from .features import features_from_datas, joint_body_ids
from .motion import Motion
from .observation import observe


class PolicyGuide:
    """``residual(states, step)``: the policy's PD targets minus the planner's base, [B, nu]."""

    def __init__(self, policy, model, layout, obs_keys: Motion, base_ctrl: np.ndarray):
        import mujoco

        self._mj, self.model, self.layout = mujoco, model, layout
        self.policy, self.obs_keys, self.base = policy, obs_keys, base_ctrl
        self.body_ids = joint_body_ids(model)
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.datas: list = []
        self.evaluations = 0
        self.step0 = 0  # the clip's control step of the plan's first step

    def from_step(self, step0: int) -> PolicyGuide:
        """The same guide for a plan that starts at the clip's control step ``step0``."""
        import copy

        out = copy.copy(self)
        out.step0 = self.step0 + int(step0)
        return out

    def _datas(self, n: int) -> list:
        while len(self.datas) < n:
            self.datas.append(self._mj.MjData(self.model))
        return self.datas[:n]

    def observation(self, states: np.ndarray, step: int) -> np.ndarray:
        """[B, obs]: what the policy observes at the plan's control step ``step`` in each of
        ``states`` [B, nstate] (full physics states, as ``mujoco.rollout`` takes them)."""
        mj = self._mj
        datas = self._datas(len(states))
        for d, s in zip(datas, states):
            mj.mj_setState(self.model, d, s, self.spec)
            # the observation reads only kinematics and com velocities: no collision or solve
            mj.mj_kinematics(self.model, d)
            mj.mj_comPos(self.model, d)
            mj.mj_comVel(self.model, d)
        feats = features_from_datas(self.model, datas, self.layout, self.body_ids)
        return observe(feats, self.obs_keys, np.full(len(states), (step + self.step0) / CONTROL_HZ))

    def residual(self, states: np.ndarray, step: int) -> np.ndarray:
        """The policy's correction at the plan's control step ``step`` from each of ``states``."""
        obs = self.observation(states, step)
        step = step + self.step0
        base = np.broadcast_to(self.base[step], (len(states), self.base.shape[1]))
        self.evaluations += len(states)
        return self.policy.act(obs, base) - base
