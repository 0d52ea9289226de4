"""The training environment agrees with the engine, reports time-outs, restores exactly; the
actor's encoder reads only the keyframe part of the observation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from trainer_helpers import tiny_config

from blender_addon.core.engine import run_inbetween
from blender_addon.core.motion import Motion
from blender_addon.core.observation import OBS_DIM, build_observation
from blender_addon.core.reward import additive_reward, imitation_reward
from blender_addon.core.rotations import quat_normalize
from blender_addon.core.sim import lead_targets
from blender_addon.core.skeleton import JOINT_NAMES
from trainer.config import load_config
from trainer.runner import make_env


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    path = tiny_config(tmp_path_factory.mktemp("env") / "tiny.toml",
                       env={"num_envs": 6, "threads": 1, "key_interval_s": [0.5, 1.5]})
    return load_config(path)


def _engine_keys(env, i: int) -> Motion:
    """The keys the engine would get for env i's episode: every K frames from its start."""
    b, f0, K = env.bank, int(env.f0[i]), int(env.K[i])
    last = int(b.start[env.clip[i]] + b.length[env.clip[i]] - 1)
    frames = np.arange(f0, last + 1, K)
    return Motion((frames - f0) / 30.0, b.root_pos_m[frames],
                     quat_normalize(b.local_quat_wxyz[frames]), _skeleton())


def _humanoid():
    from blender_addon.core.defaults import default_humanoid

    return default_humanoid()


def _skeleton():
    return _humanoid().skeleton


def test_env_pd_base_and_observation_match_the_engine(cfg):
    env = make_env(cfg)
    assert len(set(env.K.tolist())) > 1  # intervals drawn per episode
    for s in (0, 1, int(env.K.min()) - 1, int(env.K.min()), int(env.K.min()) + 3):
        env.k[:] = s
        base = env.base_ctrl()
        obs = env._observations()["policy"].numpy()
        for i in range(env.num_envs):
            keys = _engine_keys(env, i)
            _, rot = keys.sample(np.array([(s + 1) / 30.0]))
            assert np.allclose(base[i], env.sim.actuators.ctrl_from_pose(rot)[0], atol=1e-9)
            cur, nxt, tta = keys.window(np.array([s / 30.0 + 1e-9]))
            feats = env.feats.take(np.array([i]))
            want = build_observation(feats, keys.root_pos_m[cur], keys.local_quat_wxyz[cur],
                                     keys.root_pos_m[nxt], keys.local_quat_wxyz[nxt], tta)
            assert np.allclose(obs[i], want[0], atol=1e-5)
    env.close()


class _BaseRecorder:
    """A controller that records the residual base the engine hands it (and follows it)."""

    name, observation, velocity_lead_s = "recorder", None, 0.1

    def __init__(self):
        self.bases = []

    def act(self, obs, base_ctrl):
        self.bases.append(base_ctrl[0].copy())
        return base_ctrl


def test_env_velocity_lead_matches_the_engines(cfg):
    env = make_env(replace(cfg, env=replace(cfg.env, velocity_lead_s=0.1)))
    plain = make_env(cfg)
    i = 0
    keys = _engine_keys(env, i)
    recorder = _BaseRecorder()
    *_, result = run_inbetween(keys, recorder, humanoid=_humanoid())
    K = int(env.K[i])
    for s in (0, 1, K - 1, K, K + 3):
        env.k[:] = s
        plain.f0[:], plain.K[:], plain.clip[:], plain.k[:] = env.f0, env.K, env.clip, s
        assert np.allclose(env.base_ctrl()[i], recorder.bases[s], atol=1e-9)
        assert not np.allclose(env.base_ctrl()[i], plain.base_ctrl()[i], atol=1e-3)
    env.close()
    plain.close()


def test_the_pd_base_carried_from_step_to_step_is_the_one_made_afresh(cfg):
    """The env keeps the keys' slerp targets of the last step (two of three are reused): across
    episode ends and starts, and after its episodes are set by hand, they are the ones made
    from the keys at that step."""
    env = make_env(replace(cfg, env=replace(cfg.env, velocity_lead_s=0.1)))
    rng = np.random.default_rng(3)
    starts = 0

    def afresh():
        return lead_targets(env._slerp_ctrl(env.k + 1), env._slerp_ctrl(env.k),
                            env._slerp_ctrl(env.k + 2), 1.0 / 30.0, 0.1)

    for step in range(90):
        # the same to rounding (numpy's vector loops round a batch's rows differently from a
        # part's); a stale target is off by 0.01-1 rad
        assert np.allclose(env.base_ctrl(), afresh(), rtol=0.0, atol=1e-12), step
        action = torch.from_numpy(rng.normal(0.0, 0.2, (env.num_envs, env.num_actions)))
        starts += int(env.step(action.float())[2].sum())
    assert starts > 0  # episodes ended and others began
    env.f0[:] = env.f0[::-1].copy()  # other episodes at the same step
    env.K[:] = env.K[::-1].copy()
    assert np.allclose(env.base_ctrl(), afresh(), rtol=0.0, atol=1e-12)
    env.close()


def test_velocity_lead_makes_the_zero_residual_pd_track_the_reference_better(cfg):
    """The PD's damping pulls towards the reference's velocity instead of rest: with no policy
    at all, the dense reference is tracked with a higher imitation reward over 10 steps."""
    means = {}
    for lead in (0.0, 0.1):
        env = make_env(replace(cfg, env=replace(
            cfg.env, observation="tracking", velocity_lead_s=lead, pushes=False,
            low_reward=-1.0, failure_weight=0.0)))
        rewards = [env.step(torch.zeros(env.num_envs, env.num_actions))[1].numpy()
                   for _ in range(10)]
        means[lead] = float(np.mean(rewards))
        env.close()
    assert means[0.1] > 1.3 * means[0.0], means


def test_env_assist_pulls_towards_the_engines_assist_target(cfg):
    """An assisted episode's assist target is the engine's: the keys' root interpolated at the
    step's start, with the velocity to the next step."""
    env = make_env(replace(cfg, env=replace(cfg.env, assist_fraction=1.0,
                                            assist_range=(0.3, 1.0))))
    assert np.all((env.assist >= 0.3) & (env.assist <= 1.0))
    for _ in range(3):
        env.step(torch.zeros(env.num_envs, env.num_actions))
    s = 4
    env.k[:] = s  # mid-interval for some episodes, at a key for others
    env._apply_assist()
    for i in range(env.num_envs):
        root, rot = _engine_keys(env, i).sample(np.array([s, s + 1]) / 30.0)
        want = np.concatenate([root[0], rot[0, 0], (root[1] - root[0]) * 30.0])
        assert env.sim.assist_level[i] == env.assist[i]
        assert np.allclose(env.sim.assist_target[i], want, atol=1e-9)
    env.close()


def test_assisted_episodes_fall_less_and_are_counted(cfg):
    falls = {}
    for fraction in (0.0, 1.0):
        env = make_env(replace(cfg, env=replace(
            cfg.env, assist_fraction=fraction, assist_range=(1.0, 1.0), pushes=False,
            low_reward=-1.0, num_envs=16)))
        for _ in range(90):
            env.step(torch.zeros(env.num_envs, env.num_actions))
        stats = env.take_stats()
        falls[fraction] = stats["falls"]
        assert stats["assisted_falls"] == (stats["falls"] if fraction else 0)
        assert stats["assisted"] == (stats["episodes"] if fraction else 0)
        env.close()
    assert falls[1.0] < 0.5 * falls[0.0], falls


def _ankle_velocity_error(cfg, humanoid) -> float:
    """RMS error (rad/s) of the ankles' angular velocity against the mocap over 5 control steps
    of zero-residual PD tracking from mocap starts (walking clips)."""
    env = make_env(replace(cfg, env=replace(
        cfg.env, observation="tracking", velocity_lead_s=0.1, pushes=False, low_reward=-1.0,
        num_envs=16)), humanoid=humanoid)
    ankles = [JOINT_NAMES.index("Foot_L"), JOINT_NAMES.index("Foot_R")]
    sq = []
    for _ in range(5):
        env.step(torch.zeros(env.num_envs, env.num_actions))
        ref = env.bank.features.take(env.f0 + env.k)
        sq.append(np.sum((env.feats.local_ang_vel - ref.local_ang_vel)[:, ankles] ** 2, -1))
    env.close()
    return float(np.sqrt(np.mean(sq)))


def test_the_ankles_do_not_chatter_on_the_floor(tmp_path):
    """The stiff ankles' armature: with the old 0.02 kg·m² the feet rang against the floor
    (several rad/s of ankle velocity error within 5 steps of a mocap start)."""
    from blender_addon.core.humanoid import HumanoidConfig, build_humanoid

    cfg_walks = load_config(tiny_config(tmp_path / "tiny.toml"))
    default = _humanoid()
    assert default.config.ankle_armature >= 0.1
    old = build_humanoid(default.skeleton, HumanoidConfig(ankle_armature=0.02))
    now_err, old_err = (_ankle_velocity_error(cfg_walks, h) for h in (default, old))
    assert now_err < 3.0 < old_err, (now_err, old_err)


def test_a_softer_velocity_kernel_changes_the_training_reward_not_the_reported_one(cfg):
    """Same seed, same motion: the reported imitation reward is identical, the training reward
    with k_vel = 0.1 is higher than with ScaDiver's 1 (which equals the reported figure)."""
    out = {}
    for k in (1.0, 0.1):
        env = make_env(replace(cfg, env=replace(cfg.env, velocity_kernel=k, pushes=False)))
        rewards = sum(float(env.step(torch.zeros(env.num_envs, env.num_actions))[1].sum())
                      for _ in range(5))
        out[k] = (rewards, env.take_stats()["imitation_sum"])
        env.close()
    assert out[1.0][1] == pytest.approx(out[0.1][1], rel=1e-9)
    assert out[1.0][0] == pytest.approx(out[1.0][1], rel=1e-5)
    assert out[0.1][0] > 1.2 * out[1.0][0], out


def test_a_kinematic_reference_is_observed_and_followed_while_the_reward_stays_the_mocap(cfg):
    mocap = make_env(cfg)
    learned = make_env(replace(cfg, env=replace(cfg.env, reference="kinematic",
                                                observation="tracking")))
    a, b = mocap.bank, learned.bank
    assert np.array_equal(a.qpos, b.qpos)  # starts
    assert np.array_equal(a.features.body_pos_m, b.features.body_pos_m)  # the reward's target
    keys = np.concatenate([s + np.arange(0, n, 30) for s, n in zip(a.start, a.length)])
    between = np.setdiff1d(np.arange(a.num_frames), keys)
    assert np.allclose(a.root_pos_m[keys], b.root_pos_m[keys], atol=1e-6)
    gap = np.linalg.norm(a.root_pos_m[between] - b.root_pos_m[between], axis=-1)
    assert 1e-4 < np.median(gap) < 0.1  # a different motion between keys, close to the mocap
    learned.k[:] = 3  # the PD base follows the learned motion (tracking: K = 1, no lead here)
    want = learned.sim.actuators.ctrl_from_pose(b.local_quat_wxyz[learned.f0 + 4])
    assert learned.cfg.velocity_lead_s == 0 and np.allclose(learned.base_ctrl(), want)
    mocap.close()
    learned.close()


def test_an_observed_motion_that_does_not_match_the_clips_is_refused():
    from trainer_helpers import WALK

    from blender_addon.core.defaults import default_humanoid
    from blender_addon.core.kinematics import QposLayout
    from trainer.data import ClipSet, load_clips
    from trainer.reference import ReferenceBank

    clips = load_clips(WALK.parent)
    short = ClipSet(clips.names, tuple(r[:-1] for r in clips.root_pos_m),
                    tuple(q[:-1] for q in clips.local_quat_wxyz))
    model = default_humanoid().compile()
    with pytest.raises(ValueError, match="same clips, frame for frame"):
        ReferenceBank.build(clips, model, QposLayout.of(default_humanoid(), model), short)


def test_reference_scores_one_against_itself(cfg):
    env = make_env(cfg)
    f = env.bank.features
    assert np.allclose(imitation_reward(f, f).total, 1.0)
    env.close()


def test_time_outs_are_reported_for_bootstrapping(cfg):
    env = make_env(replace(cfg, env=replace(cfg.env, observation="tracking")))
    env.end[:] = 2  # every episode's last key after two steps
    zero = torch.zeros(env.num_envs, env.num_actions)
    _, _, done, extras = env.step(zero)
    assert not done.any() and not extras["time_outs"].any()
    _, _, done, extras = env.step(zero)
    assert done.all() and extras["time_outs"].all()
    assert (env.k == 0).all()  # reset to new episodes
    env.close()


def test_env_state_restores_episodes_exactly(cfg):
    torch.manual_seed(0)
    actions = [0.05 * torch.randn(cfg.env.num_envs, 42) for _ in range(8)]
    a = make_env(cfg)
    for act in actions[:4]:
        a.step(act)
    state = a.state_dict()
    want = [a.step(act) for act in actions[4:]]
    b = make_env(replace(cfg, run=replace(cfg.run, seed=99)))
    assert b.load_state_dict(state)
    for act, (obs_a, rew_a, done_a, _) in zip(actions[4:], want):
        obs_b, rew_b, done_b, _ = b.step(act)
        assert torch.equal(rew_a, rew_b) and torch.equal(done_a, done_b)
        assert torch.equal(obs_a["policy"], obs_b["policy"])
    a.close()
    b.close()


def test_encoder_reads_only_the_keyframe_part(cfg):
    from trainer.export import build_actor
    from trainer.model import SIM_FIELDS, layout_indices

    actor = build_actor(cfg, 42)
    net = actor.mlp
    torch.manual_seed(1)
    x = torch.randn(4, OBS_DIM)
    sim_cols = layout_indices(SIM_FIELDS)
    key_cols = [c for c in range(OBS_DIM) if c not in set(sim_cols)]
    y = x.clone()
    y[:, sim_cols] += 1.0
    assert torch.equal(net.encode(x), net.encode(y))
    assert not torch.allclose(net(x), net(y))
    y = x.clone()
    y[:, key_cols] += 1.0
    assert not torch.allclose(net.encode(x), net.encode(y))


def test_sum_reward_trains_on_the_sum_and_reports_the_product(cfg):
    rewards = {}
    for kind in ("product", "sum"):
        env = make_env(replace(cfg, env=replace(cfg.env, reward=kind, observation="tracking")))
        env.take_stats()
        _, r, _, _ = env.step(torch.zeros(env.num_envs, env.num_actions))
        terms = imitation_reward(env.feats, env.bank.features.take(env.f0 + env.k))
        stats = env.take_stats()
        want = terms.total if kind == "product" else additive_reward(terms)
        assert np.allclose(r.numpy(), want, atol=1e-6)
        assert stats["env_steps"] == env.num_envs
        assert stats["imitation_sum"] == pytest.approx(float(terms.total.sum()), rel=1e-6)
        rewards[kind] = r.numpy()
        env.close()
    assert np.all(rewards["sum"] > rewards["product"])


def test_the_alive_bonus_pays_every_step_that_does_not_fall(cfg):
    """Same seed, same actions: with the bonus each step's reward is the bonus higher, except
    on a step that ends in a fall (or a blow-up); the reported imitation reward is the same."""
    out = {}
    for bonus in (0.0, 0.5):
        env = make_env(replace(cfg, env=replace(cfg.env, alive_bonus=bonus, pushes=False)))
        env.take_stats()
        steps = []
        for _ in range(40):  # a large residual: some fall within 40 steps
            _, r, done, _ = env.step(torch.full((env.num_envs, env.num_actions), 0.8))
            steps.append((r.numpy().copy(), env.stats["falls"]))
        out[bonus] = (steps, env.take_stats())
        env.close()
    assert out[0.0][1]["imitation_sum"] == pytest.approx(out[0.5][1]["imitation_sum"], rel=1e-9)
    falls = out[0.5][1]["falls"]
    assert falls == out[0.0][1]["falls"] and falls > 0
    falls += out[0.5][1]["blow_ups"]
    diff = np.concatenate([b[0] - a[0] for a, b in zip(out[0.0][0], out[0.5][0])])
    assert np.sum(np.isclose(diff, 0.0, atol=1e-6)) == falls
    assert np.sum(np.isclose(diff, 0.5, atol=1e-6)) == len(diff) - falls


def test_the_target_jerk_cost_is_the_second_difference_of_the_pd_targets(cfg):
    env = make_env(replace(cfg, env=replace(cfg.env, target_jerk_cost=2.0, pushes=False)))
    try:
        rng = np.random.default_rng(0)
        c = rng.normal(size=(4, env.num_envs, env.num_actions))
        env.ctrl_count[:] = 0
        assert np.all(env._target_jerk_cost(c[0]) == 0) and np.all(env._target_jerk_cost(c[1]) == 0)
        want = 2.0 * np.mean((c[2] - 2 * c[1] + c[0]) ** 2, axis=1)
        assert np.allclose(env._target_jerk_cost(c[2]), want)
        env._reset_envs(np.array([0]))  # a new episode does not pay for the last one's targets
        got = env._target_jerk_cost(c[3])
        assert got[0] == 0 and np.allclose(got[1:], 2.0 * np.mean(
            (c[3] - 2 * c[2] + c[1])[1:] ** 2, axis=1))
    finally:
        env.close()
