"""The shipped policy's quality gates checked against two ``trainer evaluate`` runs.

``gate_rows(no_pushes, pushes)`` takes the two ``metrics.json`` dicts (keys every 1 s, clips
of at least 3 s, one without and one with random pushes) and returns one row per gate: the
policy's figure, the gate, the aim, and whether each is met. ``markdown`` renders them.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GateRow:
    figure: str
    value: float
    unit: str
    gate: float
    aim: float
    higher_is_better: bool = False

    def meets(self, bound: float) -> bool:
        return self.value >= bound if self.higher_is_better else self.value <= bound

    @property
    def gate_met(self) -> bool:
        return self.meets(self.gate)

    @property
    def aim_met(self) -> bool:
        return self.meets(self.aim)


def gate_rows(no_pushes: dict, pushes: dict) -> list[GateRow]:
    p, b = no_pushes["policy"]["aggregate"], no_pushes["baseline"]["aggregate"]
    pp = pushes["policy"]["aggregate"]
    ratio = p["mean_reward"] / max(b["mean_reward"], 1e-12)
    skate = p["foot_skate_mm_per_frame"] / max(p["mocap_foot_skate_mm_per_frame"], 1e-12)
    return [
        GateRow("fall rate, no pushes", 100 * p["fall_rate"], "%", 5.0, 0.0),
        GateRow("fall rate, random pushes", 100 * pp["fall_rate"], "%", 15.0, 2.0),
        GateRow("key-hit MPJPE", 100 * p["key_mpjpe_m"], "cm", 10.0, 5.0),
        GateRow("in-between MPJPE", 100 * p["inbetween_mpjpe_m"], "cm", 15.0,
                100 * p["slerp_inbetween_mpjpe_m"]),
        GateRow("mean per-frame imitation reward / baseline's", ratio, "×", 1.3, 2.0, True),
        GateRow("foot skate in contact / mocap's", skate, "×", 1.5, 1.1),
        GateRow("penetration (mean)", p["penetration_mean_mm"], "mm", 10.0, 3.0),
    ]


def markdown(rows: list[GateRow]) -> str:
    lines = ["| figure | policy | gate | met | aim | met |", "|---|---|---|---|---|---|"]
    for r in rows:
        cmp = "≥" if r.higher_is_better else "≤"
        lines.append(f"| {r.figure} | {r.value:.3g} {r.unit} | {cmp} {r.gate:.3g} | "
                     f"{'yes' if r.gate_met else 'no'} | {cmp} {r.aim:.3g} | "
                     f"{'yes' if r.aim_met else 'no'} |")
    return "\n".join(lines)
