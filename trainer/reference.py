"""The dense reference the reward compares with: every training frame's MuJoCo state and
features, computed once, clips end to end (global frame index).

Features go through the core's ``features_from_datas`` (the function the simulated characters
use), batched over many MjData at once, so a reference frame scored against itself is 1.0.
No torch here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blender_addon.core.features import (
    Features,
    features_from_datas,
    joint_body_ids,
    reference_qpos_qvel,
)

from .data import CONTROL_FPS, ClipSet
from .errors import DataError

CHUNK = 256


def batched_reference_features(model, layout, qpos: np.ndarray, qvel: np.ndarray) -> Features:
    """Features of states ``qpos`` [T, nq], ``qvel`` [T, nv] (kinematics only, no dynamics)."""
    import mujoco

    body_ids = joint_body_ids(model)
    datas = [mujoco.MjData(model) for _ in range(min(CHUNK, len(qpos)))]
    parts = []
    for start in range(0, len(qpos), CHUNK):
        chunk = datas[:min(CHUNK, len(qpos) - start)]
        for d, q, v in zip(chunk, qpos[start:start + CHUNK], qvel[start:start + CHUNK]):
            d.qpos[:] = q
            d.qvel[:] = v
            mujoco.mj_kinematics(model, d)
            mujoco.mj_comPos(model, d)
            mujoco.mj_comVel(model, d)
        parts.append(features_from_datas(model, chunk, layout, body_ids))
    return Features(*(np.concatenate([getattr(p, k) for p in parts])
                      for k in Features.__dataclass_fields__))


@dataclass(frozen=True)
class ReferenceBank:
    """All frames of all clips. ``start[c]``: global index of clip c's first frame."""

    names: tuple[str, ...]
    start: np.ndarray  # [C]
    length: np.ndarray  # [C]
    root_pos_m: np.ndarray  # [F, 3]  what the policy observes and the PD base follows
    local_quat_wxyz: np.ndarray  # [F, J, 4]  (the mocap, or ``observed``: see ``build``)
    qpos: np.ndarray  # [F, nq]  the mocap's states: episode starts
    qvel: np.ndarray  # [F, nv]
    features: Features  # [F]  the mocap's: the reward

    @staticmethod
    def build(clips: ClipSet, model, layout, observed: ClipSet | None = None,
              states: tuple[list, list] | None = None,
              scored: tuple[list, list] | None = None) -> ReferenceBank:
        """``observed``: another motion of the same clips (frame for frame) for the policy to
        observe and the PD base to follow, e.g. ``kinematic_motion``. ``states``: (qpos, qvel)
        lists, frame for frame, of what episodes start from and the reward compares with
        (``baked_states``); None: the mocap's. ``scored``: other (qpos, qvel) lists for the
        reward alone (``smoothed_states`` of a bake); None: ``states``."""
        if states is None:
            states = ([], [])
            for root, rot in zip(clips.root_pos_m, clips.local_quat_wxyz):
                q, v = reference_qpos_qvel(model, layout, root, rot, CONTROL_FPS)
                states[0].append(q)
                states[1].append(v)
        qpos, qvel = states
        length = np.array([len(r) for r in clips.root_pos_m])
        scored = scored or states
        if not ([len(q) for q in qpos] == [len(q) for q in scored[0]] == length.tolist()):
            raise ValueError("the states must cover the same clips, frame for frame")
        start = np.concatenate([[0], np.cumsum(length)[:-1]])
        qpos_all, qvel_all = np.concatenate(qpos), np.concatenate(qvel)
        seen = clips if observed is None else observed
        if seen.names != clips.names or [len(r) for r in seen.root_pos_m] != length.tolist():
            raise ValueError("the observed motion must cover the same clips, frame for frame")
        return ReferenceBank(clips.names, start, length, np.concatenate(seen.root_pos_m),
                             np.concatenate(seen.local_quat_wxyz), qpos_all, qvel_all,
                             batched_reference_features(model, layout, np.concatenate(scored[0]),
                                                        np.concatenate(scored[1])))

    @property
    def num_frames(self) -> int:
        return len(self.qpos)


def baked_states(bake_dir: str | Path, clips: ClipSet) -> tuple[ClipSet, tuple[list, list]]:
    """The clips of ``clips`` that the bake holds, cut to the baked frames (and before a baked
    fall), with the bake's (qpos, qvel) per clip: ``ReferenceBank.build``'s ``states``."""
    from .bake import read_manifest

    folder = Path(bake_dir)
    manifest = read_manifest(folder)
    names, qpos, qvel = [], [], []
    for name in clips.names:
        figures = manifest["clips"].get(name)
        if figures is None:
            continue
        with np.load(folder / f"{name}.npz") as z:
            q, v = z["qpos"].astype(np.float64), z["qvel"].astype(np.float64)
        falls = figures.get("fall_times_s") or []
        n = min(len(q), int(round(falls[0] * CONTROL_FPS)) if falls else len(q))
        if n >= 2 * CONTROL_FPS:  # too short a stretch to start episodes from
            names.append(name)
            qpos.append(q[:n])
            qvel.append(v[:n])
    if not names:
        raise DataError(f"{folder}: none of the {len(clips)} training clips is baked there "
                        f"(at least 2 s before a fall)")
    sub = clips.select(names)
    cut = ClipSet(sub.names, tuple(r[:len(q)] for r, q in zip(sub.root_pos_m, qpos)),
                  tuple(r[:len(q)] for r, q in zip(sub.local_quat_wxyz, qpos)), sub.skipped)
    return cut, (qpos, qvel)


def smoothed_states(model, layout, qpos: np.ndarray, sigma_frames: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """States ``qpos`` [T, nq] low-passed by a Gaussian of ``sigma_frames`` (root path and
    sign-aligned rotations, renormalised), velocities by finite differences at 30 Hz: a
    planner bake without the jitter of its sampled offsets (white in time, so no policy can
    reproduce it; scored against it, the product reward's velocity term is ~0.02)."""
    from scipy.ndimage import gaussian_filter1d

    from blender_addon.core.kinematics import qpos_to_pose

    root, rot = qpos_to_pose(layout, qpos)
    rot = np.array(rot, copy=True)
    for t in range(1, len(rot)):  # q and -q are one rotation: keep neighbours on one side
        rot[t][np.sum(rot[t] * rot[t - 1], axis=-1) < 0] *= -1
    root = gaussian_filter1d(root, sigma_frames, axis=0, mode="nearest")
    rot = gaussian_filter1d(rot, sigma_frames, axis=0, mode="nearest")
    rot /= np.linalg.norm(rot, axis=-1, keepdims=True)
    return reference_qpos_qvel(model, layout, root, rot, CONTROL_FPS)


def kinematic_motion(clips: ClipSet, model_path: str, interval_s: float, skeleton,
                     progress=None) -> ClipSet:
    """Each clip as the learned in-betweener (``core.kinematic_model``) makes it from keys every
    ``interval_s`` from its first frame (as the add-on and ``trainer evaluate --reference
    kinematic`` make them); frames after the last key stay the mocap's."""
    from blender_addon.core.keyframes import keys_every
    from blender_addon.core.kinematic_model import DEFAULT_KINEMATIC_FILE, KinematicModel
    from blender_addon.core.motion import Motion
    from blender_addon.core.reference import kinematic_reference

    learned = KinematicModel(model_path or DEFAULT_KINEMATIC_FILE)
    roots, rots = [], []
    work = range(len(clips))
    for i in (progress(work) if progress else work):
        root, rot = clips.root_pos_m[i].copy(), clips.local_quat_wxyz[i].copy()
        keys = keys_every(Motion.at_rate(root, rot, float(CONTROL_FPS), skeleton, ""), interval_s)
        ref = kinematic_reference(keys, learned, float(CONTROL_FPS))
        n = min(len(ref.root_pos_m), len(root))
        root[:n], rot[:n] = ref.root_pos_m[:n], ref.local_quat_wxyz[:n]
        roots.append(root)
        rots.append(rot)
    return ClipSet(clips.names, tuple(roots), tuple(rots), clips.skipped)
