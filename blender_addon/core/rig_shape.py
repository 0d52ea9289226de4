"""Map a humanoid rig by its shape at rest, for bones whose names say nothing (``Bone.012``).

The rest pose is a T- or A-pose: the feet are the two lowest chain ends, the hands the two ends
farthest out to the sides, the head the highest end. Along each chain the joints are told apart
by geometry, so twist and helper bones inline in a limb are skipped: the ankle is the last leg
joint still under the hip, the knee the one halfway up, the thigh the nearest joint above the
knee at least most of a shin away. Left is the side to the character's left when it faces
where its toes point. No bpy here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import UserError


class RigShapeError(UserError):
    """The rest pose does not read as a standing humanoid."""


def rest_shape_z_up(src) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions [N, 3] and chain-end positions [N, 3] (a leaf's end site or tail, the
    joint itself elsewhere) of a ``SourceSkeleton`` at rest, turned so its up axis is +Z."""
    from .rotations import quat_identity, quat_rotate

    n = len(src.names)
    rot, pos = src.forward_kinematics(quat_identity((1, n)), src.offsets[None])
    rot, pos = rot[0], pos[0]
    tip = pos + quat_rotate(rot, src.end_offsets)
    to_z = {"X": [[0, 0, -1], [0, 1, 0], [1, 0, 0]], "Y": [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
            "Z": np.eye(3)}[src.up_axis.upper()]
    m = np.asarray(to_z, dtype=np.float64)
    return pos @ m.T, tip @ m.T


def rest_shape_of_bones(parents: Sequence[int], head: np.ndarray, tail: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """``rest_shape_z_up``'s arrays from bones' rest heads and tails (a Blender armature's
    ``head_local`` / ``tail_local``, Z up): a chain ends at its last bone's tail."""
    head = np.asarray(head, dtype=np.float64)
    has_child = np.zeros(len(head), dtype=bool)
    has_child[[p for p in parents if p >= 0]] = True
    return head, np.where(has_child[:, None], head, np.asarray(tail, dtype=np.float64))


def _path(i: int, parents: Sequence[int]) -> list[int]:
    """Root first, ``i`` last."""
    out = []
    while i >= 0:
        out.append(i)
        i = parents[i]
    return out[::-1]


def _lca(a: int, b: int, parents: Sequence[int]) -> int:
    common = -1
    for x, y in zip(_path(a, parents), _path(b, parents)):
        if x != y:
            break
        common = x
    return common


def _below(top: int, leaf: int, parents: Sequence[int]) -> list[int]:
    """The joints from ``top`` (excluded) down to ``leaf``."""
    path = _path(leaf, parents)
    return path[path.index(top) + 1:]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _end_marker(j: int, pos: np.ndarray, tip: np.ndarray, stature: float) -> bool:
    """A chain end with no length of its own (``Head_end``, ``toe_end``): it marks where its
    parent bone ends."""
    return bool(np.linalg.norm(tip[j] - pos[j]) < 0.01 * stature)


def _nearest_far_ancestor(chain: list[int], j: int, pos: np.ndarray, reach: float) -> int | None:
    """The nearest joint above ``j`` in ``chain`` at least ``reach`` away from it."""
    for a in reversed(chain[:chain.index(j)]):
        if np.linalg.norm(pos[a] - pos[j]) >= reach:
            return a
    return None


def _leg(chain: list[int], pos: np.ndarray, tip: np.ndarray, stature: float) -> dict[str, int]:
    z = pos[chain, 2]
    # the knee is halfway down the leg; the shin runs on in a line from it to the ankle,
    # where the foot turns forward
    knee = chain[int(np.argmin(np.abs(z - 0.5 * (z[0] + z.min()))))]
    shin = chain[chain.index(knee):]
    if len(shin) < 3:
        raise RigShapeError("a leg chain ends at its knee")
    down = _unit(pos[shin[1]] - pos[knee])
    foot = shin[1]
    for a, b in zip(shin[1:], shin[2:]):
        seg = pos[b] - pos[a]
        if np.linalg.norm(seg) > 1e-3 * stature and float(_unit(seg) @ down) < np.cos(0.6):
            break
        foot = b
    if foot == chain[-1]:
        raise RigShapeError("a leg chain has no foot pointing forward from the ankle")
    # the toes bend at the first joint past the ankle that is down at the sole (the ball)
    after = chain[chain.index(foot) + 1:]
    if len(after) > 1 and _end_marker(after[-1], pos, tip, stature):
        after = after[:-1]
    floor = min(float(pos[chain, 2].min()), float(tip[chain[-1], 2]))
    low = [j for j in after if pos[j, 2] - floor < 0.4 * (pos[foot, 2] - floor)]
    toes = low[0] if low else min(after, key=lambda j: pos[j, 2])
    thigh = _nearest_far_ancestor(chain, knee, pos, 0.7 * np.linalg.norm(pos[knee] - pos[foot]))
    if thigh is None:
        raise RigShapeError("a leg chain has no thigh above its knee")
    return {"UpperLeg": thigh, "LowerLeg": knee, "Foot": foot, "Toes": toes}


def _arm(chest: int, hand_tip: int, parents: Sequence[int], children: list[list[int]],
         pos: np.ndarray, shin: float) -> dict[str, int]:
    chain = _below(chest, hand_tip, parents)
    # the hand is where the fingers (chains, not single helper bones) fan out; without a fan
    # it is the first joint back from the chain's end that a forearm's length leads to
    hand = next((j for j in chain if sum(bool(children[c]) for c in children[j]) >= 2), None)
    if hand is None:
        hand = chain[-1]
        while chain.index(hand) > 0 and np.linalg.norm(
                pos[hand] - pos[parents[hand]]) < 0.25 * shin:
            hand = parents[hand]
    lower = _nearest_far_ancestor(chain, hand, pos, 0.35 * shin)
    upper = None if lower is None else _nearest_far_ancestor(chain, lower, pos, 0.35 * shin)
    if upper is None or chain.index(upper) == 0:
        raise RigShapeError("an arm chain has no collar, upper arm and forearm before its hand")
    return {"Shoulder": chain[chain.index(upper) - 1], "UpperArm": upper, "LowerArm": lower,
            "Hand": hand}


def _left(parents: Sequence[int], pos: np.ndarray, tip: np.ndarray, feet: list[int],
          pelvis: int) -> np.ndarray:
    """The horizontal direction to the character's left when it faces where its toes point."""
    fwd = (tip[feet[0]] + tip[feet[1]] - 2 * pos[pelvis])[:2]
    if np.linalg.norm(fwd) < 1e-9:
        raise RigShapeError("cannot tell which way the rig faces: its toes point nowhere")
    fwd = fwd / np.linalg.norm(fwd)
    return np.array([-fwd[1], fwd[0]])  # up × forward


def _head(parents: Sequence[int], pos: np.ndarray, tip: np.ndarray, children: list[list[int]],
          chest: int, hands: tuple[int, int], upper: list[int], stature: float
          ) -> tuple[int, int] | None:
    """(head joint, the joint that carries everything above the shoulders), or None."""
    arm_roots = {_below(chest, h, parents)[0] for h in hands}
    shoulder_z = max(pos[j, 2] for j in arm_roots)
    # the head carries every chain end above the shoulders that is not an arm's (hair, eyes)
    above = [j for j in upper if chest in _path(j, parents) and j != chest
             and not arm_roots & set(_path(j, parents))
             and tip[j, 2] > shoulder_z + 0.02 * stature]
    if not above:
        return None
    top = above[0]
    for j in above[1:]:
        top = _lca(top, j, parents)
    # the head joint sits about a tenth of the stature above the shoulders; a lone end at
    # the top of the head (HeadTop_End, a hair bone) marks the end of the head bone below it
    at_top = pos[top, 2] - shoulder_z > 0.15 * stature
    return (parents[top] if not children[top] and at_top else top), top


def shape_map(parents: Sequence[int], pos_z_up: np.ndarray, tip_z_up: np.ndarray,
              usable: Sequence[int] | None = None) -> dict[str, int]:
    """{canonical joint: joint index} from the rest pose alone (``rest_shape_z_up``'s
    arrays); ``usable``: the joints that may be mapped (default all). Raises
    ``RigShapeError`` naming what does not look like a humanoid."""
    from .skeleton import JOINT_NAMES

    pos, tip = pos_z_up, tip_z_up
    keep = set(range(len(parents)) if usable is None else usable)
    children: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0 and j in keep:
            children[p].append(j)
    leaves = [j for j in keep if not children[j]]
    if len(leaves) < 5:
        raise RigShapeError(f"the rig has {len(leaves)} chain ends; a humanoid has at least 5 "
                            "(head, hands, feet)")
    stature = float(tip[leaves, 2].max() - tip[leaves, 2].min())
    feet = sorted(leaves, key=lambda j: tip[j, 2])[:2]
    pelvis = _lca(feet[0], feet[1], parents)
    if pelvis < 0 or stature <= 0:
        raise RigShapeError("the two lowest chain ends do not meet in one hip joint")
    left = _left(parents, pos, tip, feet, pelvis)
    out: dict[str, int] = {}
    for side, leaf in zip("LR", sorted(feet, key=lambda j: -float(pos[j, :2] @ left))):
        chain = _below(pelvis, leaf, parents)
        out.update({f"{k}_{side}": v for k, v in _leg(chain, pos, tip, stature).items()})
    leg_joints = {j for leaf in feet for j in _below(pelvis, leaf, parents)}
    upper = [j for j in leaves if j not in feet and not leg_joints & set(_path(j, parents))]
    if len(upper) < 3:
        raise RigShapeError("the rig has no head and two arms above its hips")
    hands = (max(upper, key=lambda j: tip[j, :2] @ left),
             min(upper, key=lambda j: tip[j, :2] @ left))
    chest = _lca(hands[0], hands[1], parents)
    # where the legs' branch and the spine's meet is the body's root (the legs can hang from
    # a pelvis bone beside the spine, as Character Creator's and Daz's do)
    hips = _lca(pelvis, chest, parents)
    found = _head(parents, pos, tip, children, chest, hands, upper, stature) \
        if chest >= 0 else None
    if found is None or hips < 0 or chest == hips:
        raise RigShapeError("the arms do not branch from a chest above the hips")
    head, top = found
    shin = float(np.linalg.norm(pos[out["LowerLeg_L"]] - pos[out["Foot_L"]]))
    for side, leaf in zip("LR", hands):
        out.update({f"{k}_{side}": v for k, v in
                    _arm(chest, leaf, parents, children, pos, shin).items()})
    spine, neck_path = _below(hips, chest, parents), _below(chest, top, parents)
    if len(spine) < 2 or head not in neck_path[1:]:
        raise RigShapeError("no spine joint between the hips and the chest, or no neck and head "
                            "above the chest")
    out.update({"Hips": hips, "Spine": spine[0], "Chest": chest, "Neck": neck_path[0],
                "Head": head})
    return {j: out[j] for j in JOINT_NAMES}
