"""The held-out ds-2 figures of the second pass with its jerk cost, per clip and on the mean.

Run from the repository root: python docs/results/planner/refine550_jerk/compose.py
The two parts were run (2026-12-24) with the second plan kept when it tracked no worse; the
key slack (kept only if its mean key root error is at most 1 cm more than the first plan's) came
after, so the last line applies it to those runs: the first plan (the default's run, the same
motion: the planner is deterministic) where a kept second plan missed the keys by more.
"""

import json
from pathlib import Path

HERE = Path("docs/results/planner")


def rows(path: Path) -> dict:
    return {r["clip"]: r for r in json.loads(path.read_text())["rows"]}


def summary(name: str, got: list[dict]) -> None:
    def mean(key, scale=1.0):
        return sum(scale * r[key] for r in got) / len(got)

    def ratio(a, b):
        return sum(r[a] for r in got) / sum(r[b] for r in got)

    print(f"{name}: {len(got)} clips, falls {sum(bool(r['fell']) for r in got)}, "
          f"keys {mean('key_mpjpe_m', 100):.1f} cm, root {mean('key_root_error_m', 100):.1f}, "
          f"in-between/slerp {ratio('inbetween_mpjpe_m', 'slerp_inbetween_mpjpe_m'):.3f}, "
          f"jerk {ratio('jerk_m_per_s3', 'mocap_jerk_m_per_s3'):.2f}, "
          f"skate {ratio('skate_mm_per_frame', 'mocap_skate_mm_per_frame'):.2f}, "
          f"deepest {max(r['max_penetration_mm'] for r in got):.1f} mm, "
          f"physics {sum(r['physics_steps'] for r in got) / mean('duration_s') / len(got):.0f}"
          " steps per motion-s")


base = rows(HERE / "heldout_styles.json")
new = rows(HERE / "refine550_jerk/heldout_styles_part1.json")
new |= rows(HERE / "refine550_jerk/heldout_styles_part2.json")
shipped = []
print("| clip | kept? | key MPJPE cm | key root cm | jerk m/s³ | skate mm/frame | physics × |")
print("|---|---|---|---|---|---|---|")
for clip, b in base.items():
    n = new[clip]
    keep = n["refined"] and n["key_root_error_m"] <= b["key_root_error_m"] + 0.01
    s = n if keep or not n["refined"] else {**b, "physics_steps": n["physics_steps"]}
    shipped.append(s)
    why = "yes" if keep else ("no (key slack)" if n["refined"] else "no")
    print(f"| {clip[10:]} | {why} | {100 * b['key_mpjpe_m']:.1f} → {100 * s['key_mpjpe_m']:.1f} "
          f"| {100 * b['key_root_error_m']:.1f} → {100 * s['key_root_error_m']:.1f} "
          f"| {b['jerk_m_per_s3']:.0f} → {s['jerk_m_per_s3']:.0f} "
          f"| {b['skate_mm_per_frame']:.1f} → {s['skate_mm_per_frame']:.1f} "
          f"| {n['physics_steps'] / b['physics_steps']:.1f} |")
summary("one pass (the default)", list(base.values()))
summary("second pass without the jerk cost", list(rows(HERE / "refine550/heldout_styles.json")
                                                  .values()))
summary("jerk cost, kept when it tracks no worse (as run)", [new[c] for c in base])
summary("jerk cost, with the key slack (as shipped)", shipped)
