"""Compare training runs at equal env steps and at equal training wall time.

    python scripts/ppo_ab_compare.py e5=runs/a/last.pt e2=runs/b/last.pt [--marks 4]

Each checkpoint's history (one row per PPO iteration) gives, at ``marks`` points up to the
shortest run's steps and wall time, the mean imitation reward per step and the fall rate over
the tenth before the point. Runs compared per wall second must have run side by side on the
same cores (training log, 2026-12-23).
"""

from __future__ import annotations

import argparse

import numpy as np

from trainer.checkpoint import load_checkpoint


def _mean(history, idx, key) -> float:
    return float(np.mean([history[i][key] for i in idx])) if len(idx) else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="NAME=CHECKPOINT (.pt with a history)")
    ap.add_argument("--marks", type=int, default=4)
    args = ap.parse_args()
    runs = {}
    for item in args.runs:
        name, _, path = item.partition("=")
        h = load_checkpoint(path)["history"]
        wall_s = np.cumsum([r["collect_s"] + r["learn_s"] for r in h])
        steps = np.cumsum([r["steps"] for r in h])
        runs[name] = (h, wall_s, steps)
        print(f"{name}: {len(h)} iterations, {steps[-1] / 1e6:.2f} M steps, "
              f"{wall_s[-1] / 60:.0f} min")
    for axis, unit in ((2, "M steps"), (1, "min")):
        end = min(r[axis][-1] for r in runs.values())
        print(f"at equal {unit.split()[-1]} (imitation per step / falls):")
        for frac in np.arange(1, args.marks + 1) / args.marks:
            cells = []
            for name, run in runs.items():
                h, x = run[0], run[axis]
                idx = np.nonzero((x > (frac - 0.1) * end) & (x <= frac * end))[0]
                cells.append(f"{name} {_mean(h, idx, 'mean_imitation_reward'):.4f} / "
                             f"{100 * _mean(h, idx, 'fall_rate'):.0f} %")
            at = frac * end / (1e6 if axis == 2 else 60)
            print(f"  {at:.2f} {unit}: " + "   ".join(cells))


if __name__ == "__main__":
    main()
