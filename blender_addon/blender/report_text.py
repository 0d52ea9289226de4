"""A bake's report in scene terms (frames, cm, body weights) and the lines that show it.

``physics_summary`` and ``kinematic_summary`` make the dict stored in the armature's
``report_json`` and written by the batch script; ``report_lines`` is what the panel draws and
``done_message`` / ``outcome`` / ``warnings`` what the operator and the batch script print.
No bpy.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass


@dataclass(frozen=True)
class Line:
    text: str
    alert: bool = False
    icon: str = "NONE"


def _frame(first_frame: float, t_s: float, fps: float) -> float:
    return round(first_frame + t_s * fps, 2)


def _frames(frames) -> str:
    return ", ".join(f"{f:g}" for f in frames)


REFERENCE_TEXT = {"slerp": "slerp of the keys", "kinematic": "learned motion (kinematic model)"}


def physics_summary(report: dict, first_frame: float, fps: float, reference: str = "slerp",
                    observation: str | None = None, reference_warnings: list[str] = ()) -> dict:
    """The engine report (``InbetweenReport.to_dict()``): per-key error (cm) by frame, falls by
    frame, the assist used and its cost, and the feasibility of each key interval (its frames
    are the scene frames the bake gave the engine); the dense reference asked for, whether the
    controller followed it (a keys-only policy does not: ``observation`` "keys") and its
    warnings."""
    keys = [{"frame": _frame(first_frame, k["time_s"], fps),
             "error_cm": round(100 * k["mpjpe_m"], 1),
             "root_error_cm": round(100 * k["root_error_m"], 1)} for k in report["keys"]]
    feasibility = [{"start_frame": f["start_frame"], "end_frame": f["end_frame"],
                    "reached": f["reached"], "mean_assist_bw": round(f["mean_assist_bw"], 3),
                    "peak_assist_bw": round(f["peak_assist_bw"], 3),
                    "suggestion": f["suggestion"]} for f in report["feasibility"]]
    return {
        "mode": "physics", "controller": report["controller"], "seed": report["seed"],
        "reference": reference, "reference_followed": observation != "keys",
        "reference_warnings": list(reference_warnings),
        "wall_time_s": round(report["wall_time_s"], 3),
        "mean_key_error_cm": round(100 * report["mean_key_mpjpe_m"], 1),
        "fall_frames": [round(first_frame + t * fps, 1) for t in report["fall_times_s"]],
        "pushes": len(report["pushes"]), "keys": keys,
        "assist": float(report["assist"]),
        "assist_mean_bw": round(report["assist_mean_bw"], 3),
        "assist_peak_bw": round(report["assist_peak_bw"], 3),
        "feasibility": feasibility,
        "unreached_key_frames": [f["end_frame"] for f in feasibility if not f["reached"]],
        "infeasible_key_frames": list(report["infeasible_key_frames"]),
        "planner": dict(report["planner"]) if "planner" in report else None,
        "carried_frames": _spans(report.get("carried_by_assist_s", []), first_frame, fps),
        "tilted_frames": _spans(report.get("trunk_tilted_s", []), first_frame, fps),
    }


def _spans(spans_s, first_frame: float, fps: float) -> list[tuple[float, float]]:
    return [(_frame(first_frame, a, fps), _frame(first_frame, b, fps)) for a, b in spans_s]


def kinematic_summary(model_name: str, model_time_s: float, warnings: list[str],
                      key_frames) -> dict:
    """A kinematic preview: it passes through the keys exactly, so only its time and warnings."""
    return {"mode": "kinematic", "controller": model_name,
            "model_time_s": round(float(model_time_s), 4),
            "wall_time_s": round(float(model_time_s), 4), "warnings": list(warnings),
            "key_frames": [float(f) for f in key_frames], "fall_frames": [], "keys": []}


def warnings(summary: dict) -> list[str]:
    """What deserves a warning: the feasibility suggestions, or the kinematic model's notes."""
    if summary.get("mode") == "kinematic":
        return list(summary["warnings"])
    return list(summary.get("reference_warnings", ())) + _suggestions(summary)


def _suggestions(summary: dict) -> list[str]:
    return [f["suggestion"] for f in summary["feasibility"] if f["suggestion"]]


def reference_line(summary: dict) -> str:
    ref = summary.get("reference", "slerp")
    text = f"reference: {REFERENCE_TEXT.get(ref, ref)}"
    return text if summary.get("reference_followed", True) else (
        text + " (not used: the policy sees the keys only)")


def planner_line(summary: dict) -> str:
    p = summary["planner"]
    second = ""
    if p.get("refine_samples_per_segment"):
        second = (f", a second pass of {p['refine_samples_per_segment']} "
                  f"({'kept' if p.get('refined') else 'not kept'})")
    if p.get("restarts"):
        fell = all(r["fell"] for r in p["restarts"])
        guided = " (the first guided by the policy)" if p["restarts"][0].get("guided") else ""
        second += (f", {len(p['restarts'])} plans{guided} (plan {p['restart_kept'] + 1} kept: "
                   f"{'every plan fell' if fell else 'the standing plan closest to the keys'})")
    elif p.get("guide"):
        second += ", guided by the policy"
    return (f"planner: {p['samples_per_segment']} samples, {p['kept_states']} kept per 0.1 s"
            f"{second}; "
            f"{p['backtracks']} backtracks, {p.get('key_retries', 0)} keys replanned; "
            f"{p['physics_steps'] / 1e6:.2f} M physics steps")


def assist_line(summary: dict) -> str:
    if summary["assist"] == 0.0:
        return "assist 0 (fully physical)"
    return (f"assist {summary['assist']:.2f}: mean {summary['assist_mean_bw']:.2f}, peak "
            f"{summary['assist_peak_bw']:.2f} body weights")


def outcome(summary: dict, total_s: float) -> str:
    """What a bake gave, in one line (without the action's name)."""
    if summary.get("mode") == "kinematic":
        return (f"kinematic preview, no physics; model time {summary['model_time_s']:.3f} s; "
                f"{total_s:.2f} s")
    falls = _frames(summary["fall_frames"]) or "none"
    bad = summary["infeasible_key_frames"]
    return (f"falls at frames {falls}; mean key error {summary['mean_key_error_cm']:.1f} cm; "
            f"{summary.get('reference', 'slerp')} reference; {assist_line(summary)}; "
            + (f"keys asking too much at frames {_frames(bad)}; " if bad else "")
            + f"{total_s:.2f} s")


def done_message(summary: dict, frames: int, total_s: float) -> str:
    """The line the operator reports after a bake."""
    return (f"baked {frames} frames into {summary['action']} ({summary['policy']}): "
            f"{outcome(summary, total_s)}")


def report_lines(summary: dict, width: int = 60) -> list[Line]:
    """The panel's report, long suggestions wrapped at ``width`` characters."""
    out = [Line(f"{summary['action']}: frames {summary['first_frame']:g}–"
                f"{summary['last_frame']:g}, {summary['wall_time_s']:.2f} s"),
           Line(summary["policy"])]
    if summary.get("mode") == "kinematic":
        out.append(Line(f"kinematic preview (no physics), model time "
                        f"{summary['model_time_s']:.3f} s", icon="TIME"))
        out += [Line(w, True, "ERROR") for w in _wrapped(summary["warnings"], width)]
        return out
    falls = _frames(summary["fall_frames"])
    out.append(Line(f"falls at frames {falls}", True, "ERROR") if falls
                else Line("no falls", icon="CHECKMARK"))
    for key, what in (("carried_frames", "carried by the assist"),
                      ("tilted_frames", "trunk leaning over 45°")):
        if summary.get(key):
            spans = ", ".join(f"{a:g}–{b:g}" for a, b in summary[key])
            out.append(Line(f"{what}: frames {spans}", True, "ERROR"))
    out.append(Line(f"mean key error {summary['mean_key_error_cm']:.1f} cm"))
    out.append(Line(reference_line(summary)))
    out += [Line(w, True, "ERROR") for w in _wrapped(summary.get("reference_warnings", []),
                                                      width)]
    if summary.get("planner"):
        out.append(Line(planner_line(summary), icon="TIME"))
    else:
        out.append(Line(assist_line(summary), icon="FORCE_FORCE"))
    if summary["unreached_key_frames"]:
        out.append(Line(f"keys not reached: frames {_frames(summary['unreached_key_frames'])}",
                        True, "ERROR"))
    if summary["infeasible_key_frames"]:
        out.append(Line(f"keys asking too much: frames "
                        f"{_frames(summary['infeasible_key_frames'])}", True, "ERROR"))
        out += [Line(t, True) for t in _wrapped(_suggestions(summary), width)]
    else:
        out.append(Line("every key within what a body can do", icon="CHECKMARK"))
    out += [Line(f"key {k['frame']:g}: {k['error_cm']:.1f} cm (root {k['root_error_cm']:.1f} cm)")
            for k in summary["keys"]]
    return out


def _wrapped(texts: list[str], width: int) -> list[str]:
    out = []
    for t in texts:
        out += textwrap.wrap(t, max(width, 20)) or [""]
    return out


def partial_key_lines(frames, joint_set, most: int = 4) -> list[str]:
    """One line per key that sets only some joints (``joint_set`` [K, J] bool), at most
    ``most`` and a count of the rest."""
    from ..core.skeleton import JOINT_NAMES

    partial = [k for k in range(len(frames)) if not all(joint_set[k])]
    lines = []
    for k in partial[:most]:
        names = [JOINT_NAMES[j] for j in range(len(JOINT_NAMES)) if joint_set[k][j]]
        lines.append(f"frame {frames[k]:g} keys {', '.join(names) or 'no joint'} only")
    if len(partial) > most:
        lines.append(f"and {len(partial) - most} more partial keys")
    return lines

