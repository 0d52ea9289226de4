"""Training configuration: frozen dataclasses (a docstring per field) loaded from TOML.

A config file has up to four tables, ``[env]``, ``[policy]``, ``[ppo]`` and ``[run]``; every key
is optional (the defaults below are the shipped policy's), and an unknown table or key is an
error naming it and the known ones, so a typo never silently trains something else.
No mujoco here; torch is not imported.
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from .errors import ConfigError


@dataclass(frozen=True)
class EnvConfig:
    data: str = "cache/bandai.npz"
    """Clips: a cache written by ``trainer prepare`` (.npz) or a folder of BVH files. A relative
    path is taken relative to the config file."""
    rig: str = "auto"
    """Rig preset for a BVH folder (ignored for a cache): auto, bandai, lafan1, ..."""
    clips: tuple[str, ...] = ()
    """Clip names to train on; empty: all clips (minus the split's validation clips)."""
    split: str = ""
    """Split file (trainer/splits/*.json); its validation clips are left out. Empty: none."""
    num_envs: int = 128
    """Characters simulated together in one process."""
    threads: int = 0
    """Physics threads; 0: one per CPU core (per process under torchrun: cores / processes)."""
    observation: str = "keys"
    """"keys": the paper's keyframe state; "tracking": the baseline, whose "keys" are the
    reference frames at t and t + 1/30 (same layout, dense)."""
    reference: str = "mocap"
    """What a policy observes and its PD base follows between keys: "mocap" (the keys, or the
    dense mocap for "tracking": the paper's baseline) or "kinematic" (the learned in-betweener's
    motion through keys every ``key_interval_s[0]`` from each clip's start, what the add-on feeds
    a tracking policy). The reward compares with the mocap, or with ``bake``'s states."""
    bake: str = ""
    """A planner bake folder (``python -m trainer bake``): the baked clips' simulated states,
    motion this humanoid can make, replace the mocap as episode starts and as what the reward
    compares with (up to a baked fall); the policy still observes the keys (and the learned
    reference) of the mocap. Empty: the mocap."""
    bake_smoothing_frames: float = 1.0
    """σ (frames at 30 Hz) of the Gaussian the bake is smoothed by for the reward (episodes
    still start from its exact states); 0: the exact states. Measured on the bake: the exact
    states scored against the smoothed (σ 1) get 0.29-0.48 per step, against the mocap 0.006."""
    kinematic_model: str = ""
    """ONNX kinematic in-betweener for ``reference = "kinematic"``; empty: the shipped one."""
    key_interval_s: tuple[float, float] = (1.0, 1.0)
    """Smallest and largest key spacing; each episode draws one uniformly (rounded to frames)."""
    action_mode: str = "residual"
    """"residual": PD targets = keys' slerp at t + 1/30 + action_scale·action; "absolute":
    PD targets = action_scale·action."""
    action_scale: float = 1.0
    """Radians per unit of action."""
    velocity_lead_s: float = 0.0
    """Residual base: PD targets lead the keys' slerp by this many seconds of its velocity
    (``core.sim.lead_targets``; 0.1 = kd/kp, the PD then tracks the slerp's velocity too)."""
    action_clip: float = 3.0
    """Actions are clipped to ±this before scaling (keeps exploration noise finite)."""
    max_episode_s: float = 10.0
    """Episodes time out after this long (or at the episode's last key)."""
    fall_hips_fraction: float = 0.45
    """A fall: the hips below this fraction of their rest height (as the engine's report)."""
    fall_head_fraction: float = 0.5
    """... or the head below this fraction of the rest hips height, or a body on the floor."""
    reward: str = "product"
    """Training reward: "product" (the ScaDiver reward, the figure every report uses) or
    "sum" (the same terms added, ``core.reward.additive_reward``). Logs and evaluation always
    report the product."""
    alive_bonus: float = 0.0
    """Added to the training reward at every step that does not end in a fall (not to what
    the low-reward end averages; logs and evaluation report the imitation reward without it):
    staying up pays on its own."""
    target_jerk_cost: float = 0.0
    """Subtracted from the training reward per step: this × the mean squared second difference
    of the PD targets over the last three control steps (rad²): a cost on jerky control."""
    velocity_kernel: float = 1.0
    """k of the joint-velocity term in the training reward (ScaDiver's: 1). Logs and evaluation
    always report the product with k = 1. Measured: 0.1 (DeepMimic's scale) raised the
    tracking run's training falls from 28 to 52 % within 100 iterations; the term steadies."""
    low_reward: float = 0.1
    """Early termination when the reward averaged over ``low_reward_window_s`` drops below."""
    low_reward_window_s: float = 1.0
    """Window of the low-reward termination (checked once the window is full)."""
    pushes: bool = False
    """Random horizontal pushes on the chest during training."""
    push_interval_s: tuple[float, float] = (2.0, 4.0)
    """Time between pushes (uniform range)."""
    push_magnitude_n: tuple[float, float] = (150.0, 300.0)
    """Push strength (uniform range)."""
    push_duration_s: float = 0.2
    """How long each push is held."""
    assist_fraction: float = 0.0
    """Share of episodes trained with the pelvis assist on (``core.assist``, as the engine's
    assist dial applies it), so a shipped policy also works with the dial turned up."""
    assist_range: tuple[float, float] = (0.0, 1.0)
    """An assisted episode's assist level (uniform range within [0, 1])."""
    base_policy: str = ""
    """An exported policy (ONNX; the add-on's, corrections included) whose PD targets replace
    the keys' slerp as the residual base: PPO then trains a correction on top of it, in units
    of the planner's sampling noise σ on the coordinates it samples (0 elsewhere), and
    ``trainer export`` folds that correction into the base file. Its spec must match
    ``observation``, ``reference``, ``velocity_lead_s`` and ``action_mode``. Empty: the keys'
    slerp."""
    failure_weight: float = 0.7
    """Share of episode starts drawn towards 1 s segments where episodes failed recently
    (0: uniform over clips and times)."""


@dataclass(frozen=True)
class PolicyConfig:
    actor: str = "encoder_decoder"
    """"encoder_decoder": the paper's actor; "mlp": a plain MLP of ``actor_dims`` on the whole
    observation (a correction on a ``base_policy``: the form ``trainer.correction`` folds)."""
    actor_dims: tuple[int, ...] = (256, 256)
    """Hidden layers of the "mlp" actor."""
    encoder_dims: tuple[int, ...] = (256, 256)
    """Hidden layers of the keyframe encoder."""
    latent_dim: int = 64
    """Size of the encoder's output z."""
    decoder_dims: tuple[int, ...] = (512, 256)
    """Hidden layers of the dynamics decoder (input: z and the simulated state)."""
    critic_dims: tuple[int, ...] = (256, 256)
    """Hidden layers of the critic MLP (input: actor observation + privileged reference)."""
    activation: str = "elu"
    """Activation of every hidden layer (torch name, lowercase)."""
    init_std: float = 0.05
    """Initial action standard deviation (radians × action_scale): small, since the
    multiplicative reward collapses under noisy PD targets."""
    std_range: tuple[float, float] = (0.005, 1.0)
    """The action std is clamped to this range."""
    output_gain: float = 0.01
    """Scale of the actor's last layer at init: the untrained residual policy ≈ its base (the
    keys, or ``env.base_policy``)."""
    obs_normalization: bool = True
    """Empirical observation normaliser (exported inside the ONNX graph)."""


@dataclass(frozen=True)
class PpoConfig:
    num_steps_per_env: int = 16
    """Control steps per environment per iteration (batch = this × num_envs × processes)."""
    num_learning_epochs: int = 2
    """Passes over each batch."""
    num_mini_batches: int = 4
    """Mini-batches per pass."""
    learning_rate: float = 3e-4
    """Adam step size (initial value when the schedule is adaptive)."""
    schedule: str = "fixed"
    """"fixed", or rsl_rl's "adaptive" (KL-keyed; pinned the rate near 1e-6 at KL 0.01 here)."""
    desired_kl: float = 0.05
    """KL target of the adaptive schedule."""
    gamma: float = 0.95
    """Discount (ScaDiver's)."""
    lam: float = 0.95
    """GAE lambda."""
    clip_param: float = 0.2
    """PPO ratio clip."""
    value_loss_coef: float = 1.0
    """Weight of the value loss."""
    entropy_coef: float = 0.0
    """Entropy bonus (0: the std is left to the surrogate)."""
    max_grad_norm: float = 1.0
    """Gradient clipping."""


@dataclass(frozen=True)
class RunConfig:
    seed: int = 0
    """Seeds torch, numpy and the environments (rank r of a torchrun job adds 1000·r)."""
    max_iterations: int = 20000
    """PPO iterations of one ``train`` call (a resumed run does this many more)."""
    save_interval: int = 50
    """Checkpoint every this many iterations (and at the end, and on Ctrl-C)."""
    out_dir: str = "runs/default"
    """Run folder (checkpoints, TensorBoard logs); ``train --out`` overrides it."""
    tensorboard: bool = True
    """Write rsl_rl's TensorBoard logs into the run folder."""
    torch_threads: int = 0
    """torch intra-op threads; 0: the physics thread count."""


@dataclass(frozen=True)
class TrainConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    """The environment: data, keys, actions, terminations, pushes."""
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    """The actor (encoder-decoder) and critic."""
    ppo: PpoConfig = field(default_factory=PpoConfig)
    """rsl_rl PPO settings."""
    run: RunConfig = field(default_factory=RunConfig)
    """Seed, length, checkpoints, logs."""

    def to_dict(self) -> dict:
        return asdict(self)


SECTIONS = {"env": EnvConfig, "policy": PolicyConfig, "ppo": PpoConfig, "run": RunConfig}
ENV_PATHS = ("data", "split", "kinematic_model", "bake", "base_policy")  # files named in [env]
CHOICES = {("env", "observation"): ("keys", "tracking"),
           ("env", "action_mode"): ("residual", "absolute"),
           ("env", "reward"): ("product", "sum"),
           ("env", "reference"): ("mocap", "kinematic"),
           ("ppo", "schedule"): ("fixed", "adaptive"),
           ("policy", "actor"): ("encoder_decoder", "mlp")}


def _coerce(where: str, want: Any, value: Any) -> Any:
    """``value`` from TOML as the type of the default ``want`` (tuples from arrays)."""
    if isinstance(want, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"config {where}: expected true or false, got {value!r}")
        return value
    if isinstance(want, tuple):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"config {where}: expected an array, got {value!r}")
        if want and len(value) and isinstance(want[0], float):
            return tuple(_coerce(where, 0.0, v) for v in value)
        if want and len(value) and isinstance(want[0], int):
            return tuple(_coerce(where, 0, v) for v in value)
        return tuple(value)
    if isinstance(want, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"config {where}: expected a number, got {value!r}")
        return float(value)
    if isinstance(want, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config {where}: expected an integer, got {value!r}")
        return value
    if isinstance(want, str) and not isinstance(value, str):
        raise ConfigError(f"config {where}: expected a string, got {value!r}")
    return value


def config_from_dict(raw: dict, base_dir: Path | None = None) -> TrainConfig:
    """Build and validate a config; unknown tables/keys raise :class:`ConfigError`."""
    unknown = sorted(set(raw) - set(SECTIONS))
    if unknown:
        raise ConfigError(f"config typo: unknown table [{unknown[0]}]; known tables: "
                          f"{', '.join(SECTIONS)}")
    parts = {}
    for name, cls in SECTIONS.items():
        table = raw.get(name, {})
        if not isinstance(table, dict):
            raise ConfigError(f"config typo: {name} must be a table ([{name}])")
        defaults = cls()
        known = [f.name for f in fields(cls)]
        for key in table:
            if key not in known:
                raise ConfigError(f"config typo: unknown key {name}.{key}; known keys of "
                                  f"[{name}]: {', '.join(known)}")
        values = {k: _coerce(f"{name}.{k}", getattr(defaults, k), v) for k, v in table.items()}
        for (sec, key), allowed in CHOICES.items():
            if sec == name and key in values and values[key] not in allowed:
                raise ConfigError(f"config {name}.{key} = {values[key]!r}; accepted: "
                                  f"{', '.join(allowed)}")
        parts[name] = cls(**{**asdict(defaults), **values})
    cfg = TrainConfig(**parts)
    if base_dir is not None:  # relative paths are relative to the config file
        moved = {name: str((base_dir / value).resolve()) for name in ENV_PATHS
                 if (value := getattr(cfg.env, name)) or name == "data"  # data: even if empty
                 if not Path(value).is_absolute()}
        cfg = _replace(cfg, env=_replace(cfg.env, **moved))
    _validate(cfg)
    return cfg


def _replace(obj, **changes):
    from dataclasses import replace

    return replace(obj, **changes)


def _validate(cfg: TrainConfig) -> None:
    e = cfg.env
    ki = e.key_interval_s
    if len(ki) != 2 or not 1 / 30 - 1e-9 <= ki[0] <= ki[1]:
        raise ConfigError(f"config env.key_interval_s = {list(e.key_interval_s)}; expected "
                          "[smallest, largest] with 1/30 ≤ smallest ≤ largest")
    if e.num_envs < 1 or cfg.ppo.num_steps_per_env < 1 or cfg.run.save_interval < 1:
        raise ConfigError("config: env.num_envs, ppo.num_steps_per_env and run.save_interval "
                          "must be ≥ 1")
    if not e.velocity_kernel > 0 or e.velocity_lead_s < 0:
        raise ConfigError(f"config: env.velocity_kernel must be > 0 (got {e.velocity_kernel}) and "
                          f"env.velocity_lead_s >= 0 (got {e.velocity_lead_s})")
    lo, hi = e.assist_range if len(e.assist_range) == 2 else (-1.0, -1.0)
    if not (0.0 <= e.assist_fraction <= 1.0 and 0.0 <= lo <= hi <= 1.0):
        raise ConfigError(f"config: env.assist_fraction must be in [0, 1] (got "
                          f"{e.assist_fraction}) and env.assist_range [low, high] within [0, 1] "
                          f"(got {list(e.assist_range)})")
    if e.action_scale <= 0 or cfg.policy.init_std <= 0:
        raise ConfigError("config: env.action_scale and policy.init_std must be > 0")
    # the correction is exported as a fit, whose MLP is ELU between layers (trainer.correction)
    if e.base_policy and (e.action_mode != "residual" or cfg.policy.actor != "mlp"
                          or cfg.policy.activation != "elu"):
        raise ConfigError("config: env.base_policy trains a correction on that policy: it needs "
                          'env.action_mode = "residual", policy.actor = "mlp" and '
                          'policy.activation = "elu"')


def load_config(path: str | Path) -> TrainConfig:
    """Read a TOML config (see the module docstring); paths in it are relative to the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}") from exc
    return config_from_dict(raw, path.resolve().parent)


def config_to_toml(cfg: TrainConfig) -> str:
    """The config as TOML (written into each run folder, read back by ``load_config``)."""
    lines = []
    for name in SECTIONS:
        lines.append(f"[{name}]")
        for key, value in asdict(getattr(cfg, name)).items():
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)
