"""Whole plans per clip under four rules, composed from the single-seed runs.

Run from the repository root: python docs/results/planner/plans/compose.py
Each plan is its seed's single-seed run bit for bit (``tests/test_planner.py``), so the option's
row is the kept plan's row, with the physics steps and wall time of every plan made:

- ``plans/default/``: the default, ``--restarts 2 --fall-restarts 2``: a second plan where the
  first fell or misses the keys by more than 10 cm, then further plans while every plan fell;
- ``plans/restarts3/``: ``--restarts 3 --fall-restarts 0``: a third plan where the best of two
  fell or misses by more than 10 cm;
- ``restarts2/above_10cm/``: ``--restarts 2 --fall-restarts 0``;
- ``restarts2/always/``: ``--restarts 2 --fall-restarts 0 --restart-above 0``: two plans on
  every clip.

Seeds 0 and 1 ran on every clip; seed 2 where either rule needs it (``seed2/``,
``validation_ds1/``); the script stops if a needed plan was not run. The pushed set's later
plans meet seed 0's pushes (``--random-pushes 0``). Writes ``planner_eval.py``-style files.
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, "scripts")
from planner_eval import summary  # noqa: E402

HERE = Path("docs/results/planner")
RULES = {  # folder: (restarts, fall_restarts, restart_above_m)
    "plans/default": (2, 2, 0.10), "plans/restarts3": (3, 0, 0.10),
    "restarts2/above_10cm": (2, 0, 0.10), "restarts2/always": (2, 0, 0.0)}
SETS = {  # name: the files of seeds 0, 1, 2 (seed 2's may be several)
    "heldout_styles": ("heldout_styles.json", "seed1/heldout_styles.json",
                       ["seed2/heldout_styles_remaining.json"]),
    "heldout_styles_ds1": ("heldout_styles_ds1.json", "seed1/heldout_styles_ds1.json",
                           ["seed2/heldout_styles_ds1_remaining.json"]),
    "cmu": ("cmu.json", "seed1/cmu.json", ["seed2/cmu_a.json", "seed2/cmu_b.json"]),
    "heldout_styles_pushes": ("heldout_styles_pushes.json",
                              "seed1/heldout_styles_pushes_under_seed0_pushes.json",
                              ["seed2/heldout_styles_pushes_under_seed0_pushes.json"]),
    "validation": ("validation550/validation_seed0.json", "validation550/validation_seed1.json",
                   ["seed2/validation_remaining.json"]),
    "validation_ds1": ("validation_ds1/seed0.json", "validation_ds1/seed1.json",
                       ["validation_ds1/seed2.json"]),
}


def _rank(plan: dict) -> tuple[bool, float]:
    return bool(plan["fell"]), plan["key_mpjpe_m"]


def composed(by_seed: list[dict], clip: str, restarts: int, fall_restarts: int,
             above_m: float) -> dict:
    """The option's row for one clip (``engine._best_plan``'s rule); ``by_seed`` maps each
    seed's clip names to their rows."""
    plans = [by_seed[0][clip]]
    while True:
        best = min(plans, key=_rank)
        if not best["fell"] and best["key_mpjpe_m"] <= above_m:
            break
        if len(plans) >= (restarts + fall_restarts if best["fell"] else restarts):
            break
        if len(plans) >= len(by_seed) or clip not in by_seed[len(plans)]:
            raise SystemExit(f"{clip}: seed {len(plans)} is needed and was not run")
        plans.append(by_seed[len(plans)][clip])
    if len(plans) == 1:
        return plans[0]
    kept = min(range(len(plans)), key=lambda i: _rank(plans[i]))
    return {**plans[kept], "restart_kept": kept,
            "restarts": [{"seed": i, "fell": bool(p["fell"]), "key_mpjpe_m": p["key_mpjpe_m"],
                          "physics_steps": p["physics_steps"]} for i, p in enumerate(plans)],
            "physics_steps": sum(p["physics_steps"] for p in plans),
            "wall_s": sum(p["wall_s"] for p in plans)}


def _rows(files: list[str]) -> dict:
    return {r["clip"]: r for f in files for r in json.loads((HERE / f).read_text())["rows"]}


if __name__ == "__main__":
    for rule, (restarts, fall_restarts, above_m) in RULES.items():
        out_dir = HERE / rule
        out_dir.mkdir(exist_ok=True)
        for name, (a, b, c) in SETS.items():
            first = json.loads((HERE / a).read_text())
            seeds = [[a], [b], c][:restarts + fall_restarts]
            by_seed = [_rows(files) for files in seeds]
            rows = [composed(by_seed, r["clip"], restarts, fall_restarts, above_m)
                    for r in first["rows"]]
            out = {"config": {**first["config"], "restarts": restarts,
                              "fall_restarts": fall_restarts, "restart_above_m": above_m,
                              "composed_from": sum(seeds, [])},
                   "rows": rows, "summary": summary(rows)}
            (out_dir / f"{name}.json").write_text(json.dumps(out, indent=1) + "\n")
            s = out["summary"]
            plans = [len(r.get("restarts", [1])) for r in rows]
            print(f"{rule} {name}: {s['clips']} clips, falls {s['falls']}, "
                  f"keys {s['key_mpjpe_cm']:.1f} cm, root {s['key_root_error_cm']:.1f}, "
                  f"jerk {s['jerk_over_mocap']:.2f}, skate {s['skate_over_mocap']:.2f}, "
                  f"in-between {s['inbetween_over_slerp']:.3f}, "
                  f"deepest {s['max_penetration_mm']:.1f} mm, "
                  f"physics {s['physics_steps_per_motion_s'] / 1e3:.0f} k/motion-s, "
                  f"plans {sum(plans)} ({plans.count(2)} clips 2, {plans.count(3)} clips 3)")
