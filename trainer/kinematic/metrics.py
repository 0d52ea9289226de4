"""The in-betweening benchmark's metrics (LaFAN1, Harvey et al. 2020) and foot plausibility.

Definitions follow the LaFAN1 ``benchmarks.py``: per gap, the transition frames only (keys
excluded). L2Q: mean over frames of the L2 norm of the stacked global quaternions' difference
(here each predicted quaternion first takes the sign nearer the truth). L2P: the same on global
positions in the gap's facing frame, each coordinate normalised by the training set's mean and
standard deviation. NPSS (Gopalakrishnan et al. 2019): power-weighted earth mover's distance
between the per-channel power spectra of the global quaternions over each gap.
Pure NumPy; no torch.
"""

from __future__ import annotations

import numpy as np


def align_signs(q_wxyz: np.ndarray, ref_wxyz: np.ndarray) -> np.ndarray:
    """``q`` with each quaternion's sign flipped where that brings it nearer ``ref``."""
    return np.where(np.sum(q_wxyz * ref_wxyz, axis=-1, keepdims=True) < 0, -q_wxyz, q_wxyz)


def continuous(q_wxyz: np.ndarray) -> np.ndarray:
    """Quaternion sequences [G, N, J, 4] with no sign flips along N."""
    q = q_wxyz.copy()
    for i in range(1, q.shape[1]):
        q[:, i] = align_signs(q[:, i], q[:, i - 1])
    return q


def l2q(gt_quat: np.ndarray, pred_quat: np.ndarray) -> float:
    """Global quaternions [G, N, J, 4] -> mean over gaps and frames of ‖Δq‖ over all joints."""
    d = align_signs(pred_quat, gt_quat) - gt_quat
    return float(np.mean(np.sqrt(np.sum(d ** 2, axis=(2, 3)))))


def l2p(gt_pos: np.ndarray, pred_pos: np.ndarray, mean: np.ndarray, std: np.ndarray) -> float:
    """Global positions [G, N, J, 3] (facing frame) normalised by ``mean``, ``std`` [J * 3]."""
    g, n = gt_pos.shape[:2]
    a = (gt_pos.reshape(g, n, -1) - mean) / std
    b = (pred_pos.reshape(g, n, -1) - mean) / std
    return float(np.mean(np.sqrt(np.sum((a - b) ** 2, axis=-1))))


def npss(gt_seq: np.ndarray, pred_seq: np.ndarray) -> float:
    """NPSS of sequences [G, N, D] (LaFAN1's ``fast_npss``)."""
    gt_power = np.square(np.real(np.fft.fft(gt_seq, axis=1)))
    pred_power = np.square(np.real(np.fft.fft(pred_seq, axis=1)))
    gt_total = np.sum(gt_power, axis=1)
    pred_total = np.sum(pred_power, axis=1)
    gt_cdf = np.cumsum(gt_power / gt_total[:, None], axis=1)
    pred_cdf = np.cumsum(pred_power / pred_total[:, None], axis=1)
    emd = np.linalg.norm(pred_cdf - gt_cdf, ord=1, axis=1)
    return float(np.average(emd, weights=gt_total))


def npss_quat(gt_quat: np.ndarray, pred_quat: np.ndarray) -> float:
    """NPSS on global quaternions [G, N, J, 4], made sign-continuous and sign-aligned first."""
    gt = continuous(gt_quat)
    pred = align_signs(pred_quat, gt)
    g, n = gt.shape[:2]
    return npss(gt.reshape(g, n, -1), pred.reshape(g, n, -1))


def foot_skate_mm(feet_pos: np.ndarray, planted_m: np.ndarray, tol_m: float = 0.025) -> dict:
    """Horizontal slide of foot joints in contact. ``feet_pos`` [T, C, 3] (one motion, m);
    a joint is in contact over a frame step when it is within ``tol_m`` of its planted height
    ``planted_m`` [C] at both ends. Returns the mean slide (mm per frame) over contact steps,
    the foot-skate ratio (share of frame steps where a joint within 5 cm of its planted height
    slides more than 2.5 cm) and the count of contact steps."""
    height = feet_pos[..., 2] - planted_m
    slide = np.linalg.norm(np.diff(feet_pos[..., :2], axis=0), axis=-1) * 1000.0
    held = (height[1:] < tol_m) & (height[:-1] < tol_m)
    near = (height[1:] < 0.05) & (height[:-1] < 0.05)
    n = int(held.sum())
    return {"skate_mm_per_frame": float(slide[held].mean()) if n else 0.0,
            "skate_ratio": float(np.mean(np.any(near & (slide > 25.0), axis=-1)))
            if len(slide) else 0.0,
            "contact_steps": n}


def penetration_mm(feet_pos: np.ndarray, planted_m: np.ndarray) -> dict:
    """How far the feet go below the floor: each foot joint's depth under its planted height
    (the sole's depth below the floor when the foot is flat). Mean over frames of the deepest
    joint (0 when none is under) and the largest, mm."""
    depth = np.maximum(planted_m - feet_pos[..., 2], 0.0).max(axis=-1) * 1000.0
    return {"penetration_mean_mm": float(depth.mean()), "penetration_max_mm": float(depth.max())}
