"""The training environment: an rsl_rl ``VecEnv`` over the core's ``BatchSim``.

Each episode starts from the reference state at a drawn clip and frame (reference state
initialisation), with keys every K frames from that start (K drawn per episode from the
configured interval range; K = 1 for the "tracking" baseline, whose keys are the dense
reference). The actor's observation is the core's ``observation_from_table`` (the builder
behind ``build_observation``; group "policy"); the critic also sees group "critic", the
privileged dense reference. Actions become PD targets
exactly as the engine makes them (residual on the keys' slerp at t + 1/30, or absolute; or an
exported base policy's targets plus the action × the planner's σ, ``trainer.residual``), so a
policy behaves the same in training and in the add-on. The reward is the core's
``imitation_reward`` against the reference at the same instant. Episodes end on a fall, a reward
averaged over a window below a threshold, a blow-up (terminations), or at the episode's last key
or the length cap (time-outs, reported to rsl_rl in ``extras["time_outs"]``).
"""

from __future__ import annotations

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from blender_addon.core.features import features_from_datas
from blender_addon.core.observation import (
    KeyTable,
    frame_offset,
    observation_from_table,
    sim_body_state,
)
from blender_addon.core.reward import (
    RewardKernels,
    additive_reward,
    imitation_reward,
    product_reward,
)
from blender_addon.core.rotations import quat_slerp
from blender_addon.core.sim import (
    MAX_SPEED,
    BatchSim,
    SimulationBlowUp,
    lead_targets,
    random_pushes,
)

from .config import EnvConfig
from .reference import ReferenceBank
from .residual import load_base_policy, planner_sigma
from .sampler import StartSampler

CONTROL_HZ = 30
INT_FIELDS = ("clip", "f0", "k", "K", "end", "seg", "push_seed")


class InbetweenEnv(VecEnv):
    def __init__(self, cfg: EnvConfig, bank: ReferenceBank, humanoid, seed: int = 0,
                 threads: int = 1, device: str = "cpu"):
        import mujoco

        self._mj = mujoco
        self.cfg = cfg
        self.bank = bank
        self.sim = BatchSim(humanoid, cfg.num_envs, control_hz=CONTROL_HZ, threads=threads)
        self.num_envs = cfg.num_envs
        self.num_actions = self.sim.actuators.nu
        # a correction on an exported policy: its PD targets + the action × σ
        self.base_policy = load_base_policy(cfg, humanoid) if cfg.base_policy else None
        self.sigma = planner_sigma(humanoid) if cfg.base_policy else None
        self.max_episode_length = int(round(cfg.max_episode_s * CONTROL_HZ))
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        self.device = device
        self.rng = np.random.default_rng(seed)
        self.sampler = StartSampler(bank.length, cfg.failure_weight)
        rest_hips = float(humanoid.skeleton.offsets_m[0, 2])
        self.min_hips_m = cfg.fall_hips_fraction * rest_hips
        self.min_head_m = cfg.fall_head_fraction * rest_hips
        self.window = max(1, int(round(cfg.low_reward_window_s * CONTROL_HZ)))
        self.kernels = RewardKernels(velocity=cfg.velocity_kernel)
        n = self.num_envs
        for name in INT_FIELDS:
            setattr(self, name, np.zeros(n, dtype=np.int64))
        self.reward_hist = np.zeros((n, self.window))
        self.assist = np.zeros(n)  # each episode's assist level (0: fully physical)
        # the PD targets of the last two control steps (for the target-jerk cost) and how
        # many of them belong to the running episode
        self.ctrl_hist = np.zeros((2, n, self.num_actions))
        self.ctrl_count = np.zeros(n, dtype=np.int64)
        self.stats = {"episodes": 0, "falls": 0, "low_reward": 0, "time_outs": 0, "blow_ups": 0,
                      "imitation_sum": 0.0, "env_steps": 0, "assisted": 0, "assisted_falls": 0}
        self._state_spec = mujoco.mjtState.mjSTATE_INTEGRATION
        # what the observations read of the reference alone, once per frame (float32: the
        # observation's type, so the same values)
        self.key_table = KeyTable.of(bank.root_pos_m, bank.local_quat_wxyz, np.float32)
        self.ref_body_state = sim_body_state(bank.features).astype(np.float32)
        self.ref_yaw = bank.features.derive().facing_yaw
        # the keys' slerp as PD targets at episode steps k, k + 1, k + 2 ([3, N, nu]) and the
        # episode (first frame, key interval) and step k each row was made for
        self._slerp_window = np.zeros((3, n, self.num_actions))
        self._slerp_made = np.full((3, n), -1)
        self._reset_envs(np.arange(n))
        self.feats = features_from_datas(self.sim.model, self.sim.datas, self.sim.layout,
                                         self.sim.body_ids)
        self.obs = self._observations()

    # -- episodes ----------------------------------------------------------------------------
    def _draw_intervals(self, n: int) -> np.ndarray:
        if self.cfg.observation == "tracking":
            return np.ones(n, dtype=np.int64)
        lo, hi = self.cfg.key_interval_s
        return np.maximum(1, np.round(self.rng.uniform(lo, hi, n) * CONTROL_HZ)).astype(np.int64)

    def _reset_envs(self, ids: np.ndarray) -> None:
        if len(ids) == 0:
            return
        clip, frame, seg = self.sampler.sample(self.rng, len(ids))
        K = np.minimum(self._draw_intervals(len(ids)), self.bank.length[clip] - 1)
        frame = np.minimum(frame, self.bank.length[clip] - 1 - K)
        keys = (self.bank.length[clip] - 1 - frame) // K
        self.clip[ids], self.seg[ids], self.K[ids] = clip, seg, K
        self.f0[ids] = self.bank.start[clip] + frame
        self.end[ids] = np.minimum(keys * K, self.max_episode_length)
        self.k[ids] = 0
        self.ctrl_count[ids] = 0
        self.push_seed[ids] = self.rng.integers(0, 2**31, len(ids))
        if self.cfg.assist_fraction > 0:  # no draws otherwise: older runs resume unchanged
            on = self.rng.random(len(ids)) < self.cfg.assist_fraction
            self.assist[ids] = np.where(on, self.rng.uniform(*self.cfg.assist_range, len(ids)), 0)
        for i in ids:
            g = self.f0[i]
            self.sim.reset(i, self.bank.qpos[g], self.bank.qvel[g])
            self._set_pushes(i)
        self.episode_length_buf[torch.as_tensor(ids)] = 0

    def _set_pushes(self, i: int) -> None:
        c = self.cfg
        self.sim.pushes[i] = random_pushes(
            int(self.push_seed[i]), self.end[i] / CONTROL_HZ, interval_s=c.push_interval_s,
            magnitude_n=c.push_magnitude_n, push_s=c.push_duration_s, start_s=0.0,
        ) if c.pushes else []

    # -- observation and actions -------------------------------------------------------------
    def _keys(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Global frames of the current and next key and the time to arrival (s)."""
        m = self.k // self.K
        cur = self.f0 + m * self.K
        return cur, cur + self.K, ((m + 1) * self.K - self.k) / CONTROL_HZ

    def _observations(self) -> TensorDict:
        b, f = self.bank, self.feats
        cur, nxt, tta = self._keys()
        actor = observation_from_table(f, self.key_table, cur, nxt, tta)
        g = self.f0 + self.k
        privileged = np.concatenate([
            self.key_table.pose[g + 1],
            self.ref_body_state[g + 1],
            frame_offset(b.features.body_pos_m[g, 0], self.ref_yaw[g], f.body_pos_m[:, 0],
                         f.facing_yaw),
        ], axis=-1).astype(np.float32)
        return TensorDict({"policy": torch.from_numpy(actor),
                           "critic": torch.from_numpy(privileged)}, batch_size=[self.num_envs])

    def base_ctrl(self) -> np.ndarray:
        """The keys' slerp at t + 1/30 as PD targets [N, nu] (the engine's residual base), led
        by ``velocity_lead_s`` of its velocity as the engine does."""
        window = self._slerp_targets()
        lead = self.cfg.velocity_lead_s
        if not lead:
            return window[1].copy()
        return lead_targets(window[1], window[0], window[2], 1.0 / CONTROL_HZ, lead)

    def _slerp_targets(self) -> np.ndarray:
        """The keys' slerp as PD targets at episode steps k, k + 1, k + 2 [3, N, nu]: an episode
        one step on from the last call reuses two of its three."""
        win, (f0, K, made) = self._slerp_window, self._slerp_made
        same = (f0 == self.f0) & (K == self.K)
        on = np.nonzero(same & (made == self.k - 1))[0]
        if len(on):
            win[:2, on] = win[1:, on]
            win[2, on] = self._slerp_ctrl(self.k[on] + 2, on)
        new = np.nonzero(~same | ((made != self.k) & (made != self.k - 1)))[0]
        for j in range(3 if len(new) else 0):
            win[j, new] = self._slerp_ctrl(self.k[new] + j, new)
        self._slerp_made[:] = self.f0, self.K, self.k
        return win

    def _key_span(self, t: np.ndarray, ids=slice(None)
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The keys around episode step ``t`` of episodes ``ids`` (global frames a, b) and the
        weight of b."""
        K = self.K[ids]
        clip = self.clip[ids]
        last = self.bank.start[clip] + self.bank.length[clip] - 1
        a = np.minimum(self.f0[ids] + t // K * K, last)  # the lead looks one step past the end
        return a, np.minimum(a + K, last), (t % K) / K

    def _slerp_ctrl(self, t: np.ndarray, ids=slice(None)) -> np.ndarray:
        """The keys' slerp at episode step ``t`` of episodes ``ids`` as PD targets [k, nu]."""
        a, b, w = self._key_span(t, ids)
        rot = quat_slerp(self.bank.local_quat_wxyz[a], self.bank.local_quat_wxyz[b], w[:, None])
        return self.sim.actuators.ctrl_from_pose(rot)

    def _key_root(self, t: np.ndarray, ids) -> tuple[np.ndarray, np.ndarray]:
        """The keys' root at episode step ``t`` of episodes ``ids``: position (linear) [k, 3]
        and world rotation (slerp) [k, 4], as the engine's assist follows
        ``Motion.sample``."""
        a, b, w = self._key_span(t, ids)
        bank = self.bank
        pos = bank.root_pos_m[a] * (1 - w)[:, None] + bank.root_pos_m[b] * w[:, None]
        return pos, quat_slerp(bank.local_quat_wxyz[a, 0], bank.local_quat_wxyz[b, 0], w)

    def _apply_assist(self) -> None:
        """Each assisted episode's assist target for the coming step (as the engine sets it)."""
        on = np.nonzero(self.assist > 0)[0]
        self.sim.assist_level[:] = 0.0
        if not len(on):
            return
        pos, quat = self._key_root(self.k[on], on)
        vel = (self._key_root(self.k[on] + 1, on)[0] - pos) * CONTROL_HZ
        self.sim.set_assist(on, self.assist[on], pos, quat, vel)

    def ctrl_from_actions(self, actions: np.ndarray) -> np.ndarray:
        a = np.clip(np.nan_to_num(actions, nan=0.0), -self.cfg.action_clip, self.cfg.action_clip)
        a = a * self.cfg.action_scale
        if self.base_policy is not None:
            base = self.base_policy.act(self.obs["policy"].numpy(), self.base_ctrl())
            return base + a * self.sigma
        return self.base_ctrl() + a if self.cfg.action_mode == "residual" else a

    # -- VecEnv ------------------------------------------------------------------------------
    def get_observations(self) -> TensorDict:
        return self.obs

    def _blown_up(self) -> np.ndarray:
        bad = np.zeros(self.num_envs, dtype=bool)
        warn = int(self._mj.mjtWarning.mjWARN_BADQACC)
        for i, d in enumerate(self.sim.datas):
            bad[i] = (not np.all(np.isfinite(d.qpos)) or not np.all(np.isfinite(d.qvel))
                      or np.max(np.abs(d.qvel)) > MAX_SPEED or d.warning[warn].number > 0)
        return bad

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        ctrl = self.ctrl_from_actions(actions.detach().cpu().numpy().astype(np.float64))
        blown = np.zeros(self.num_envs, dtype=bool)
        self._apply_assist()
        try:
            self.sim.step(ctrl)
        except SimulationBlowUp:
            blown = self._blown_up()
        self.k += 1
        self.episode_length_buf += 1
        sim, b = self.sim, self.bank
        self.feats = features_from_datas(sim.model, sim.datas, sim.layout, sim.body_ids)
        g = self.f0 + self.k
        terms = imitation_reward(self.feats, b.features.take(g))
        bad = blown | ~np.isfinite(terms.total)
        imitation = np.where(bad, 0.0, terms.total)  # the reported figure, whatever trains
        train = product_reward if self.cfg.reward == "product" else additive_reward
        fell = sim.fallen(self.min_hips_m, self.min_head_m) & ~blown
        reward = np.where(bad, 0.0, train(terms, self.kernels))
        self.stats["imitation_sum"] += float(imitation.sum())
        self.stats["env_steps"] += self.num_envs
        self.reward_hist[np.arange(self.num_envs), self.k % self.window] = reward
        reward = reward + np.where(bad | fell, 0.0, self.cfg.alive_bonus)  # not in the low check
        reward = reward - self._target_jerk_cost(ctrl)
        low = (self.k >= self.window) & (self.reward_hist.mean(axis=1) < self.cfg.low_reward)
        terminated = fell | low | blown
        time_out = (self.k >= self.end) & ~terminated
        done = terminated | time_out
        ids = np.nonzero(done)[0]
        if len(ids):
            self._count(fell, low & ~fell, blown, time_out, ids)
            self.sampler.record(self.seg[ids], terminated[ids])
            self._reset_envs(ids)
            self.feats = self.feats.with_rows(ids, features_from_datas(
                sim.model, [sim.datas[i] for i in ids], sim.layout, sim.body_ids))
        self.obs = self._observations()
        extras = {"time_outs": torch.from_numpy(time_out),
                  "log": {"/reward/step_mean": float(reward.mean())}}
        return (self.obs, torch.from_numpy(reward.astype(np.float32)),
                torch.from_numpy(done.astype(np.int64)), extras)

    def _target_jerk_cost(self, ctrl: np.ndarray) -> np.ndarray:
        """[N]: ``target_jerk_cost`` × the mean squared second difference of the PD targets
        over the last three control steps (rad²; 0 until an episode has three)."""
        h, w = self.ctrl_hist, self.cfg.target_jerk_cost
        cost = np.zeros(self.num_envs)
        if w > 0:
            on = self.ctrl_count >= 2
            cost[on] = w * np.mean((ctrl - 2 * h[0] + h[1])[on] ** 2, axis=1)
        h[1], h[0] = h[0], ctrl
        self.ctrl_count += 1
        return cost

    def _count(self, fell, low, blown, time_out, ids) -> None:
        s = self.stats
        s["episodes"] += len(ids)
        s["falls"] += int(fell[ids].sum())
        s["low_reward"] += int(low[ids].sum())
        s["blow_ups"] += int(blown[ids].sum())
        s["time_outs"] += int(time_out[ids].sum())
        assisted = self.assist[ids] > 0
        s["assisted"] += int(assisted.sum())
        s["assisted_falls"] += int((fell[ids] & assisted).sum())

    def take_stats(self) -> dict:
        out = self.stats
        self.stats = {k: 0.0 if isinstance(v, float) else 0 for k, v in out.items()}
        return out

    # -- checkpointing -----------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything needed to continue these episodes exactly (plain tensors and lists)."""
        mj, spec = self._mj, self._state_spec
        size = mj.mj_stateSize(self.sim.model, spec)
        states = np.zeros((self.num_envs, size))
        for i, d in enumerate(self.sim.datas):
            mj.mj_getState(self.sim.model, d, states[i], spec)
        out = {name: torch.from_numpy(getattr(self, name).copy()) for name in INT_FIELDS}
        out.update(sim_state=torch.from_numpy(states), time_s=torch.from_numpy(self.sim.time_s),
                   reward_hist=torch.from_numpy(self.reward_hist.copy()),
                   assist=torch.from_numpy(self.assist.copy()),
                   ctrl_hist=torch.from_numpy(self.ctrl_hist.copy()),
                   ctrl_count=torch.from_numpy(self.ctrl_count.copy()),
                   obs_policy=self.obs["policy"].clone(), obs_critic=self.obs["critic"].clone(),
                   rng=self.rng.bit_generator.state, sampler=self.sampler.state_dict(),
                   num_frames=int(self.bank.num_frames))
        return out

    def load_state_dict(self, state: dict) -> bool:
        """Restore the episodes if the checkpoint had the same envs and data; the sampler's
        failure rates and the random state are restored either way. Returns True if exact."""
        self.rng.bit_generator.state = state["rng"]
        self.sampler.load_state_dict(state["sampler"])
        same = (state["num_frames"] == self.bank.num_frames
                and state["sim_state"].shape[0] == self.num_envs)
        if not same:
            self._reset_envs(np.arange(self.num_envs))
            sim = self.sim
            self.feats = features_from_datas(sim.model, sim.datas, sim.layout, sim.body_ids)
            self.obs = self._observations()
            return False
        for name in INT_FIELDS:
            setattr(self, name, state[name].numpy().copy())
        self.reward_hist = state["reward_hist"].numpy().copy()
        if "ctrl_hist" in state:  # older checkpoints: the cost starts again after 2 steps
            self.ctrl_hist = state["ctrl_hist"].numpy().copy()
            self.ctrl_count = state["ctrl_count"].numpy().copy()
        if "assist" in state:  # checkpoints from before the assist: none was on
            self.assist = state["assist"].numpy().copy()
        self.sim.time_s[:] = state["time_s"].numpy()
        states = state["sim_state"].numpy()
        for i, d in enumerate(self.sim.datas):
            self._mj.mj_setState(self.sim.model, d, states[i], self._state_spec)
            self._set_pushes(i)
        self.episode_length_buf = torch.from_numpy(self.k.copy())
        self._slerp_made[:] = -1  # the window holds whatever episodes ran before
        self.obs = TensorDict({"policy": state["obs_policy"].clone(),
                               "critic": state["obs_critic"].clone()},
                              batch_size=[self.num_envs])
        return True

    def close(self) -> None:
        self.sim.close()
