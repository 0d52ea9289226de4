"""Training windows: random gaps from the clips, with their four context keys and the truth.

Everything is returned in the gap's facing frame (the first bounding key's hips heading, origin
under its root), the frame the model works in. The features come from the core's
``window_features``, the same function the add-on's runner calls. No torch here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blender_addon.core.kinematic_model import CONTACT_JOINTS, window_features
from blender_addon.core.kinematics import forward_kinematics, standing_pose
from blender_addon.core.rotations import quat_from_yaw, quat_mul, quat_rotate, quat_slerp
from blender_addon.core.skeleton import JOINT_INDEX, JOINT_NAMES, Skeleton

CONTACT_IDX = [JOINT_INDEX[n] for n in CONTACT_JOINTS]
CONTACT_HEIGHT_TOL_M = 0.025
CONTACT_SPEED_M_PER_FRAME = 0.01
# left <-> right: the joint order and the contact order of a mirrored motion
MIRROR_JOINTS = np.array([JOINT_INDEX[n[:-1] + {"L": "R", "R": "L"}[n[-1]]]
                          if n[-2:] in ("_L", "_R") else JOINT_INDEX[n] for n in JOINT_NAMES])
MIRROR_CONTACTS = np.array([CONTACT_JOINTS.index(JOINT_NAMES[MIRROR_JOINTS[i]])
                            for i in CONTACT_IDX])


def mirror(root: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The motion reflected through the XZ plane (left and right swapped), exact for a
    left-right symmetric skeleton. ``root`` [..., 3], ``rot`` [..., J, 4]."""
    return root * [1.0, -1.0, 1.0], rot[..., MIRROR_JOINTS, :] * [1.0, -1.0, 1.0, -1.0]


def planted_heights_m(skeleton: Skeleton) -> np.ndarray:
    """Height [C] of each contact joint when the character stands flat on the floor."""
    root, local = standing_pose(skeleton)
    return forward_kinematics(skeleton, root, local)[1][0, CONTACT_IDX, 2]


def contact_labels(pos_m: np.ndarray, planted_m: np.ndarray) -> np.ndarray:
    """[T, C] bool: a foot joint near its planted height that barely moves horizontally.
    ``pos_m`` Shape [T, J, 3]."""
    feet = pos_m[:, CONTACT_IDX]
    step = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1)
    speed = np.concatenate([step[:1], step], axis=0) if len(step) else np.zeros(feet.shape[:2])
    return (feet[..., 2] < planted_m + CONTACT_HEIGHT_TOL_M) & (speed < CONTACT_SPEED_M_PER_FRAME)


@dataclass
class Batch:
    """One step's gaps (B) over N = gap + 1 frames, both keys included, in the facing frame."""

    features: np.ndarray  # [B, F] float32
    tau: np.ndarray  # [B, N]
    base_root: np.ndarray  # [B, N, 3] linear interpolation of the root
    base_rot: np.ndarray  # [B, N, J, 4] slerp of the local rotations (hips in the facing frame)
    gt_root: np.ndarray  # [B, N, 3]
    gt_rot: np.ndarray  # [B, N, J, 4]
    gt_pos: np.ndarray  # [B, N, J, 3] global joint positions
    gt_contact: np.ndarray  # [B, N, C] float


def to_facing(yaw: np.ndarray, origin: np.ndarray, root: np.ndarray, rot: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """World root [B, N, 3] and local rotations [B, N, J, 4] into each gap's facing frame."""
    inv = quat_from_yaw(-yaw)[:, None]
    root_f = quat_rotate(inv, root - origin[:, None])
    rot_f = rot.copy()
    rot_f[:, :, 0] = quat_mul(np.broadcast_to(inv, rot[:, :, 0].shape), rot[:, :, 0])
    return root_f, rot_f


class WindowSampler:
    """Random gaps from clips on one skeleton at 30 fps (a ``trainer.data.ClipSet``)."""

    def __init__(self, clips, skeleton: Skeleton, weights: dict[str, float] | None = None):
        """``weights``: draw weight per clip-name prefix (``name.split("_")[0]``, e.g.
        "dataset-1"), 1 for the others; draws are by frames times that weight."""
        self.skeleton = skeleton
        self.lengths = np.array([len(r) for r in clips.root_pos_m])
        self.weights = np.array([(weights or {}).get(n.split("_", 1)[0], 1.0)
                                 for n in clips.names], dtype=np.float64)
        self.starts = np.concatenate([[0], np.cumsum(self.lengths)[:-1]])
        self.root = np.concatenate(clips.root_pos_m)
        self.rot = np.concatenate(clips.local_quat_wxyz)
        self.planted_m = planted_heights_m(skeleton)
        self.contact = np.concatenate([
            contact_labels(forward_kinematics(skeleton, r, q)[1], self.planted_m)
            for r, q in zip(clips.root_pos_m, clips.local_quat_wxyz)]).astype(np.float32)

    def draw(self, rng: np.random.Generator, batch: int, gap: int, spacing: tuple[int, int],
             same_spacing_share: float, drop_share: float) -> tuple[np.ndarray, ...]:
        """Clip ids [B], k0 frames [B] and context spacings [B, 2] (0: no key there)."""
        room = np.maximum(self.lengths - gap, 0)
        if room.sum() == 0:
            raise ValueError(f"no clip is longer than a {gap}-frame gap")
        w = room * self.weights
        clip = rng.choice(len(room), size=batch, p=w / w.sum())
        k0 = np.floor(rng.random(batch) * room[clip]).astype(int)
        space = np.where(rng.random((batch, 2)) < same_spacing_share, gap,
                         rng.integers(spacing[0], spacing[1] + 1, size=(batch, 2)))
        fits = np.stack([k0 - space[:, 0] >= 0,
                         k0 + gap + space[:, 1] <= self.lengths[clip] - 1], axis=1)
        keep = fits & (rng.random((batch, 2)) >= drop_share)
        return clip, k0, np.where(keep, space, 0)

    def batch(self, clip: np.ndarray, k0: np.ndarray, gap: int, space: np.ndarray,
              mirrored: np.ndarray | None = None) -> Batch:
        """The gaps [k0, k0 + gap] of the clips given, with context keys ``space`` frames
        before and after (0: none), left-right mirrored where ``mirrored`` [B] is set."""
        base = self.starts[clip]
        key_frames = np.stack([k0 - space[:, 0], k0, k0 + gap, k0 + gap + space[:, 1]], axis=1)
        valid = np.stack([space[:, 0] > 0, np.ones_like(k0, bool), np.ones_like(k0, bool),
                          space[:, 1] > 0], axis=1)
        kidx = base[:, None] + key_frames
        fidx = base[:, None] + k0[:, None] + np.arange(gap + 1)[None]
        k_root, k_rot, f_root, f_rot = (self.root[kidx], self.rot[kidx], self.root[fidx],
                                        self.rot[fidx])
        contact = self.contact[fidx]
        if mirrored is not None and np.any(mirrored):
            m = np.asarray(mirrored, dtype=bool)
            k_root[m], k_rot[m] = mirror(k_root[m], k_rot[m])
            f_root[m], f_rot[m] = mirror(f_root[m], f_rot[m])
            contact[m] = contact[m][..., MIRROR_CONTACTS]
        feats, yaw, origin = window_features(k_root, k_rot, key_frames / 30.0, valid)
        gt_root, gt_rot = to_facing(yaw, origin, f_root, f_rot)
        tau = np.broadcast_to(np.arange(gap + 1) / gap, fidx.shape)
        w = tau[..., None]
        base_root = gt_root[:, :1] * (1 - w) + gt_root[:, -1:] * w
        base_rot = quat_slerp(gt_rot[:, :1], gt_rot[:, -1:], w)
        b, n = fidx.shape
        _, gt_pos = forward_kinematics(self.skeleton, gt_root.reshape(-1, 3),
                                       gt_rot.reshape(b * n, *gt_rot.shape[2:]))
        return Batch(feats, np.ascontiguousarray(tau), base_root, base_rot, gt_root, gt_rot,
                     gt_pos.reshape(b, n, -1, 3), contact)

    def sample(self, rng: np.random.Generator, batch: int, gap: int, spacing: tuple[int, int],
               same_spacing_share: float = 0.7, drop_share: float = 0.1,
               mirror_share: float = 0.0) -> Batch:
        clip, k0, space = self.draw(rng, batch, gap, spacing, same_spacing_share, drop_share)
        return self.batch(clip, k0, gap, space, rng.random(batch) < mirror_share)
