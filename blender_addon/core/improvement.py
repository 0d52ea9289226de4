"""The one-step improvement of the planner's base at a state: a label a policy can learn.

From one state, candidate offsets (drawn with the planner's noise, the first none) are held
over the first segment. After that the base alone drives: the guide's PD targets (a policy's,
from each candidate's own state), or the reference's without one. Each candidate is scored by
the planner's cost over the window, and the offsets' mean weighted by softmin(cost / the costs'
standard deviation) is where the cost says to move the base's targets there. That is a
reward-weighted (MPPI-style) step, not a search. Two draws from one state agree far more on it
than on a search's choice (docs/training-log.md).
No bpy or torch here.
"""

from __future__ import annotations

import numpy as np

from .planner import _Runner, key_masks
from .planner_cost import reference_readings


def candidate_costs(planner, qpos0: np.ndarray, qvel0: np.ndarray, offsets: np.ndarray,
                    hold_steps: int, base_ctrl: np.ndarray, ref_qpos: np.ndarray,
                    ref_qvel: np.ndarray, key_steps, xfrc=None, key_joints=None,
                    guide=None) -> np.ndarray:
    """[N]: each row of ``offsets`` [N, nu] (rad) held over the first ``hold_steps`` control
    steps from the state, the base alone after, scored by the planner's cost summed over the
    window (``PlanInputs.window``'s arguments); inf where the simulation blew up."""
    from mujoco import rollout

    steps = len(base_ctrl)
    ref = reference_readings(planner.model, ref_qpos, ref_qvel)
    at_key, joints = key_masks(steps, key_steps, key_joints)
    runner = _Runner(planner, rollout, base_ctrl, ref, at_key, xfrc, joints, guide)
    try:
        ctrl = np.repeat(runner._base(0, steps)[None], len(offsets), axis=0)
        ctrl[:, :hold_steps * planner.substeps] += offsets[:, None]
        start = np.repeat(planner.start_state(qpos0, qvel0)[None], len(offsets), axis=0)
        _, state, sim = runner.simulate(start, ctrl, 0)
        bad = runner._blew_up(state, start[:, 0])
    finally:
        runner.close()
    return np.where(bad, np.inf, planner.cost(sim, ref, at_key, joints).sum(axis=1))


def improvement(planner, qpos0: np.ndarray, qvel0: np.ndarray, candidates: int, seed: int,
                **window) -> np.ndarray:
    """[nu] rad: the cost-weighted mean of ``candidates`` offsets held over the planner's
    segment from the state (0 where every candidate blew up)."""
    rng = np.random.default_rng(seed)
    offsets = rng.standard_normal((candidates, len(planner.sigma))) * planner.sigma
    offsets[0] = 0.0
    cost = candidate_costs(planner, qpos0, qvel0, offsets, planner.config.segment_steps,
                           **window)
    ok = np.isfinite(cost)
    if not ok.any():
        return np.zeros(len(planner.sigma))
    c = cost[ok]
    weight = np.exp(-(c - c.min()) / (c.std() + 1e-9))
    return (weight / weight.sum()) @ offsets[ok]
