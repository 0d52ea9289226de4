"""The one-step improvement label: candidates scored by the planner's cost, weighted by it."""

from __future__ import annotations

import numpy as np
from fixture_paths import BANDAI_10S

from blender_addon.core import improvement as improvement_module
from blender_addon.core.clip import load_bvh_clip
from blender_addon.core.defaults import default_humanoid
from blender_addon.core.engine import planner_inputs
from blender_addon.core.improvement import candidate_costs, improvement
from blender_addon.core.keyframes import keys_every
from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE, KinematicModel
from blender_addon.core.planner import PlannerConfig, SamplingPlanner
from blender_addon.core.reference import engine_reference


def _window():
    keys = keys_every(load_bvh_clip(BANDAI_10S).clip.cut(0, 61), 1.0)
    reference, _, _ = engine_reference(keys, "kinematic", KinematicModel(DEFAULT_KINEMATIC_FILE))
    planner = SamplingPlanner(default_humanoid(), PlannerConfig(threads=1))
    inputs = planner_inputs(keys, planner, default_humanoid(), reference)
    start = 12
    return planner, inputs.ref_qpos[start], inputs.ref_qvel[start], inputs.window(start, 15)


def test_candidates_are_scored_by_the_planners_cost_over_the_window():
    planner, qpos, qvel, window = _window()
    offsets = np.zeros((3, len(planner.sigma)))
    offsets[2] = 4.0 * planner.sigma  # four noise widths on every sampled joint at once
    cost = candidate_costs(planner, qpos, qvel, offsets, 3, **window)
    assert cost.shape == (3,) and np.all(np.isfinite(cost))
    assert cost[0] == cost[1]  # the same controls from the same state
    assert cost[2] > 2 * cost[0]


def test_the_improvement_leans_towards_the_cheaper_candidates(monkeypatch):
    planner, qpos, qvel, window = _window()
    target = np.where(planner.sigma > 0, 0.5 * planner.sigma, 0.0)

    def cost_to_target(planner, qpos0, qvel0, offsets, hold_steps, **_):
        return np.sum(((offsets - target) / np.maximum(planner.sigma, 1e-9)) ** 2, axis=1)

    monkeypatch.setattr(improvement_module, "candidate_costs", cost_to_target)
    step = improvement(planner, qpos, qvel, 256, seed=0, **window)
    sampled = planner.sigma > 0
    assert np.all(step[~sampled] == 0.0)
    assert np.corrcoef(step[sampled], target[sampled])[0, 1] > 0.5
    assert np.mean(step[sampled] > 0) > 0.8  # a weighted mean of 256 draws: most, not all
    monkeypatch.setattr(improvement_module, "candidate_costs",
                        lambda *a, **k: np.full(256, np.inf))
    assert np.all(improvement(planner, qpos, qvel, 256, seed=0, **window) == 0.0)


def test_the_improvement_is_fixed_by_its_seed():
    planner, qpos, qvel, window = _window()
    one = improvement(planner, qpos, qvel, 32, seed=0, **window)
    np.testing.assert_array_equal(one, improvement(planner, qpos, qvel, 32, seed=0, **window))
    assert not np.array_equal(one, improvement(planner, qpos, qvel, 32, seed=1, **window))
    assert np.abs(one).max() > 0
