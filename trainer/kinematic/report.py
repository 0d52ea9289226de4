"""The results page's "Kinematic in-betweener" section (markdown) and its plot, from
``metrics.json``. Writing the section replaces only that section of an existing page. No torch
here."""

from __future__ import annotations

import json
from pathlib import Path

ROWS = (("L2Q", "L2Q (global quaternions) ↓", "{:.3f}"),
        ("L2P", "L2P (global positions, normalised) ↓", "{:.3f}"),
        ("NPSS", "NPSS (global quaternions) ↓", "{:.4f}"),
        ("mpjpe_cm", "mean joint position error, cm ↓", "{:.1f}"),
        ("skate_mm_per_frame", "foot skate, mm/frame of contacting feet ↓", "{:.2f}"),
        ("skate_ratio", "foot-skate ratio (share of frames) ↓", "{:.3f}"),
        ("penetration_mean_mm", "penetration, mean of the deepest foot joint, mm ↓", "{:.2f}"),
        ("penetration_max_mm", "penetration, largest, mm ↓", "{:.1f}"))


def plot(metrics: dict, path: str | Path) -> Path | None:
    """Mean joint position error over the gap's frames, model vs slerp (None without
    matplotlib)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    ev = metrics["evaluation"]
    fig, ax = plt.subplots(figsize=(5, 3), dpi=100)
    for m, errs in ev["mpjpe_cm_by_frame"].items():
        ax.plot(range(1, len(errs) + 1), errs, label=m)
    ax.set_xlabel(f"frame within the gap (keys every {ev['interval_s']:g} s at 30 fps)")
    ax.set_ylabel("mean joint position error (cm)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


SECTION = "## Kinematic in-betweener"
PLOT_NAME = "kinematic-error-over-gap.png"


def _commands(metrics: dict) -> list[str]:
    """The commands that made the figures: training (as logged), export, evaluation."""
    tr, cmds = metrics.get("training", {}), []
    for c in tr.get("commands", [tr["command"]] if "command" in tr else []):
        cmds.append(c)
    if "evaluate_command" in metrics:
        ckpt = f"{tr.get('out', 'runs/kinematic')}/model.pt"
        cmds.append(f"python -m trainer kinematic export --checkpoint {ckpt} --out "
                    f"{metrics['model']} --data {metrics.get('data', '...')}")
        cmds.append(metrics["evaluate_command"])
    return cmds


def markdown(metrics: dict, plot_name: str | None = None) -> str:
    ev, tr, sp = metrics["evaluation"], metrics.get("training", {}), metrics.get("speed", {})
    m = ev["methods"]
    lines = [SECTION, "",
             f"Validation split: {ev['clips']} clips, {ev['gaps']} gaps, keys every "
             f"{ev['interval_s']:g} s (a {ev['gap_frames']}-frame gap, "
             f"{ev['gap_frames'] - 1} transition frames each). Model: `{metrics['model']}` run "
             "by the core's ONNX Runtime runner; slerp: the same keys, root linear, rotations "
             "slerped. Written by `python -m trainer kinematic evaluate`.", "",
             "| metric | model | slerp | ground truth |", "|---|---|---|---|"]
    for key, label, fmt in ROWS:
        cells = [fmt.format(m[x][key]) if key in m[x] else "—" for x in ("model", "slerp",
                                                                        "truth")]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    acc = metrics["acceptance"]
    lines += ["", "Acceptance: " + "; ".join(
        f"{k.replace('_', ' ')}: {'yes' if v else 'NO'}" for k, v in acc.items()) + ".", ""]
    if tr:
        first_last = tr.get("val_pos_l1_m_first_last")
        lines.append(f"Training: {tr['steps']} steps in {tr['wall_time_s'] / 60:.1f} min wall "
                     f"(setup and validation passes included) on {tr['threads']} CPU "
                     f"thread(s), {tr['train_clips']} training clips" + (
                         f"; validation loss term on positions (mean absolute error per "
                         f"coordinate) {100 * first_last[0]:.2f} cm at step 0 (= slerp) → "
                         f"{100 * first_last[1]:.2f} cm" if first_last else "")
                     + ".")
    if sp:
        lines.append(f"Runner speed: {sp['seconds']:g} s clip ({sp['keys']} keys, {sp['frames']} "
                     f"frames): {sp['model_time_s_median'] * 1000:.1f} ms median model time "
                     f"(max {sp['model_time_s_max'] * 1000:.1f} ms over {sp['repeats']} runs), "
                     "one CPU thread.")
    lines += ["", "Model: an MLP over the four keys around a gap (the one before, the two "
              "bounding keys, the one after; 6D rotations, root in the first key's facing frame, "
              "key spacings) gives sine-mode coefficients of a residual over the keys' slerp "
              "(root offset + one axis-angle per joint) and cosine-mode foot-contact logits, "
              "evaluated at the frames' normalised times: zero at both keys by construction, "
              "any gap length (trained on 0.5–2 s) and frame rate. Loss: L1 on global "
              "positions (differentiable FK) and local quaternions, foot skate where the mocap "
              "is in contact, foot penetration, contact BCE."]
    lines += ["", "Definitions (LaFAN1 `benchmarks.py`, Harvey et al. 2020): transition frames "
              "only; L2Q = mean over frames of ‖Δq‖ over all joints' global quaternions (each "
              "predicted quaternion takes the sign nearer the truth); L2P = the same on global "
              "positions in the first key's facing frame, each coordinate normalised by the "
              "training split's mean and standard deviation (over 1 s gaps); NPSS on the global "
              "quaternions. Foot metrics over each clip from its first key to its last: a foot "
              "joint (ankle, toe) is in contact within 2.5 cm of its planted height; skate = its "
              "horizontal slide per frame; skate ratio = share of frames where a foot joint "
              "within 5 cm of its planted height slides more than 2.5 cm; penetration = depth of "
              "a foot joint under its planted height (the flat sole below the floor)."]
    cmds = _commands(metrics)
    if cmds:
        lines += ["", f"Commands (the clips `{metrics.get('data', '...')}`: a cache written by "
                  "`python -m trainer prepare DATA_DIR --rig bandai --out FILE`, or the same "
                  "from `python -m trainer kinematic prepare`):", "", "```sh", *cmds, "```"]
    if plot_name:
        lines += ["", f"![mean joint position error over the gap]({plot_name})"]
    return "\n".join(lines) + "\n"


def replace_section(page: str, section: str) -> str:
    """``page`` with its "Kinematic in-betweener" section (up to the next ``## `` heading)
    replaced by ``section``, or ``section`` appended; a new page gets a title."""
    if not page.strip():
        return "# Results\n\n" + section
    lines = page.splitlines(keepends=True)
    starts = [i for i, line in enumerate(lines) if line.rstrip() == SECTION]
    if not starts:
        return page.rstrip("\n") + "\n\n" + section
    a = starts[0]
    b = next((i for i in range(a + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    tail = "".join(lines[b:])
    return "".join(lines[:a]) + section + ("\n" + tail if tail else "")


def write_outputs(res: dict, out_dir: str | Path, results_md: str | Path | None) -> None:
    """``OUT/metrics.json`` (its "kinematic" entry; other entries of an existing file are
    kept), ``OUT/kinematic-error-over-gap.png`` and, if asked, the results page's section with
    its plot beside the page."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "metrics.json"
    merged = json.loads(path.read_text()) if path.is_file() else {}
    merged["kinematic"] = res
    path.write_text(json.dumps(merged, indent=1))
    plot(res, out / PLOT_NAME)
    if results_md:
        md = Path(results_md)
        md.parent.mkdir(parents=True, exist_ok=True)
        png = plot(res, md.parent / PLOT_NAME)
        page = md.read_text() if md.is_file() else ""
        md.write_text(replace_section(page, markdown(res, png.name if png else None)))
