"""The benchmark metrics against values worked out by hand, and the evaluate command end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from fixture_paths import DATA

from trainer.cli import main
from trainer.kinematic import metrics

torch.set_num_threads(1)
TINY = DATA / "kinematic" / "tiny_kinematic.onnx"


def _quats(seed=0, shape=(2, 6, 3)):
    q = np.random.default_rng(seed).normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def test_l2q_ignores_quaternion_signs_and_measures_a_known_difference():
    gt = _quats()
    assert metrics.l2q(gt, -gt) == 0.0
    pred = gt.copy()
    pred[..., 0, :] = -gt[..., 0, :]  # same rotation, other sign, on one joint
    pred[:, :, 1, :] = gt[:, :, 1, :] + np.array([0.3, 0.0, 0.4, 0.0])  # |Δ| = 0.5 on another
    assert metrics.l2q(gt, pred) == pytest.approx(0.5)


def test_l2p_normalises_each_coordinate_before_the_norm():
    gt = np.zeros((1, 2, 1, 3))
    pred = gt + np.array([3.0, 0.0, 8.0])
    std = np.array([1.0, 1.0, 2.0])
    assert metrics.l2p(gt, pred, np.zeros(3), std) == pytest.approx(5.0)  # sqrt(3² + 4²)


def test_npss_is_zero_for_the_truth_and_grows_with_a_spectral_change():
    t = np.arange(30)
    gt = np.stack([np.sin(2 * np.pi * t / 30), np.cos(2 * np.pi * t / 15)], -1)[None]
    assert metrics.npss(gt, gt) == pytest.approx(0.0, abs=1e-12)
    faster = np.stack([np.sin(2 * np.pi * t / 10), np.cos(2 * np.pi * t / 5)], -1)[None]
    assert metrics.npss(gt, faster) > metrics.npss(gt, 2.0 * gt) + 0.5


def test_foot_skate_counts_only_steps_near_the_floor():
    planted = np.array([0.1])
    feet = np.zeros((5, 1, 3))
    feet[:, 0, 0] = np.arange(5) * 0.01  # slides 10 mm a frame
    feet[:, 0, 2] = [0.1, 0.1, 0.1, 0.5, 0.5]  # on the floor for two steps, then lifted
    out = metrics.foot_skate_mm(feet, planted)
    assert out["contact_steps"] == 2
    assert out["skate_mm_per_frame"] == pytest.approx(10.0)
    assert out["skate_ratio"] == 0.0  # 10 mm is under the 2.5 cm of the ratio


def test_penetration_is_the_depth_under_the_planted_height_in_mm():
    planted = np.array([0.1, 0.05])
    feet = np.zeros((2, 2, 3))
    feet[:, :, 2] = [[0.09, 0.05], [0.2, 0.2]]
    out = metrics.penetration_mm(feet, planted)
    assert out["penetration_max_mm"] == pytest.approx(10.0)
    assert out["penetration_mean_mm"] == pytest.approx(5.0)


def test_trainer_kinematic_evaluate_writes_metrics_and_its_section_of_the_results_page(
        tmp_path):
    names = sorted(p.stem for p in (DATA / "bandai").glob("*.bvh"))
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"validation": [n for n in names if "elderly_004" in n],
                                 "training": [n for n in names if "elderly_004" not in n]}))
    md = tmp_path / "results.md"
    md.write_text("# Results\n\n## Physics\n\nkept\n\n## Kinematic in-betweener\n\nold\n\n"
                  "## Later\n\nalso kept\n")
    assert main(["kinematic", "evaluate", "--model", str(TINY), "--data", str(DATA / "bandai"),
                 "--split", str(split), "--out", str(tmp_path), "--train-log", "",
                 "--results-md", str(md)]) == 0
    res = json.loads((tmp_path / "metrics.json").read_text())["kinematic"]
    ev = res["evaluation"]
    assert ev["clips"] == 1 and ev["gaps"] == 15 and ev["gap_frames"] == 30
    for m in ("model", "slerp"):
        assert {"L2Q", "L2P", "NPSS", "skate_mm_per_frame", "penetration_mean_mm"} <= set(
            ev["methods"][m])
    assert ev["methods"]["slerp"]["L2Q"] > 0.1  # slerp over 1 s gaps is far from the mocap
    assert res["speed"]["frames"] == 301
    page = md.read_text()
    assert "| L2Q (global quaternions) ↓ |" in page and "old" not in page
    assert page.index("## Physics") < page.index("## Kinematic in-betweener") < page.index(
        "## Later") and "kept\n" in page and "also kept\n" in page
    assert page.count("## Kinematic in-betweener") == 1
    assert "python -m trainer kinematic evaluate --model" in page  # the exact command
    assert (tmp_path / "kinematic-error-over-gap.png").is_file()


def test_physics_evaluate_puts_the_kinematic_models_figures_beside_slerp_in_its_metrics(
        tmp_path):
    names = sorted(p.stem for p in (DATA / "bandai").glob("*.bvh"))
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"validation": [n for n in names if "elderly_004" in n],
                                 "training": [n for n in names if "elderly_004" not in n]}))
    out = tmp_path / "ev"
    assert main(["evaluate", "--policy", "baseline", "--data", str(DATA / "bandai"), "--split",
                 str(split), "--kinematic-model", str(TINY), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["policy"]["aggregate"]["clips"] == 1
    ev = m["kinematic"]["evaluation"]
    assert ev["clips"] == 1 and ev["gaps"] == 15
    for x in ("model", "slerp"):
        assert all(np.isfinite(ev["methods"][x][k]) for k in ("L2P", "L2Q", "NPSS",
                                                              "skate_mm_per_frame"))
    assert ev["methods"]["model"]["L2Q"] != ev["methods"]["slerp"]["L2Q"]
    assert (out / "kinematic-error-over-gap.png").read_bytes()[:4] == b"\x89PNG"


def test_the_mean_fall_time_counts_the_clips_that_fell_only():
    from trainer.metrics import aggregate

    clips = [{"fell": True, "fall_time_s": 1.0, "key_mpjpe_m": 0.1},
             {"fell": False, "fall_time_s": None, "key_mpjpe_m": 0.3},
             {"fell": True, "fall_time_s": 2.0, "key_mpjpe_m": 0.2}]
    out = aggregate(clips)
    assert out["fall_rate"] == 2 / 3 and out["fall_time_s"] == 1.5
    assert out["key_mpjpe_m"] == pytest.approx(0.2)
    assert aggregate(clips[1:2])["fall_time_s"] is None
