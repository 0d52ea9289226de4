"""``trainer curves``: training curves of one or more runs from their TensorBoard logs.

Reads the scalars the runner logs (``Inbetween/*``: mean episode length in seconds, fall rate,
mean per-step imitation reward) against environment steps (iteration × characters × steps per
iteration, from the run's ``config.toml``) and wall-clock hours, and writes one PNG and a
``curves.json`` with the same numbers, so a results page can quote them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .config import load_config
from .errors import TrainerInputError

TAGS = {"Inbetween/mean_episode_s": "mean episode (s)",
        "Inbetween/fall_rate": "fall rate",
        "Inbetween/mean_imitation_reward": "mean per-step imitation reward (ScaDiver)"}

OLD_NAMES = {"Inbetween/mean_imitation_reward": "Inbetween/mean_step_reward"}


def read_run(run_dir: Path) -> dict:
    """{tag: {"steps": [...], "hours": [...], "values": [...]}} of one run folder."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg_path = run_dir / "config.toml"
    if not cfg_path.is_file():
        raise TrainerInputError(f"{run_dir} is not a run folder (no config.toml)")
    cfg = load_config(cfg_path)
    per_iteration = cfg.env.num_envs * cfg.ppo.num_steps_per_env
    acc = EventAccumulator(str(run_dir / "tensorboard"), size_guidance={"scalars": 0})
    acc.Reload()
    out = {}
    logged = acc.Tags()["scalars"]
    for tag in TAGS:
        # runs logged before the training reward became selectable: the product is the reward
        src = tag if tag in logged else OLD_NAMES.get(tag)
        if src not in logged:
            continue
        events = acc.Scalars(src)
        # a resumed run appends to the same log: keep the last value written per iteration
        by_step = {e.step: e for e in events}
        steps = sorted(by_step)
        t0 = min(e.wall_time for e in events)
        out[tag] = {"steps": [s * per_iteration for s in steps],
                    "hours": [(by_step[s].wall_time - t0) / 3600 for s in steps],
                    "values": [by_step[s].value for s in steps]}
    if not out:
        raise TrainerInputError(f"{run_dir}: no Inbetween/* scalars in its TensorBoard log")
    return out


def smooth(values: list[float], window: int = 20) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if len(v) < window:
        return v
    kernel = np.ones(window) / window
    head = np.cumsum(v[: window - 1]) / np.arange(1, window)
    return np.concatenate([head, np.convolve(v, kernel, mode="valid")])


def write_curves(runs: dict[str, Path], out: Path) -> Path:
    from .plots import _plt

    data = {name: read_run(path) for name, path in runs.items()}
    plt = _plt()
    fig, axes = plt.subplots(1, len(TAGS), figsize=(5 * len(TAGS), 3.6))
    for ax, (tag, label) in zip(axes, TAGS.items()):
        for name, curves in data.items():
            if tag in curves:
                c = curves[tag]
                ax.plot(np.asarray(c["steps"]) / 1e6, smooth(c["values"]), label=name)
        ax.set_xlabel("environment steps (millions)")
        ax.set_title(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    out.with_suffix(".json").write_text(json.dumps(data))
    return out
