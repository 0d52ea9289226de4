"""Skeletons of the rig conventions animators bring, as BVH files: each tool's bone names and
hierarchy (twist, share and extra spine bones where the tool has them), its rest pose (T or A),
units and up axis, on one body's proportions."""

from __future__ import annotations

import numpy as np

# Joint positions of a 1.7 m body in the canonical T-pose (metres; +X forward, +Y left, +Z up).
_POS = {
    "ground": (0, 0, 0), "hip": (0, 0, 0.98), "pelvis": (0, 0, 0.95), "spine1": (0, 0, 1.05),
    "spine2": (0, 0, 1.15), "spine3": (0, 0, 1.25), "chest": (0, 0, 1.33), "neck": (0, 0, 1.47),
    "neck2": (0, 0, 1.53), "head": (0, 0, 1.6), "head_top": (0, 0, 1.75),
    "clavicle": (0, 0.03, 1.42), "upperarm": (0, 0.17, 1.42), "elbow": (0, 0.45, 1.42),
    "wrist": (0, 0.7, 1.42), "finger": (0, 0.78, 1.42), "thigh": (0, 0.09, 0.92),
    "knee": (0, 0.09, 0.5), "ankle": (0, 0.09, 0.08), "ball": (0.13, 0.09, 0.02),
    "toe_tip": (0.2, 0.09, 0.02),
}
_ARM = ("upperarm", "elbow", "wrist", "finger")


def _position(role: str, side: str, a_pose: bool) -> np.ndarray:
    """A role ("knee", or "elbow+wrist" for the midpoint) on side "L", "R" or "C"."""
    parts = role.split("+")
    p = np.mean([np.array(_POS[r], dtype=np.float64) for r in parts], axis=0)
    if a_pose and any(r in _ARM for r in parts):  # arms 45° down about the shoulder
        s = np.array(_POS["upperarm"], dtype=np.float64)
        d = p - s
        c = np.cos(np.radians(45))
        p = s + np.array([d[0], d[1] * c, -d[1] * c])
    if side == "R":
        p = p * np.array([1, -1, 1])
    return p


# (bone, parent, role): "{s}" in a name is the side's spelling, roles on both sides are
# given once with side "S"; the first bone is the root.
CONVENTIONS: dict[str, dict] = {
    "daz_genesis8": {"sides": ("l", "r"), "unit": 100.0, "up": "Y", "a_pose": False, "bones": [
        ("hip", None, "C:hip"), ("pelvis", "hip", "C:pelvis"),
        ("abdomenLower", "hip", "C:spine1"), ("abdomenUpper", "abdomenLower", "C:spine2"),
        ("chestLower", "abdomenUpper", "C:spine3"), ("chestUpper", "chestLower", "C:chest"),
        ("neckLower", "chestUpper", "C:neck"), ("neckUpper", "neckLower", "C:neck2"),
        ("head", "neckUpper", "C:head"),
        ("{s}Collar", "chestUpper", "S:clavicle"), ("{s}ShldrBend", "{s}Collar", "S:upperarm"),
        ("{s}ShldrTwist", "{s}ShldrBend", "S:upperarm+elbow"),
        ("{s}ForearmBend", "{s}ShldrTwist", "S:elbow"),
        ("{s}ForearmTwist", "{s}ForearmBend", "S:elbow+wrist"),
        ("{s}Hand", "{s}ForearmTwist", "S:wrist"), ("{s}Mid1", "{s}Hand", "S:finger"),
        ("{s}ThighBend", "pelvis", "S:thigh"), ("{s}ThighTwist", "{s}ThighBend", "S:thigh+knee"),
        ("{s}Shin", "{s}ThighTwist", "S:knee"), ("{s}Foot", "{s}Shin", "S:ankle"),
        ("{s}Metatarsals", "{s}Foot", "S:ankle+ball"), ("{s}Toe", "{s}Metatarsals", "S:ball"),
    ]},
    "daz_genesis9": {"sides": ("l_", "r_"), "unit": 100.0, "up": "Y", "a_pose": True, "bones": [
        ("hip", None, "C:hip"), ("pelvis", "hip", "C:pelvis"), ("spine1", "hip", "C:spine1"),
        ("spine2", "spine1", "C:spine2"), ("spine3", "spine2", "C:spine3"),
        ("spine4", "spine3", "C:chest"), ("neck1", "spine4", "C:neck"),
        ("neck2", "neck1", "C:neck2"), ("head", "neck2", "C:head"),
        ("{s}shoulder", "spine4", "S:clavicle"), ("{s}upperarm", "{s}shoulder", "S:upperarm"),
        ("{s}upperarmtwist1", "{s}upperarm", "S:upperarm+elbow"),
        ("{s}forearm", "{s}upperarm", "S:elbow"),
        ("{s}forearmtwist1", "{s}forearm", "S:elbow+wrist"), ("{s}hand", "{s}forearm", "S:wrist"),
        ("{s}thigh", "pelvis", "S:thigh"), ("{s}thightwist1", "{s}thigh", "S:thigh+knee"),
        ("{s}shin", "{s}thigh", "S:knee"), ("{s}foot", "{s}shin", "S:ankle"),
        ("{s}metatarsals", "{s}foot", "S:ankle+ball"), ("{s}toes", "{s}metatarsals", "S:ball"),
    ]},
    "vroid": {"sides": ("L", "R"), "unit": 1.0, "up": "Y", "a_pose": True, "bones": [
        ("Root", None, "C:ground"), ("J_Bip_C_Hips", "Root", "C:hip"),
        ("J_Bip_C_Spine", "J_Bip_C_Hips", "C:spine1"), ("J_Bip_C_Chest", "J_Bip_C_Spine",
                                                        "C:spine3"),
        ("J_Bip_C_UpperChest", "J_Bip_C_Chest", "C:chest"),
        ("J_Bip_C_Neck", "J_Bip_C_UpperChest", "C:neck"), ("J_Bip_C_Head", "J_Bip_C_Neck",
                                                           "C:head"),
        ("J_Sec_Hair1_01", "J_Bip_C_Head", "C:head_top"),
        ("J_Bip_{s}_Shoulder", "J_Bip_C_UpperChest", "S:clavicle"),
        ("J_Bip_{s}_UpperArm", "J_Bip_{s}_Shoulder", "S:upperarm"),
        ("J_Bip_{s}_LowerArm", "J_Bip_{s}_UpperArm", "S:elbow"),
        ("J_Bip_{s}_Hand", "J_Bip_{s}_LowerArm", "S:wrist"),
        ("J_Bip_{s}_UpperLeg", "J_Bip_C_Hips", "S:thigh"),
        ("J_Bip_{s}_LowerLeg", "J_Bip_{s}_UpperLeg", "S:knee"),
        ("J_Bip_{s}_Foot", "J_Bip_{s}_LowerLeg", "S:ankle"),
        ("J_Bip_{s}_ToeBase", "J_Bip_{s}_Foot", "S:ball"),
    ]},
    "vrm_humanoid": {"sides": ("left", "right"), "unit": 1.0, "up": "Y", "a_pose": False,
                     "bones": [
        ("hips", None, "C:hip"), ("spine", "hips", "C:spine1"), ("chest", "spine", "C:spine3"),
        ("upperChest", "chest", "C:chest"), ("neck", "upperChest", "C:neck"),
        ("head", "neck", "C:head"), ("{s}Shoulder", "upperChest", "S:clavicle"),
        ("{s}UpperArm", "{s}Shoulder", "S:upperarm"), ("{s}LowerArm", "{s}UpperArm", "S:elbow"),
        ("{s}Hand", "{s}LowerArm", "S:wrist"), ("{s}UpperLeg", "hips", "S:thigh"),
        ("{s}LowerLeg", "{s}UpperLeg", "S:knee"), ("{s}Foot", "{s}LowerLeg", "S:ankle"),
        ("{s}Toes", "{s}Foot", "S:ball"),
    ]},
    "mpfb_game_engine": {"sides": ("l", "r"), "unit": 1.0, "up": "Z", "a_pose": True, "bones": [
        ("root", None, "C:ground"), ("pelvis", "root", "C:hip"),
        ("spine_01", "pelvis", "C:spine1"), ("spine_02", "spine_01", "C:spine2"),
        ("spine_03", "spine_02", "C:chest"), ("neck_01", "spine_03", "C:neck"),
        ("head", "neck_01", "C:head"), ("clavicle_{s}", "spine_03", "S:clavicle"),
        ("upperarm_{s}", "clavicle_{s}", "S:upperarm"),
        ("upperarm_twist_01_{s}", "upperarm_{s}", "S:upperarm+elbow"),
        ("lowerarm_{s}", "upperarm_{s}", "S:elbow"),
        ("lowerarm_twist_01_{s}", "lowerarm_{s}", "S:elbow+wrist"),
        ("hand_{s}", "lowerarm_{s}", "S:wrist"), ("middle_01_{s}", "hand_{s}", "S:finger"),
        ("thigh_{s}", "pelvis", "S:thigh"), ("thigh_twist_01_{s}", "thigh_{s}", "S:thigh+knee"),
        ("calf_{s}", "thigh_{s}", "S:knee"), ("calf_twist_01_{s}", "calf_{s}", "S:knee+ankle"),
        ("foot_{s}", "calf_{s}", "S:ankle"), ("ball_{s}", "foot_{s}", "S:ball"),
    ]},
    "rigify_metarig": {"sides": ("L", "R"), "unit": 1.0, "up": "Z", "a_pose": True, "bones": [
        ("spine", None, "C:hip"), ("spine.001", "spine", "C:spine1"),
        ("spine.002", "spine.001", "C:spine2"), ("spine.003", "spine.002", "C:chest"),
        ("spine.004", "spine.003", "C:neck"), ("spine.005", "spine.004", "C:neck2"),
        ("spine.006", "spine.005", "C:head"), ("shoulder.{s}", "spine.003", "S:clavicle"),
        ("upper_arm.{s}", "shoulder.{s}", "S:upperarm"), ("forearm.{s}", "upper_arm.{s}",
                                                          "S:elbow"),
        ("hand.{s}", "forearm.{s}", "S:wrist"), ("pelvis.{s}", "spine", "S:pelvis+thigh"),
        ("thigh.{s}", "spine", "S:thigh"), ("shin.{s}", "thigh.{s}", "S:knee"),
        ("foot.{s}", "shin.{s}", "S:ankle"), ("toe.{s}", "foot.{s}", "S:ball"),
        ("heel.02.{s}", "shin.{s}", "S:ankle"),
    ]},
    "ue5_mannequin": {"sides": ("l", "r"), "unit": 100.0, "up": "Z", "a_pose": True, "bones": [
        ("root", None, "C:ground"), ("pelvis", "root", "C:hip"),
        ("spine_01", "pelvis", "C:spine1"), ("spine_02", "spine_01", "C:spine2"),
        ("spine_03", "spine_02", "C:spine3"), ("spine_04", "spine_03", "C:spine3+chest"),
        ("spine_05", "spine_04", "C:chest"), ("neck_01", "spine_05", "C:neck"),
        ("neck_02", "neck_01", "C:neck2"), ("head", "neck_02", "C:head"),
        ("clavicle_{s}", "spine_05", "S:clavicle"), ("upperarm_{s}", "clavicle_{s}", "S:upperarm"),
        ("upperarm_twist_01_{s}", "upperarm_{s}", "S:upperarm+elbow"),
        ("lowerarm_{s}", "upperarm_{s}", "S:elbow"),
        ("lowerarm_twist_01_{s}", "lowerarm_{s}", "S:elbow+wrist"),
        ("hand_{s}", "lowerarm_{s}", "S:wrist"), ("index_01_{s}", "hand_{s}", "S:finger"),
        ("middle_01_{s}", "hand_{s}", "S:finger"),
        ("thigh_{s}", "pelvis", "S:thigh"), ("thigh_twist_01_{s}", "thigh_{s}", "S:thigh+knee"),
        ("calf_{s}", "thigh_{s}", "S:knee"), ("calf_twist_01_{s}", "calf_{s}", "S:knee+ankle"),
        ("foot_{s}", "calf_{s}", "S:ankle"), ("ball_{s}", "foot_{s}", "S:ball"),
    ]},
    "character_creator": {"sides": ("L_", "R_"), "unit": 100.0, "up": "Y", "a_pose": True,
                          "bones": [
        ("CC_Base_BoneRoot", None, "C:ground"), ("CC_Base_Hip", "CC_Base_BoneRoot", "C:hip"),
        ("CC_Base_Pelvis", "CC_Base_Hip", "C:pelvis"), ("CC_Base_Waist", "CC_Base_Hip", "C:spine1"),
        ("CC_Base_Spine01", "CC_Base_Waist", "C:spine2"),
        ("CC_Base_Spine02", "CC_Base_Spine01", "C:chest"),
        ("CC_Base_NeckTwist01", "CC_Base_Spine02", "C:neck"),
        ("CC_Base_NeckTwist02", "CC_Base_NeckTwist01", "C:neck2"),
        ("CC_Base_Head", "CC_Base_NeckTwist02", "C:head"),
        ("CC_Base_{s}Clavicle", "CC_Base_Spine02", "S:clavicle"),
        ("CC_Base_{s}Upperarm", "CC_Base_{s}Clavicle", "S:upperarm"),
        ("CC_Base_{s}UpperarmTwist01", "CC_Base_{s}Upperarm", "S:upperarm+elbow"),
        ("CC_Base_{s}Forearm", "CC_Base_{s}Upperarm", "S:elbow"),
        ("CC_Base_{s}ForearmTwist01", "CC_Base_{s}Forearm", "S:elbow+wrist"),
        ("CC_Base_{s}Hand", "CC_Base_{s}Forearm", "S:wrist"),
        ("CC_Base_{s}Thigh", "CC_Base_Pelvis", "S:thigh"),
        ("CC_Base_{s}ThighTwist01", "CC_Base_{s}Thigh", "S:thigh+knee"),
        ("CC_Base_{s}Calf", "CC_Base_{s}Thigh", "S:knee"),
        ("CC_Base_{s}KneeShareBone", "CC_Base_{s}Calf", "S:knee"),
        ("CC_Base_{s}Foot", "CC_Base_{s}Calf", "S:ankle"),
        ("CC_Base_{s}ToeBase", "CC_Base_{s}Foot", "S:ball"),
    ]},
    "mixamo": {"sides": ("Left", "Right"), "unit": 100.0, "up": "Y", "a_pose": False, "bones": [
        ("mixamorig:Hips", None, "C:hip"), ("mixamorig:Spine", "mixamorig:Hips", "C:spine1"),
        ("mixamorig:Spine1", "mixamorig:Spine", "C:spine3"),
        ("mixamorig:Spine2", "mixamorig:Spine1", "C:chest"),
        ("mixamorig:Neck", "mixamorig:Spine2", "C:neck"),
        ("mixamorig:Head", "mixamorig:Neck", "C:head"),
        ("mixamorig:HeadTop_End", "mixamorig:Head", "C:head_top"),
        ("mixamorig:{s}Shoulder", "mixamorig:Spine2", "S:clavicle"),
        ("mixamorig:{s}Arm", "mixamorig:{s}Shoulder", "S:upperarm"),
        ("mixamorig:{s}ForeArm", "mixamorig:{s}Arm", "S:elbow"),
        ("mixamorig:{s}Hand", "mixamorig:{s}ForeArm", "S:wrist"),
        ("mixamorig:{s}HandIndex1", "mixamorig:{s}Hand", "S:finger"),
        ("mixamorig:{s}HandMiddle1", "mixamorig:{s}Hand", "S:finger"),
        ("mixamorig:{s}UpLeg", "mixamorig:Hips", "S:thigh"),
        ("mixamorig:{s}Leg", "mixamorig:{s}UpLeg", "S:knee"),
        ("mixamorig:{s}Foot", "mixamorig:{s}Leg", "S:ankle"),
        ("mixamorig:{s}ToeBase", "mixamorig:{s}Foot", "S:ball"),
        ("mixamorig:{s}Toe_End", "mixamorig:{s}ToeBase", "S:toe_tip"),
    ]},
}  # fmt: skip

# A generated Rigify rig's ORG- bones: the metarig's hierarchy under its generated names.
_META = CONVENTIONS["rigify_metarig"]
CONVENTIONS["rigify_org"] = {**_META, "bones": [
    ("ORG-" + n, "ORG-" + p if p else None, r) for n, p, r in _META["bones"]]}

# What each convention's trunk must map to (the limbs are checked by name in the tests).
EXPECTED_TRUNK = {
    "daz_genesis8": ("hip", "abdomenLower", "chestUpper", "neckLower", "head"),
    "daz_genesis9": ("hip", "spine1", "spine4", "neck1", "head"),
    "vroid": ("J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_C_UpperChest", "J_Bip_C_Neck",
              "J_Bip_C_Head"),
    "vrm_humanoid": ("hips", "spine", "upperChest", "neck", "head"),
    "mpfb_game_engine": ("pelvis", "spine_01", "spine_03", "neck_01", "head"),
    "rigify_metarig": ("spine", "spine.001", "spine.003", "spine.004", "spine.006"),
    "ue5_mannequin": ("pelvis", "spine_01", "spine_05", "neck_01", "head"),
    "character_creator": ("CC_Base_Hip", "CC_Base_Waist", "CC_Base_Spine02", "CC_Base_NeckTwist01",
                          "CC_Base_Head"),
    "rigify_org": ("ORG-spine", "ORG-spine.001", "ORG-spine.003", "ORG-spine.004",
                   "ORG-spine.006"),
    "mixamo": ("mixamorig:Hips", "mixamorig:Spine", "mixamorig:Spine2", "mixamorig:Neck",
               "mixamorig:Head"),
}


def _bones(conv: dict) -> list[tuple[str, str | None, np.ndarray]]:
    out = []
    for name, parent, role in conv["bones"]:
        kind, r = role.split(":")
        sides = ((conv["sides"][0], "L"), (conv["sides"][1], "R")) if kind == "S" else (("", "C"),)
        for spelled, side in sides:
            out.append((name.format(s=spelled), parent.format(s=spelled) if parent else None,
                        _position(r, side, conv["a_pose"])))
    return out


def convention_bvh(name: str) -> str:
    """The convention's skeleton at rest as BVH text (two frames), in its units and axes."""
    conv = CONVENTIONS[name]
    to_file = np.eye(3) if conv["up"] == "Z" else np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]])
    bones = _bones(conv)
    pos = {n: to_file @ p * conv["unit"] for n, _, p in bones}
    children: dict[str | None, list[str]] = {}
    for n, parent, _ in bones:
        children.setdefault(parent, []).append(n)
    lines = ["HIERARCHY"]
    end = to_file @ np.array([0.0, 0.0, 0.05]) * conv["unit"]

    def emit(n: str, parent: str | None, depth: int) -> None:
        ind = "\t" * depth
        off = pos[n] - (pos[parent] if parent else 0.0)
        lines.append(f"{ind}{'JOINT' if parent else 'ROOT'} {n}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        chans = ("6 Xposition Yposition Zposition " if parent is None else "3 ")
        lines.append(f"{ind}\tCHANNELS {chans}Zrotation Xrotation Yrotation")
        for c in children.get(n, []):
            emit(c, n, depth + 1)
        if not children.get(n):
            lines.extend([f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET {end[0]:.6f} "
                          f"{end[1]:.6f} {end[2]:.6f}", f"{ind}\t}}"])
        lines.append(f"{ind}}}")

    root = children[None][0]
    emit(root, None, 0)
    n_ch = 6 + 3 * (len(bones) - 1)
    frame = " ".join(f"{v:.6f}" for v in list(pos[root]) + [0.0] * (n_ch - 3))
    lines += ["MOTION", "Frames: 2", "Frame Time: 0.0333333", frame, frame]
    return "\n".join(lines) + "\n"
