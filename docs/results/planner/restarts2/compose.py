"""Two whole plans per clip, composed from the seed-0 and seed-1 runs, under two rules.

Run from the repository root: python docs/results/planner/restarts2/compose.py
The planner is deterministic per seed, and ``--restarts 2 --seed 0`` plans seed 0, then seed 1
where the first plan fell or misses the keys by more than ``--restart-above`` (key MPJPE, the
figure these files hold), and keeps the lower key MPJPE, a fall always losing. So each
composed row is the row of the plan the option keeps, exactly, with the physics steps and wall
time of the plans it made. Two rules, one folder each beside this script:

- ``always/``: ``--restart-above 0``, two plans on every clip;
- ``above_10cm/``: the default, a second plan only where the first misses by more than 10 cm.

The pushed set's second plans must meet the first's pushes (random pushes are drawn with the
seed): ``seed1/heldout_styles_pushes_under_seed0_pushes.json`` holds seed 1's plans under seed
0's pushes. Writes ``planner_eval.py``-style files (``scripts/planner_table.py`` tables them).
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, "scripts")
from planner_eval import summary  # noqa: E402

HERE = Path("docs/results/planner")
SETS = {  # name: (seed 0, seed 1)
    "heldout_styles": ("heldout_styles.json", "seed1/heldout_styles.json"),
    "heldout_styles_ds1": ("heldout_styles_ds1.json", "seed1/heldout_styles_ds1.json"),
    "cmu": ("cmu.json", "seed1/cmu.json"),
    "heldout_styles_pushes": ("heldout_styles_pushes.json",
                              "seed1/heldout_styles_pushes_under_seed0_pushes.json"),
    "validation": ("validation550/validation_seed0.json", "validation550/validation_seed1.json"),
    "validation_ds1": ("validation_ds1/seed0.json", "validation_ds1/seed1.json"),
}
RULES = {"always": 0.0, "above_10cm": 0.10}


def composed(first: dict, second: dict, above_m: float) -> dict:
    if not first["fell"] and first["key_mpjpe_m"] <= above_m:
        return first
    plans = [first, second]
    kept = min((0, 1), key=lambda i: (bool(plans[i]["fell"]), plans[i]["key_mpjpe_m"]))
    return {**plans[kept], "restart_kept": kept,
            "restarts": [{"seed": i, "fell": bool(p["fell"]), "key_mpjpe_m": p["key_mpjpe_m"],
                          "physics_steps": p["physics_steps"]} for i, p in enumerate(plans)],
            "physics_steps": sum(p["physics_steps"] for p in plans),
            "wall_s": sum(p["wall_s"] for p in plans)}


for rule, above_m in RULES.items():
    (HERE / "restarts2" / rule).mkdir(exist_ok=True)
    for name, (a, b) in SETS.items():
        first, second = (json.loads((HERE / f).read_text()) for f in (a, b))
        by_clip = {r["clip"]: r for r in second["rows"]}
        rows = [composed(r, by_clip[r["clip"]], above_m) for r in first["rows"]]
        out = {"config": {**first["config"], "restarts": 2, "restart_above_m": above_m,
                          "composed_from": [a, b]},
               "rows": rows, "summary": summary(rows)}
        (HERE / "restarts2" / rule / f"{name}.json").write_text(json.dumps(out, indent=1) + "\n")
        s = out["summary"]
        print(f"{rule} {name}: {s['clips']} clips, falls {s['falls']}, "
              f"keys {s['key_mpjpe_cm']:.1f} cm, root {s['key_root_error_cm']:.1f}, "
              f"jerk {s['jerk_over_mocap']:.2f}, skate {s['skate_over_mocap']:.2f}, "
              f"in-between {s['inbetween_over_slerp']:.3f}, "
              f"deepest {s['max_penetration_mm']:.1f} mm, "
              f"physics {s['physics_steps_per_motion_s'] / 1e3:.0f} k/motion-s, "
              f"second plans {sum('restarts' in r for r in rows)}, "
              f"seed 1 kept {sum(r.get('restart_kept', 0) for r in rows)}")
