"""The default planner (a guided first plan, then the unguided plans) composed from runs.

Run from the repository root: python docs/results/planner/guided_first/compose.py
The guided first plan is, bit for bit, the guided planner's one-plan run (tested in
``tests/test_planner.py``): ``scripts/planner_eval.py CLIPS --guide --samples 275 --restarts 1
--fall-restarts 0`` with the shipped policy, here as ``guided_first/one_plan/<set>.json`` (the
pushed set with ``--random-pushes 0``). Where it stands within 10 cm of the keys it is the
default's plan; else the unguided plans follow (``plans/default/<set>.json``, composed from
single-seed runs) and the closer of the two results is kept, a fall always losing. Writes
``guided_first/default/<set>.json``.
"""

import json
import sys
from pathlib import Path

sys.path.insert(0, "scripts")
from planner_eval import summary  # noqa: E402

HERE = Path("docs/results/planner")
ABOVE_M = 0.10  # PlannerConfig.restart_above_m
SETS = ("validation", "heldout_styles", "heldout_styles_ds1", "cmu", "heldout_styles_pushes")


def _rank(row: dict) -> tuple[bool, float]:
    return bool(row["fell"]), row["key_mpjpe_m"]


def composed(guided: dict, unguided: dict) -> dict:
    """The default's row for one clip (``engine._best_plan``'s rule)."""
    if _rank(guided) <= (False, ABOVE_M):
        return guided
    plans = [{"seed": 0, "fell": bool(guided["fell"]), "key_mpjpe_m": guided["key_mpjpe_m"],
              "physics_steps": guided["physics_steps"], "guided": True}]
    plans += unguided.get("restarts", [{k: unguided[k] for k in
                                        ("fell", "key_mpjpe_m", "physics_steps")} | {"seed": 0}])
    kept = guided if _rank(guided) <= _rank(unguided) else unguided
    return {**kept, "restarts": plans,
            "restart_kept": 0 if kept is guided else 1 + unguided.get("restart_kept", 0),
            "physics_steps": guided["physics_steps"] + unguided["physics_steps"],
            "wall_s": guided["wall_s"] + unguided["wall_s"]}


if __name__ == "__main__":
    (HERE / "guided_first" / "default").mkdir(exist_ok=True)
    for name in SETS:
        first = json.loads((HERE / "guided_first" / "one_plan" / f"{name}.json").read_text())
        after = {r["clip"]: r for r in json.loads(
            (HERE / "plans" / "default" / f"{name}.json").read_text())["rows"]}
        rows = [composed(r, after[r["clip"]]) for r in first["rows"]]
        out = {"config": {**first["config"], "guided_first": True,
                          "composed_from": [f"guided_first/one_plan/{name}.json",
                                            f"plans/default/{name}.json"]},
               "rows": rows, "summary": summary(rows)}
        (HERE / "guided_first" / "default" / f"{name}.json").write_text(
            json.dumps(out, indent=1) + "\n")
        s = out["summary"]
        kept = sum(r.get("restart_kept", 0) == 0 for r in rows)
        print(f"{name}: {s['clips']} clips, falls {s['falls']}, keys {s['key_mpjpe_cm']:.1f} cm, "
              f"root {s['key_root_error_cm']:.1f}, jerk {s['jerk_over_mocap']:.2f}, skate "
              f"{s['skate_over_mocap']:.2f}, in-between {s['inbetween_over_slerp']:.3f}, deepest "
              f"{s['max_penetration_mm']:.1f} mm, mean {s['mean_penetration_mm']:.1f} mm, physics "
              f"{s['physics_steps_per_motion_s'] / 1e3:.0f} k/motion-s, guided plan kept on "
              f"{kept}")
