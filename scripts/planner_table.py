"""The planner's gates and per-clip tables (markdown) from ``planner_eval.py`` JSON files.

    python scripts/planner_table.py NAME=RESULTS.json ... [--pushes NAME=RESULTS.json ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

GATES = (  # (summary key, label, gate, format)
    ("key_mpjpe_cm", "key-hit MPJPE", 8.0, "{:.1f} cm"),
    ("key_root_error_cm", "key root position error", 8.0, "{:.1f} cm"),
    ("inbetween_over_slerp", "in-between MPJPE / slerp's", 1.3, "{:.3f}"),
    ("skate_over_mocap", "foot skate / mocap's", 1.5, "{:.2f}"),
    ("jerk_over_mocap", "jerk / mocap's", 1.5, "{:.2f}"),
    ("mean_penetration_mm", "penetration (mean per frame, soles below the floor)", 5.0,
     "{:.1f} mm"),
    ("max_penetration_mm", "penetration (deepest contact of the clip)", 5.0, "{:.1f} mm"),
)


def _verdict(value: float, gate: float) -> str:
    return "holds" if value <= gate else "**fails**"


def gates(sets: dict[str, dict], pushed: dict[str, dict]) -> str:
    names = list(sets)
    out = ["| figure | gate | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]

    def falls_row(label: str, gate: float, data: dict[str, dict]) -> str:
        cells = []
        for n in names:
            s = data.get(n, {}).get("summary")
            cells.append("—" if s is None else
                         f"{s['falls']}/{s['clips']}: {_verdict(s['falls'] / s['clips'], gate)}")
        return f"| {label} | ≤ {gate:.0%} | " + " | ".join(cells) + " |"

    out.append(falls_row("falls, no pushes", 0.02, sets))
    out.append(falls_row("falls, random pushes", 0.10, pushed))
    for key, label, gate, fmt in GATES:
        cells = [f"{fmt.format(sets[n]['summary'][key])}: {_verdict(sets[n]['summary'][key], gate)}"
                 if key in sets[n]["summary"] else "—" for n in names]
        out.append(f"| {label} | ≤ {fmt.format(gate)} | " + " | ".join(cells) + " |")
    cells = [f"{sets[n]['summary']['physics_steps_per_motion_s']:.0f}" for n in names]
    out.append("| physics steps per second of motion | — | " + " | ".join(cells) + " |")
    return "\n".join(out)


def per_clip(data: dict) -> str:
    out = ["| clip | s | falls at | key MPJPE cm | key root cm | in-between cm (slerp) | "
           "skate mm/frame (mocap) | jerk m/s³ (mocap) | penetration mean / deepest mm | "
           "backtracks | key replans | wall s |", "|---" * 12 + "|"]
    for r in data["rows"]:
        falls = ", ".join(f"{t:.1f}" for t in r["fall_times_s"]) or "—"
        out.append(
            f"| {r['clip']} | {r['duration_s']:.0f} | {falls} | {100 * r['key_mpjpe_m']:.1f} | "
            f"{100 * r['key_root_error_m']:.1f} | {100 * r['inbetween_mpjpe_m']:.1f} "
            f"({100 * r['slerp_inbetween_mpjpe_m']:.1f}) | {r['skate_mm_per_frame']:.1f} "
            f"({r['mocap_skate_mm_per_frame']:.1f}) | {r['jerk_m_per_s3']:.0f} "
            f"({r['mocap_jerk_m_per_s3']:.0f}) | {_penetration(r)} | "
            f"{r['backtracks']} | {r.get('key_retries', 0)} | {r['wall_s']:.0f} |")
    return "\n".join(out)


def _penetration(row: dict) -> str:
    mean = row.get("penetration_mm_mean")
    return ("" if mean is None else f"{mean:.1f} / ") + f"{row['max_penetration_mm']:.1f}"


def _named(items: list[str]) -> dict[str, dict]:
    out = {}
    for item in items:
        name, _, path = item.partition("=")
        out[name] = json.loads(Path(path).read_text())
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sets", nargs="+", metavar="NAME=FILE")
    p.add_argument("--pushes", nargs="*", default=[], metavar="NAME=FILE")
    args = p.parse_args(argv)
    sets, pushed = _named(args.sets), _named(args.pushes)
    print(gates(sets, pushed))
    for name, data in {**sets, **{f"{k}, random pushes": v for k, v in pushed.items()}}.items():
        print(f"\n#### {name}, per clip\n\n{per_clip(data)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
