"""Markdown rows of docs/results.md's physics table from `trainer evaluate` folders.

    python scripts/results_table.py "no pushes=docs/results/lead_no_pushes" ...

One row per controller evaluated in each folder (policy, then baseline), columns as the
results page's table; stdlib only, so any Python runs it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HEADER = ("| run | controller | reference | assist | clips | falls | mean fall time s | "
          "key MPJPE cm | key root err cm | in-between MPJPE cm (slerp) | mean imitation reward | "
          "foot skate mm/frame (mocap) | penetration mm | float mm | jerk m/s³ | wall s/clip |")


def _num(value, fmt: str) -> str:
    return "None" if value is None else format(value, fmt)


def rows(name: str, folder: Path) -> list[str]:
    metrics = json.loads((folder / "metrics.json").read_text())
    out = []
    for role in ("policy", "baseline"):
        if not isinstance(metrics.get(role), dict):
            continue
        a = metrics[role]["aggregate"]
        controller = metrics["controllers"][role].removeprefix("policy ")
        out.append(
            f"| {name} | {controller} | {metrics['reference']} | {metrics['assist']:g} | "
            f"{a['clips']} | {a['fall_rate']:.0%} | {_num(a.get('fall_time_s'), '.2f')} | "
            f"{a['key_mpjpe_m'] * 100:.1f} | {a['key_root_error_m'] * 100:.1f} | "
            f"{a['inbetween_mpjpe_m'] * 100:.1f} ({a['slerp_inbetween_mpjpe_m'] * 100:.1f}) | "
            f"{a['mean_reward']:.4f} | {a['foot_skate_mm_per_frame']:.1f} "
            f"({a['mocap_foot_skate_mm_per_frame']:.1f}) | {a['penetration_mean_mm']:.2f} | "
            f"{a['float_mean_mm']:.1f} | {a['jerk_m_per_s3']:.0f} | {a['wall_time_s']:.2f} |")
    return out


def main(argv: list[str]) -> int:
    if not argv or any("=" not in a for a in argv):
        print(__doc__.strip(), file=sys.stderr)
        return 2
    print(HEADER)
    print("|" + "---|" * HEADER.count(" | ") + "---|")
    for arg in argv:
        name, folder = arg.split("=", 1)
        print("\n".join(rows(name, Path(folder))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
