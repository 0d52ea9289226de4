"""Markdown table of kinematic models beside slerp and the mocap, set by set, from the
``metrics.json`` files that ``python -m trainer kinematic evaluate ... --set ... --cmu ...``
wrote (held-out styles and CMU reported separately).

    python scripts/kinematic_table.py shipped=runs/eval_shipped/metrics.json \
        new=runs/eval_new/metrics.json [--sets heldout_styles cmu ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROWS = (("mpjpe_cm", "in-between MPJPE, cm", "{:.2f}"), ("L2P", "L2P", "{:.3f}"),
        ("L2Q", "L2Q", "{:.3f}"), ("skate_mm_per_frame", "foot skate, mm/frame", "{:.1f}"),
        ("jerk_m_per_s3", "jerk, m/s³", "{:.0f}"))


def table(runs: dict[str, dict], sets: list[str]) -> str:
    first = next(iter(runs.values()))
    lines = []
    for s in sets:
        ev0 = first["sets"][s]
        lines += [f"**{s}** ({ev0['clips']} clips, {ev0['gaps']} gaps of 1 s)", "",
                  "| figure | " + " | ".join(runs) + " | slerp | mocap |",
                  "|---|" + "---|" * (len(runs) + 2)]
        for key, label, fmt in ROWS:
            cells = [fmt.format(r["sets"][s]["methods"]["model"][key]) for r in runs.values()]
            for m in ("slerp", "truth"):
                v = ev0["methods"][m].get(key)
                cells.append(fmt.format(v) if v is not None else "—")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("| MPJPE / slerp's | " + " | ".join(
            f"{r['gates_issue_13'][s]['mpjpe_over_slerp']:.2f}" for r in runs.values())
            + " | 1 | — |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", metavar="NAME=METRICS_JSON")
    p.add_argument("--sets", nargs="+", default=None)
    args = p.parse_args()
    runs = {}
    for item in args.runs:
        name, _, path = item.partition("=")
        runs[name] = json.loads(Path(path).read_text())["kinematic"]
    sets = args.sets or list(next(iter(runs.values()))["sets"])
    print(table(runs, sets))


if __name__ == "__main__":
    main()
