"""PNG plots of an evaluation (matplotlib, Agg backend; no display needed).

``figure3.png``: the paper's Figure 3, imitation reward per frame over normalised time between
keys, policy against baseline (mean and interquartile band over all frames of all clips).
``reward_timeline.png``: reward per frame over time for the first clips.
``key_errors.png``: key-hit MPJPE per clip.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

COLORS = {"policy": "tab:blue", "baseline": "tab:orange"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(metrics: dict, role: str) -> str:
    return f"{role}: {metrics['controllers'][role]}"


def figure3(metrics: dict, results: dict, path: Path, bins: int = 30) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=120)
    centres = (np.arange(bins) + 0.5) / bins
    for role, r in results.items():
        phase, reward = np.concatenate(r["phase"]), np.concatenate(r["reward"])
        idx = np.minimum((phase * bins).astype(int), bins - 1)
        mean = np.array([reward[idx == b].mean() if np.any(idx == b) else np.nan
                         for b in range(bins)])
        q = np.array([np.percentile(reward[idx == b], [25, 75]) if np.any(idx == b)
                      else [np.nan, np.nan] for b in range(bins)])
        ax.plot(centres, mean, color=COLORS[role], label=_label(metrics, role))
        ax.fill_between(centres, q[:, 0], q[:, 1], color=COLORS[role], alpha=0.2)
    n = len(next(iter(results.values()))["reward"])
    ax.set(xlabel="normalised time between keys", ylabel="imitation reward per frame",
           xlim=(0, 1), ylim=(0, 1.02),
           title=f"keys every {metrics['interval_s']:g} s, {n} clips, pushes: {metrics['pushes']}")
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def reward_timeline(metrics: dict, results: dict, path: Path, clips: int = 4) -> None:
    plt = _plt()
    names = [c["clip"] for c in next(iter(results.values()))["per_clip"]][:clips]
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.6 * len(names) + 0.6), dpi=110,
                             squeeze=False)
    for i, name in enumerate(names):
        ax = axes[i, 0]
        for role, r in results.items():
            reward = r["reward"][i]
            ax.plot(np.arange(len(reward)) / 30.0, reward, color=COLORS[role], lw=1,
                    label=role if i == 0 else None)
            fall = r["per_clip"][i]["fall_time_s"]
            if fall is not None:
                ax.axvline(fall, color=COLORS[role], ls="--", lw=0.8)
        for t in np.arange(0, len(reward) / 30.0, metrics["interval_s"]):
            ax.axvline(t, color="grey", lw=0.4, alpha=0.5)
        ax.set(ylim=(0, 1.02), ylabel="reward")
        ax.set_title(name, fontsize=8)
    axes[-1, 0].set_xlabel("time (s); grey: keys, dashed: fall")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def key_errors(metrics: dict, results: dict, path: Path) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 3.2), dpi=110)
    width = 0.8 / len(results)
    for j, (role, r) in enumerate(results.items()):
        vals = [c["key_mpjpe_m"] * 100 for c in r["per_clip"]]
        ax.bar(np.arange(len(vals)) + j * width, vals, width, color=COLORS[role], label=role)
    ax.set(ylabel="key-hit MPJPE (cm)", xlabel="clip")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_plots(metrics: dict, results: dict, out: Path) -> list[str]:
    files = {"figure3.png": figure3, "reward_timeline.png": reward_timeline,
             "key_errors.png": key_errors}
    for name, fn in files.items():
        fn(metrics, results, out / name)
    return [str(out / n) for n in files]
