"""Two whole plans per clip (``--restarts 2``), composed from the seed-0 and seed-1 runs.

Run from the repository root: python docs/results/planner/restarts2/compose.py
The planner is deterministic per seed and ``--restarts 2 --seed 0`` plans seeds 0 and 1 and
keeps the plan whose key MPJPE (the figure these files hold) is lower, a fall always losing:
so each composed row is the row of the seed the option keeps, exactly, with the physics steps
and wall time of both plans. The pushed set is not composed: its random pushes are drawn with
the seed, so its seed-1 runs met other pushes. Writes one ``planner_eval.py``-style file per
set beside this script (``scripts/planner_table.py`` tables them).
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
    "validation": ("validation550/validation_seed0.json", "validation550/validation_seed1.json"),
}


def composed(first: dict, second: dict) -> dict:
    plans = [first, second]
    kept = min((0, 1), key=lambda i: (bool(plans[i]["fell"]), plans[i]["key_mpjpe_m"]))
    return {**plans[kept], "restart_kept": kept,
            "restarts": [{"seed": i, "fell": bool(p["fell"]), "key_mpjpe_m": p["key_mpjpe_m"],
                          "physics_steps": p["physics_steps"]} for i, p in enumerate(plans)],
            "physics_steps": sum(p["physics_steps"] for p in plans),
            "wall_s": sum(p["wall_s"] for p in plans)}


for name, (a, b) in SETS.items():
    first, second = (json.loads((HERE / f).read_text()) for f in (a, b))
    by_clip = {r["clip"]: r for r in second["rows"]}
    rows = [composed(r, by_clip[r["clip"]]) for r in first["rows"]]
    out = {"config": {**first["config"], "restarts": 2, "composed_from": [a, b]},
           "rows": rows, "summary": summary(rows)}
    (HERE / "restarts2" / f"{name}.json").write_text(json.dumps(out, indent=1) + "\n")
    s = out["summary"]
    print(f"{name}: {s['clips']} clips, falls {s['falls']}, keys {s['key_mpjpe_cm']:.1f} cm, "
          f"root {s['key_root_error_cm']:.1f}, jerk {s['jerk_over_mocap']:.2f}, "
          f"skate {s['skate_over_mocap']:.2f}, in-between {s['inbetween_over_slerp']:.3f}, "
          f"deepest {s['max_penetration_mm']:.1f} mm, "
          f"seed 1 kept on {sum(r['restart_kept'] for r in rows)}")
