"""Bone-name presets and the automatic mapper from a rig's bones to the canonical joints.

A mapping is ``{canonical joint: source bone name}``. The automatic mapper needs names only for
the head, the hands (or wrists), the feet (or ankles) and toes; everything else is found from the
hierarchy (forearm = parent of the hand, chest = common ancestor of the shoulders, ...), so extra
spine or neck bones are merged and twist, finger and end bones are ignored. No bpy or mujoco here.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from .errors import UserError
from .skeleton import JOINT_NAMES


class RigMappingError(UserError):
    """The rig cannot be mapped onto the canonical skeleton; the message lists what is missing."""


def _sided(left: dict[str, str]) -> dict[str, str]:
    out = dict(left)
    for k, v in left.items():
        if k.endswith("_L"):
            out[k[:-2] + "_R"] = v.replace("Left", "Right").replace("_L", "_R")
    return out


PRESETS: dict[str, dict[str, str]] = {
    "bandai": {n: n for n in JOINT_NAMES},
    "lafan1": _sided({
        "Hips": "Hips", "Spine": "Spine", "Chest": "Spine2", "Neck": "Neck", "Head": "Head",
        "Shoulder_L": "LeftShoulder", "UpperArm_L": "LeftArm", "LowerArm_L": "LeftForeArm",
        "Hand_L": "LeftHand", "UpperLeg_L": "LeftUpLeg", "LowerLeg_L": "LeftLeg",
        "Foot_L": "LeftFoot", "Toes_L": "LeftToe",
    }),
    "cmu_cgspeed": _sided({
        "Hips": "Hips", "Spine": "lowerback", "Chest": "Chest2", "Neck": "lowerneck",
        "Head": "Head", "Shoulder_L": "LeftCollar", "UpperArm_L": "LeftShoulder",
        "LowerArm_L": "LeftElbow", "Hand_L": "LeftWrist", "UpperLeg_L": "LeftHip",
        "LowerLeg_L": "LeftKnee", "Foot_L": "LeftAnkle", "Toes_L": "LeftToe",
    }),
    "cmu_fbx": _sided({
        "Hips": "Hips", "Spine": "LowerBack", "Chest": "Spine1", "Neck": "Neck", "Head": "Head",
        "Shoulder_L": "LeftShoulder", "UpperArm_L": "LeftArm", "LowerArm_L": "LeftForeArm",
        "Hand_L": "LeftHand", "UpperLeg_L": "LeftUpLeg", "LowerLeg_L": "LeftLeg",
        "Foot_L": "LeftFoot", "Toes_L": "LeftToeBase",
    }),
    "rigify": {  # Rigify's deform bones (DEF-): a generated human rig, or a clip exported from it
        **{side_joint: f"DEF-{bone}.{side}" for side in ("L", "R") for side_joint, bone in (
            (f"Shoulder_{side}", "shoulder"), (f"UpperArm_{side}", "upper_arm"),
            (f"LowerArm_{side}", "forearm"), (f"Hand_{side}", "hand"),
            (f"UpperLeg_{side}", "thigh"), (f"LowerLeg_{side}", "shin"),
            (f"Foot_{side}", "foot"), (f"Toes_{side}", "toe"))},
        # its spine chain is numbered, hips first; .002 merges into the spine, .005 into the neck
        "Hips": "DEF-spine", "Spine": "DEF-spine.001", "Chest": "DEF-spine.003",
        "Neck": "DEF-spine.004", "Head": "DEF-spine.006",
    },
    "mixamo": {
        k: "mixamorig:" + v
        for k, v in _sided({
            "Hips": "Hips", "Spine": "Spine", "Chest": "Spine2", "Neck": "Neck", "Head": "Head",
            "Shoulder_L": "LeftShoulder", "UpperArm_L": "LeftArm", "LowerArm_L": "LeftForeArm",
            "Hand_L": "LeftHand", "UpperLeg_L": "LeftUpLeg", "LowerLeg_L": "LeftLeg",
            "Foot_L": "LeftFoot", "Toes_L": "LeftToeBase",
        }).items()
    },
}  # fmt: skip
# the same rig's metarig (no prefix) and its ORG- bones (a clip exported from those)
PRESETS["rigify_metarig"] = {j: b[len("DEF-"):] for j, b in PRESETS["rigify"].items()}
PRESETS["rigify_org"] = {j: "ORG-" + b for j, b in PRESETS["rigify_metarig"].items()}

# end bones: "Hand_end", "head.end", "HeadEnd" (camel case), but not Daz's "lShldrBend"
_IGNORED = re.compile(r"twist|roll|finger|thumb|index|middle|ring|pinky|[_.\s-]end$|^end$|"
                      r"(?-i:[a-z0-9]End$)|nub|site", re.I)
_PART_WORDS = ("hand", "wrist", "foot", "ankle", "toe", "hip", "thumb", "arm", "leg", "shoulder",
               "collar", "clavicle", "elbow", "knee", "finger", "upleg", "forearm")


def _tokens(name: str) -> list[str]:
    name = name.split(":")[-1]
    name = re.sub(r"([a-z])([A-Z])", r"\1 \2", name)
    return [t for t in re.split(r"[\s_.\-]+", name.lower()) if t]


def bone_side(name: str) -> str | None:
    """'L', 'R' or None, from the usual conventions (Left/Right, _L/.L/L_, LHip, lhand)."""
    toks = _tokens(name)
    for side, word in (("L", "left"), ("R", "right")):
        letter = word[0]
        for t in toks:
            if t.startswith(word) or t == letter:
                return side
            if t.startswith(letter) and t[1:].startswith(_PART_WORDS):
                return side
    return None


def _has_word(name: str, words: Sequence[str]) -> bool:
    joined = "".join(_tokens(name))
    return any(w in joined for w in words)


def _ancestors(i: int, parents: Sequence[int]) -> list[int]:
    out = []
    while i >= 0:
        out.append(i)
        i = parents[i]
    return out


def _lca(a: int, b: int, parents: Sequence[int]) -> int:
    anc = set(_ancestors(a, parents))
    for i in _ancestors(b, parents):
        if i in anc:
            return i
    return -1


def _topmost(cands: list[int], parents: Sequence[int]) -> int | None:
    if not cands:
        return None
    return min(cands, key=lambda i: len(_ancestors(i, parents)))


def _map_trunk(found: dict[str, int], parents: Sequence[int]) -> None:
    """Hips, Chest, Spine and Neck from the limbs and head already in ``found``."""
    if "UpperLeg_L" in found and "UpperLeg_R" in found:
        found["Hips"] = _lca(found["UpperLeg_L"], found["UpperLeg_R"], parents)
    if "Shoulder_L" in found and "Shoulder_R" in found:
        chest = _lca(found["Shoulder_L"], found["Shoulder_R"], parents)
        if chest >= 0:
            found["Chest"] = chest
    if "Hips" in found and "Chest" in found and found["Hips"] not in _ancestors(found["Chest"],
                                                                               parents):
        # the spine branches off above the bone that carries the legs (Character Creator's
        # CC_Base_Hip -> Pelvis and Waist): the body's root is where the two branches meet
        found["Hips"] = _lca(found["Hips"], found["Chest"], parents)
    if "Hips" in found and "Chest" in found:
        path = _ancestors(found["Chest"], parents)
        if found["Hips"] in path and path.index(found["Hips"]) >= 2:
            found["Spine"] = path[path.index(found["Hips"]) - 1]
    if "Chest" in found and "Head" in found:
        path = _ancestors(found["Head"], parents)
        if found["Chest"] in path and path.index(found["Chest"]) >= 2:
            found["Neck"] = path[path.index(found["Chest"]) - 1]


def auto_map(names: Sequence[str], parents: Sequence[int], check: bool = True,
             shape: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, str]:
    """Map an unknown humanoid rig by names of its extremities and its hierarchy; with
    ``shape`` (``rig_shape.rest_shape_z_up``'s joint and chain-end positions at rest), the
    joints the names leave out are found by the rest pose's shape (``rig_shape.shape_map``).

    ``check=False`` returns what was found even when joints are missing (a UI shows the gaps);
    otherwise an incomplete mapping raises ``RigMappingError``."""
    usable = [i for i, n in enumerate(names) if not _IGNORED.search(n.split(":")[-1])]
    found: dict[str, int] = {}
    head = _topmost([i for i in usable if _has_word(names[i], ("head",))], parents)
    if head is not None:
        found["Head"] = head

    def up(i: int) -> int:
        """Parent, skipping twist/roll helpers."""
        p = parents[i]
        while p >= 0 and _IGNORED.search(names[p]):
            p = parents[p]
        return p

    for side in ("L", "R"):
        sided = [i for i in usable if bone_side(names[i]) == side]
        hand = _topmost([i for i in sided if _has_word(names[i], ("wrist", "hand"))], parents)
        if hand is not None:
            chain = [hand]
            while len(chain) < 4 and up(chain[-1]) >= 0:
                chain.append(up(chain[-1]))
            for cname, idx in zip(("Hand", "LowerArm", "UpperArm", "Shoulder"), chain):
                found[f"{cname}_{side}"] = idx
        foot = _topmost([i for i in sided if _has_word(names[i], ("foot", "ankle"))], parents)
        if foot is not None:
            found[f"Foot_{side}"] = foot
            toes = [i for i in usable if parents[i] == foot]
            # a toe-named bone one level further wins (Daz: Foot > Metatarsals > Toe)
            named = [i for i in usable if _has_word(names[i], ("toe", "ball")) and (
                parents[i] == foot or parents[i] in toes)]
            if named or toes:
                found[f"Toes_{side}"] = _topmost(named, parents) if named else toes[0]
            lower = up(foot)
            if lower >= 0:
                found[f"LowerLeg_{side}"] = lower
                if up(lower) >= 0:
                    found[f"UpperLeg_{side}"] = up(lower)
    _map_trunk(found, parents)
    mapping = {k: names[v] for k, v in found.items() if v is not None and v >= 0}
    shape_problem = _fill_by_shape(mapping, names, parents, shape, usable)
    if check:
        try:
            check_mapping(mapping, names)
        except RigMappingError as e:
            why = f"; by its rest pose: {shape_problem}" if shape_problem else ""
            found = ", ".join(f"{j}={mapping[j]}" for j in JOINT_NAMES if j in mapping)
            raise RigMappingError(
                f"{e}{why}; found {found or 'nothing'}; name the rest in a mapping preset "
                "(the panel's mapping rows, saved as JSON: the batch script's --mapping)"
            ) from None
    return mapping


def _fill_by_shape(mapping: dict[str, str], names: Sequence[str], parents: Sequence[int],
                   shape: tuple[np.ndarray, np.ndarray] | None, usable: list[int]
                   ) -> str | None:
    """Adds the joints ``mapping`` lacks from the rest pose's shape; what the shape lacks, if
    it could not."""
    if shape is None or all(j in mapping for j in JOINT_NAMES):
        return None
    from .rig_shape import RigShapeError, shape_map

    try:
        by_shape = shape_map(parents, shape[0], shape[1], usable)
    except RigShapeError as e:
        return str(e)
    mapping.update({j: names[i] for j, i in by_shape.items() if j not in mapping})
    return None


def check_mapping(mapping: dict[str, str], names: Sequence[str]) -> None:
    missing = [j for j in JOINT_NAMES if j not in mapping]
    absent = sorted({b for b in mapping.values() if b not in names})
    dupes = sorted({b for b in mapping.values() if list(mapping.values()).count(b) > 1})
    problems = []
    if missing:
        problems.append("no bone found for canonical joints: " + ", ".join(missing))
    if absent:
        problems.append("mapped bones not in the rig: " + ", ".join(absent))
    if dupes:
        problems.append("bones mapped twice: " + ", ".join(dupes))
    if problems:
        raise RigMappingError("cannot map rig; " + "; ".join(problems))


def detect_preset(names: Sequence[str]) -> str | None:
    """The first preset whose every bone exists in the rig, or None."""
    present = set(names)
    for preset, mapping in PRESETS.items():
        if all(b in present for b in mapping.values()):
            return preset
    return None


def resolve_mapping(names: Sequence[str], parents: Sequence[int], rig: str = "auto",
                    shape: tuple[np.ndarray, np.ndarray] | None = None
                    ) -> tuple[str, dict[str, str]]:
    """(preset name or 'auto', mapping) for ``rig`` = 'auto' or a preset name; ``shape``: as
    ``auto_map``'s."""
    if rig != "auto":
        if rig not in PRESETS:
            raise RigMappingError(f"unknown rig preset {rig!r}; known: auto, {', '.join(PRESETS)}")
        mapping = PRESETS[rig]
        check_mapping(mapping, names)
        return rig, dict(mapping)
    preset = detect_preset(names)
    if preset is not None:
        return preset, dict(PRESETS[preset])
    return "auto", auto_map(names, parents, shape=shape)


_S = 2.0**-0.5
# Reference poses (rotations relative to rest, wxyz) for presets whose rest pose is not a standing
# pose: the Bandai-Namco rest has every bone along its local X. Found by swinging each bone of
# standing frames onto the T-pose direction and snapping to the nearest axis-aligned frame
# (every walking frame tried gave the same table; twist deviations stayed under 30°).
CALIBRATION_POSES: dict[str, dict[str, tuple[float, float, float, float]]] = {
    "bandai": {
        "Hips": (_S, 0, 0, _S), "Spine": (_S, _S, 0, 0),
        "Shoulder_L": (0.5, -0.5, -0.5, -0.5), "Shoulder_R": (0.5, 0.5, -0.5, 0.5),
        "UpperLeg_L": (0, 0, 0, -1), "UpperLeg_R": (0, 1, 0, 0),
        "Foot_L": (_S, 0, -_S, 0), "Foot_R": (_S, 0, -_S, 0),
    },
}  # fmt: skip
