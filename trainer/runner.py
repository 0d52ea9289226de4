"""Training: rsl_rl's ``OnPolicyRunner`` and PPO, with this project's loop around them.

The loop is rsl_rl's own (act, env step, process_env_step, compute_returns, update) plus: a
progress line per iteration, checkpoints every N iterations and on Ctrl-C in a weights-only
format, exact resume (models, optimiser, normalisers, torch and environment random state, the
environments' episodes), and multi-process training on the CPU. rsl_rl's multi-GPU path is
sound except that its runner hard-wires the NCCL backend and a CUDA device; ``_configure_multi_gpu``
is overridden to start a gloo process group instead, and everything else (parameter broadcast,
gradient all-reduce, normaliser statistics and KL all-reduce) is rsl_rl's code unchanged.
"""

from __future__ import annotations

import contextlib
import io
import os
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from blender_addon.core.defaults import default_humanoid
from blender_addon.core.kinematics import QposLayout

from .checkpoint import load_checkpoint, save_checkpoint
from .config import TrainConfig, config_to_toml
from .data import load_clips, training_clips
from .env import CONTROL_HZ, InbetweenEnv
from .errors import CheckpointError
from .model import OBS_GROUPS, rsl_rl_models
from .reference import ReferenceBank, baked_states, kinematic_motion, smoothed_states


def world() -> tuple[int, int]:
    """(rank, world size) from torchrun's environment variables."""
    return int(os.getenv("RANK", "0")), int(os.getenv("WORLD_SIZE", "1"))


def physics_threads(cfg: TrainConfig) -> int:
    if cfg.env.threads > 0:
        return cfg.env.threads
    return max(1, (os.cpu_count() or 1) // world()[1])


def make_env(cfg: TrainConfig, progress=None, humanoid=None) -> InbetweenEnv:
    """The training environment of ``cfg`` (``humanoid``: a variant body, for measurements)."""
    rank, _ = world()
    clips = training_clips(load_clips(cfg.env.data, cfg.env.rig, progress), cfg.env.clips,
                           cfg.env.split)
    humanoid = humanoid or default_humanoid()
    model = humanoid.compile()
    layout = QposLayout.of(humanoid, model)
    states = scored = None
    if cfg.env.bake:
        clips, states = baked_states(cfg.env.bake, clips)
        if cfg.env.bake_smoothing_frames > 0:
            pairs = [smoothed_states(model, layout, q, cfg.env.bake_smoothing_frames)
                     for q in states[0]]
            scored = ([q for q, _ in pairs], [v for _, v in pairs])
    observed = None
    if cfg.env.reference == "kinematic":
        observed = kinematic_motion(clips, cfg.env.kinematic_model, cfg.env.key_interval_s[0],
                                    humanoid.skeleton, progress)
    bank = ReferenceBank.build(clips, model, layout, observed, states, scored)
    return InbetweenEnv(cfg.env, bank, humanoid, seed=cfg.run.seed + 1000 * rank,
                        threads=physics_threads(cfg))


def rsl_rl_config(cfg: TrainConfig) -> dict:
    p = cfg.ppo
    actor, critic = rsl_rl_models(cfg.policy)
    return {
        "num_steps_per_env": p.num_steps_per_env, "save_interval": cfg.run.save_interval,
        "obs_groups": {k: list(v) for k, v in OBS_GROUPS.items()}, "check_for_nan": True,
        "logger": "tensorboard", "run_name": Path(cfg.run.out_dir).name,
        "actor": actor, "critic": critic,
        "algorithm": {"class_name": "PPO", "num_learning_epochs": p.num_learning_epochs,
                      "num_mini_batches": p.num_mini_batches, "clip_param": p.clip_param,
                      "gamma": p.gamma, "lam": p.lam, "value_loss_coef": p.value_loss_coef,
                      "entropy_coef": p.entropy_coef, "learning_rate": p.learning_rate,
                      "max_grad_norm": p.max_grad_norm, "schedule": p.schedule,
                      "desired_kl": p.desired_kl, "use_clipped_value_loss": True},
    }


def multi_tensor_adam(optimizer: torch.optim.Adam) -> torch.optim.Adam:
    """The same Adam (parameters, settings, no state yet) in torch's multi-tensor form.

    rsl_rl makes ``torch.optim.Adam`` with torch's defaults, which on the CPU is a loop over
    the parameter tensors. The multi-tensor form does the same arithmetic (bitwise:
    ``tests/trainer/test_runner_optimizer.py``) in fewer, larger operations: 13.6 -> 10.1 ms a
    step on 1.2 M parameters (the 512-256 critic's config; docs/benchmarks.md)."""
    groups = [{k: v for k, v in g.items() if k not in ("foreach", "fused")}
              for g in optimizer.param_groups]
    return torch.optim.Adam(groups, foreach=True)


class Trainer(OnPolicyRunner):
    """``Trainer(env, cfg, run_dir)``; ``learn(n)``; ``save(path)``; ``resume(path)``."""

    def __init__(self, env: InbetweenEnv, cfg: TrainConfig, run_dir: str | Path | None = None,
                 quiet: bool = False):
        self.config = cfg
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.quiet = quiet
        rank, _ = world()
        torch.manual_seed(cfg.run.seed + 1000 * rank)
        torch.set_num_threads(cfg.run.torch_threads or physics_threads(cfg))
        log_dir = None
        if self.run_dir is not None and cfg.run.tensorboard:
            log_dir = str(self.run_dir / "tensorboard")
        with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints the models
            super().__init__(env, rsl_rl_config(cfg), log_dir=log_dir, device="cpu")
        self.alg.optimizer = multi_tensor_adam(self.alg.optimizer)
        self.history: list[dict] = []
        if self.run_dir is not None and self.is_main:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            (self.run_dir / "config.toml").write_text(config_to_toml(cfg))

    # rsl_rl's multi-GPU set-up without NCCL/CUDA: torchrun's variables, a gloo group
    def _configure_multi_gpu(self) -> None:
        rank, size = world()
        self.gpu_world_size, self.is_distributed = size, size > 1
        self.gpu_global_rank = rank
        self.gpu_local_rank = int(os.getenv("LOCAL_RANK", "0"))
        if not self.is_distributed:
            self.cfg["multi_gpu"] = None
            return
        if not torch.distributed.is_initialized():
            torch.distributed.init_process_group(backend="gloo", rank=rank, world_size=size)
        self.cfg["multi_gpu"] = {"global_rank": rank, "local_rank": self.gpu_local_rank,
                                 "world_size": size}

    @property
    def is_main(self) -> bool:
        return self.gpu_global_rank == 0

    # -- state -------------------------------------------------------------------------------
    def state(self) -> dict:
        saved = self.alg.save()
        return {"iteration": self.current_learning_iteration, "config": self.config.to_dict(),
                "actor": saved["actor_state_dict"], "critic": saved["critic_state_dict"],
                "optimizer": saved["optimizer_state_dict"],
                "learning_rate": float(self.alg.learning_rate),
                "rng": {"torch": torch.get_rng_state()}, "env": self.env.state_dict(),
                "history": list(self.history),
                "distributed": {"world_size": self.gpu_world_size,
                                "param_spread": float(getattr(self, "param_spread", 0.0))}}

    def save(self, path: str | Path, infos: dict | None = None) -> None:
        if self.is_main:
            save_checkpoint(path, self.state())

    def resume(self, path: str | Path) -> bool:
        """Continue from a checkpoint; True if the episodes in flight were restored too."""
        state = load_checkpoint(path)
        configured_lr = self.alg.learning_rate  # rsl_rl's load takes the optimiser's
        try:
            self.alg.load({"actor_state_dict": state["actor"], "critic_state_dict": state["critic"],
                           "optimizer_state_dict": state["optimizer"]}, None, strict=True)
        except (RuntimeError, ValueError, KeyError) as exc:
            raise CheckpointError(f"checkpoint {path} does not fit this config's models: "
                                  f"{' '.join(str(exc).split())[:200]}") from exc
        # adaptive: continue the rate the run adapted to; fixed: the config's rate (a resumed
        # run may be given a new one)
        self.alg.learning_rate = (float(state.get("learning_rate", self.alg.learning_rate))
                                  if self.config.ppo.schedule == "adaptive" else configured_lr)
        for group in self.alg.optimizer.param_groups:
            group["lr"] = self.alg.learning_rate
        self.current_learning_iteration = int(state["iteration"])
        self.history = list(state.get("history", []))
        exact = False
        if self.is_main:  # other ranks keep their own fresh episodes
            torch.set_rng_state(state["rng"]["torch"])
            exact = self.env.load_state_dict(state["env"])
        return exact

    # -- the loop ----------------------------------------------------------------------------
    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False,
              on_iteration=None) -> list[dict]:
        env, alg = self.env, self.alg
        obs = env.get_observations()
        alg.train_mode()
        if self.is_distributed:
            alg.broadcast_parameters()
        self.logger.init_logging_writer()
        n, steps = env.num_envs, self.cfg["num_steps_per_env"]
        ret, length = torch.zeros(n), torch.zeros(n)
        lengths, returns = deque(maxlen=200), deque(maxlen=200)
        start_it = self.current_learning_iteration
        bar = _bar(num_learning_iterations, self.quiet or not self.is_main)
        try:
            for it in range(start_it, start_it + num_learning_iterations):
                t0 = time.perf_counter()
                rewards_sum = 0.0
                with torch.inference_mode():
                    for _ in range(steps):
                        actions = alg.act(obs)
                        obs, rewards, dones, extras = env.step(actions)
                        alg.process_env_step(obs, rewards, dones, extras)
                        self.logger.process_env_step(rewards, dones, extras, None)
                        rewards_sum += float(rewards.sum())
                        ret += rewards
                        length += 1
                        done = dones > 0
                        lengths.extend(length[done].tolist())
                        returns.extend(ret[done].tolist())
                        ret[done], length[done] = 0.0, 0.0
                    t1 = time.perf_counter()
                    alg.compute_returns(obs)
                loss = alg.update()
                t2 = time.perf_counter()
                self.current_learning_iteration = it + 1
                row = self._row(it + 1, t1 - t0, t2 - t1, rewards_sum / (n * steps), lengths,
                                returns, loss, env.take_stats())
                self.history.append(row)
                with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl's block -> TensorBoard
                    self.logger.log(it=it, start_it=start_it, total_it=start_it +
                                    num_learning_iterations, collect_time=t1 - t0,
                                    learn_time=t2 - t1, loss_dict=loss,
                                    learning_rate=alg.learning_rate,
                                    action_std=alg.get_policy().output_std, rnd_weight=None)
                self._log_extra(row)
                if bar is not None:
                    bar.update(1)
                    bar.write(format_row(row))
                if on_iteration is not None:
                    on_iteration(row)
                if self.run_dir is not None and (it + 1) % self.cfg["save_interval"] == 0:
                    self.save(self.run_dir / f"model_{it + 1}.pt")
        except KeyboardInterrupt:
            if self.run_dir is not None:
                self.save(self.run_dir / "interrupted.pt")
            raise
        finally:
            if bar is not None:
                bar.close()
        if self.is_distributed:
            self.param_spread = self._param_spread()
        if self.run_dir is not None:
            self.save(self.run_dir / f"model_{self.current_learning_iteration}.pt")
            self.save(self.run_dir / "last.pt")
        return self.history

    def _param_spread(self) -> float:
        """Largest difference of any actor/critic parameter between processes (0: in sync)."""
        flat = torch.cat([p.detach().reshape(-1) for m in (self.alg.actor, self.alg.critic)
                          for p in m.parameters()])
        hi, lo = flat.clone(), flat.clone()
        torch.distributed.all_reduce(hi, op=torch.distributed.ReduceOp.MAX)
        torch.distributed.all_reduce(lo, op=torch.distributed.ReduceOp.MIN)
        return float((hi - lo).max())

    def _row(self, it, collect_s, learn_s, step_reward, lengths, returns, loss, stats) -> dict:
        steps = self.cfg["num_steps_per_env"] * self.env.num_envs * self.gpu_world_size
        ended = max(stats["episodes"], 1)
        return {"iteration": it, "steps": steps, "collect_s": collect_s, "learn_s": learn_s,
                "steps_per_s": steps / (collect_s + learn_s), "mean_step_reward": step_reward,
                "mean_imitation_reward": stats["imitation_sum"] / max(stats["env_steps"], 1),
                "mean_episode_s": float(np.mean(lengths)) / CONTROL_HZ if lengths else 0.0,
                "mean_return": float(np.mean(returns)) if returns else 0.0,
                "fall_rate": stats["falls"] / ended, "episodes": stats["episodes"],
                "unassisted_fall_rate": (stats["falls"] - stats["assisted_falls"])
                / max(stats["episodes"] - stats["assisted"], 1),
                "assisted_share": stats["assisted"] / ended,
                "low_reward_rate": stats["low_reward"] / ended,
                "time_out_rate": stats["time_outs"] / ended,
                "action_std": float(self.alg.get_policy().output_std.detach().mean()),
                "learning_rate": float(self.alg.learning_rate),
                **{f"loss_{k}": float(v) for k, v in loss.items()}}

    def _log_extra(self, row: dict) -> None:
        w = self.logger.writer
        if w is None:
            return
        for key in ("mean_step_reward", "mean_imitation_reward", "mean_episode_s", "fall_rate",
                    "unassisted_fall_rate", "low_reward_rate", "time_out_rate"):
            w.add_scalar(f"Inbetween/{key}", row[key], row["iteration"])


def format_row(r: dict) -> str:
    return (f"it {r['iteration']:>6}  {r['steps_per_s']:>6.0f} steps/s  reward/step "
            f"{r['mean_step_reward']:.3f} (imitation {r['mean_imitation_reward']:.3f})  "
            f"episode {r['mean_episode_s']:.2f} s  "
            f"falls {100 * r['fall_rate']:.0f} %"
            + (f" (unassisted {100 * r['unassisted_fall_rate']:.0f} %)"
               if r.get("assisted_share") else "")
            + f"  std {r['action_std']:.3f}  "
            f"value loss {r['loss_value']:.4f}")


def _bar(total: int, quiet: bool):
    if quiet:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="it", dynamic_ncols=True, leave=False)
