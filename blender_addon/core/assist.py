"""The assist dial and the key feasibility report.

Assist: a wrench on the pelvis pulling the simulated root towards the keys' root trajectory
(position and orientation, PD), scaled by ``assist`` in [0, 1] and capped in body weights. Its
horizontal gains are low (the root answers like a 0.45 Hz spring damped over 2.5 s), so a push
still visibly moves the character (measured on a 10 s walk, 300 N for 0.2 s on the pelvis: 57 %
of the unassisted displacement at kp 8 N/m per kg, 47 % at 12; the key tracker's root lags its
keys by 21-25 cm at 8, 34-39 cm at 5), while the stiff vertical term (about 1.6 Hz) and the upright
term keep it standing tall (a softer vertical gain, 30 N/m per kg, let the key tracker sink into
a crawl with the hips at 0.7 of their height, which no fall detector flags);
``assist = 0`` applies nothing at all.
Feasibility: per key interval, whether the key was reached, the assist it needed, and a plain
suggestion where no body could cover the distance in the time given.
No bpy or torch here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81
# The fastest root travel in the Bandai-Namco set over any 1 s window is 4.0 m for hips 0.94 m
# high (run_normal_001): 4.3 hips heights per second is what a body has been seen to cover.
MAX_SPEED_HIPS_PER_S = 4.3
# The largest change of the mean root velocity between consecutive 1 s windows in the set is
# 1.6 m/s (walk-turn-right_active_009, turning on the spot): 1.7 hips heights per second.
MAX_VELOCITY_CHANGE_HIPS_PER_S = 1.7


@dataclass(frozen=True)
class AssistGains:
    """Gains per kilogram of body mass, so every body answers alike."""

    kp_pos: float = 8.0  # N/m per kg, horizontal: low, so pushes show
    kd_pos: float = 0.8  # N·s/m per kg, horizontal
    kp_height: float = 100.0  # N/m per kg, vertical: holds the pelvis up, not just off the floor
    kd_height: float = 10.0  # N·s/m per kg, vertical
    kp_rot: float = 6.0  # N·m/rad per kg
    kd_rot: float = 0.8  # N·m·s/rad per kg
    max_force_bw: float = 1.0  # cap on |force| in body weights
    max_torque_bw_m: float = 0.5  # cap on |torque| in body weight × metre


def assist_wrench(assist: float, mass_kg: float, pos_m: np.ndarray, quat_wxyz: np.ndarray,
                  lin_vel: np.ndarray, ang_vel: np.ndarray, ref_pos_m: np.ndarray,
                  ref_quat_wxyz: np.ndarray, ref_lin_vel: np.ndarray,
                  gains: AssistGains = AssistGains()) -> np.ndarray:
    """World force and torque [6] on the pelvis; all inputs world frame, shape [3] or [4]."""
    bw = mass_kg * GRAVITY
    kp = np.array([gains.kp_pos, gains.kp_pos, gains.kp_height])
    kd = np.array([gains.kd_pos, gains.kd_pos, gains.kd_height])
    force = mass_kg * (kp * (ref_pos_m - pos_m) + kd * (ref_lin_vel - lin_vel))
    rot_err = _rotation_error(ref_quat_wxyz, quat_wxyz)
    torque = mass_kg * (gains.kp_rot * rot_err - gains.kd_rot * ang_vel)
    force = _cap(force * assist, gains.max_force_bw * bw)
    torque = _cap(torque * assist, gains.max_torque_bw_m * bw)
    return np.concatenate([force, torque])


def _rotation_error(ref_wxyz: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """The rotation vector of ref · q⁻¹ (world frame, shorter way round), on plain floats: the
    sim calls the assist at every physics substep, where ``rotations``' batched quaternion
    product and log cost 60 µs a call, 0.15 s per 10 s bake."""
    w1, x1, y1, z1 = (float(v) for v in ref_wxyz)
    w2, x2, y2, z2 = (float(v) for v in q_wxyz)
    w = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2  # ref times the conjugate of q
    x = -w1 * x2 + x1 * w2 - y1 * z2 + z1 * y2
    y = -w1 * y2 + x1 * z2 + y1 * w2 - z1 * x2
    z = -w1 * z2 - x1 * y2 + y1 * x2 + z1 * w2
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    scale = 2.0 * math.atan2(s, w) / s if s > 1e-12 else 2.0
    return np.array([x * scale, y * scale, z * scale])


def _cap(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= limit else v * (limit / n)


@dataclass(frozen=True)
class IntervalFeasibility:
    start_frame: int
    end_frame: int
    reached: bool
    key_mpjpe_m: float
    root_error_m: float
    mean_assist_bw: float
    peak_assist_bw: float
    distance_m: float
    max_distance_m: float
    suggestion: str


def feasibility(key_frames: np.ndarray, key_times_s: np.ndarray, key_root_m: np.ndarray,
                key_mpjpe_m: np.ndarray, key_root_err_m: np.ndarray, assist_bw: np.ndarray,
                control_hz: float, hips_height_m: float, reach_m: float = 0.15,
                heavy_assist_bw: float = 0.3) -> list[IntervalFeasibility]:
    """One entry per key interval (ending at key k + 1). ``assist_bw`` Shape [steps]: assist
    force per control step in body weights; key arrays Shape [K]; ``key_frames`` are the
    user's frame numbers. A key is flagged when reaching it asks for more than the training
    data ever shows (root speed, or change of root velocity at a key), or for heavy assist:
    above ``heavy_assist_bw`` and twice what this clip's other intervals needed."""
    max_speed = MAX_SPEED_HIPS_PER_S * hips_height_m
    max_dv = MAX_VELOCITY_CHANGE_HIPS_PER_S * hips_height_m
    dt = np.diff(key_times_s)
    step = (key_root_m[1:] - key_root_m[:-1])[:, :2]
    dist = np.linalg.norm(step, axis=1)
    vel = step / dt[:, None]
    bounds = np.round(key_times_s * control_hz).astype(int)
    segs = [assist_bw[a:b] if b > a else np.zeros(1) for a, b in zip(bounds[:-1], bounds[1:])]
    mean_bw = np.array([float(np.mean(s)) if s.size else 0.0 for s in segs])
    typical_bw = float(np.median(mean_bw)) if len(mean_bw) else 0.0
    fps = np.diff(key_frames) / dt
    out = []
    for k in range(len(dt)):
        f0, f1 = int(key_frames[k]), int(key_frames[k + 1])
        reached = bool(key_mpjpe_m[k + 1] < reach_m and key_root_err_m[k + 1] < reach_m)
        limit = max_speed * dt[k]
        # the change of pace the key at frame f1 asks for (between this and the next interval)
        dv = float(np.linalg.norm(vel[k + 1] - vel[k])) if k + 1 < len(dt) else 0.0
        suggestion = ""
        if dist[k] > limit:
            need = int(np.ceil(f0 + dist[k] / max_speed * fps[k]))
            suggestion = (f"key at frame {f1} is {dist[k] - limit:.2f} m farther than a run "
                          f"covers in {dt[k]:.2g} s: move it to ≥ frame {need}")
        elif dv > max_dv:
            suggestion = (f"key at frame {f1} asks the body to change its velocity by "
                          f"{dv:.1f} m/s at once (the mocap never exceeds {max_dv:.1f} m/s): "
                          f"move it towards the line through its neighbours or add time")
        elif mean_bw[k] > max(heavy_assist_bw, 2.0 * typical_bw):
            suggestion = (f"key at frame {f1} was reached only with heavy assist "
                          f"({mean_bw[k]:.2f} body weights on average): give it more time "
                          f"or bring it closer")
        peak = float(np.max(segs[k])) if segs[k].size else 0.0
        out.append(IntervalFeasibility(f0, f1, reached, float(key_mpjpe_m[k + 1]),
                                       float(key_root_err_m[k + 1]), float(mean_bw[k]), peak,
                                       float(dist[k]), float(limit), suggestion))
    return out
