"""Rig maps: presets and the automatic mapper, lossless round trips, qpos forward kinematics."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from fixture_paths import BANDAI_WALK, CMU_CGSPEED, CMU_FBX

from blender_addon.core.clip import bvh_from_canonical, load_bvh_clip
from blender_addon.core.humanoid import build_humanoid
from blender_addon.core.kinematics import QposLayout, pose_to_qpos
from blender_addon.core.retarget import rotation_error_deg
from blender_addon.core.rig_names import PRESETS, RigMappingError, auto_map, resolve_mapping
from blender_addon.core.rotations import quat_rotate
from blender_addon.core.skeleton import JOINT_NAMES


@pytest.mark.parametrize("path, preset", [(BANDAI_WALK, "bandai"), (CMU_CGSPEED, "cmu_cgspeed"),
                                          (CMU_FBX, "cmu_fbx")])
def test_presets_are_detected_and_auto_mapper_agrees(path, preset):
    loaded = load_bvh_clip(path)
    assert loaded.rig_map.preset == preset
    motion = loaded.motion
    assert auto_map(motion.joint_names, list(motion.parents)) == PRESETS[preset]


def test_auto_mapper_handles_mixamo_names_twist_bones_and_extra_spine():
    names, parents = [], []

    def add(name, parent):
        names.append(name)
        parents.append(names.index(parent) if parent else -1)

    add("mixamorig:Hips", None)
    for n, p in ([("Spine", "Hips"), ("Spine1", "Spine"), ("Spine2", "Spine1"),
                                ("Neck", "Spine2"), ("Head", "Neck"), ("HeadTop_End", "Head")]):
        add("mixamorig:" + n, "mixamorig:" + p)
    for side in ("Left", "Right"):
        chain = [("Shoulder", "Spine2"), ("Arm", "Shoulder"), ("ForeArm", "Arm"),
                 ("ForeArmTwist", "ForeArm"), ("Hand", "ForeArmTwist"),
                 ("HandIndex1", "Hand"), ("UpLeg", "Hips"), ("Leg", "UpLeg"), ("Foot", "Leg"),
                 ("ToeBase", "Foot"), ("Toe_End", "ToeBase")]
        for n, p in chain:
            parent = "mixamorig:" + (p if p in ("Spine2", "Hips") else side + p)
            add("mixamorig:" + side + n, parent)
    mapping = auto_map(names, parents)
    assert mapping["LowerArm_L"] == "mixamorig:LeftForeArm"  # twist bone skipped
    assert mapping["Chest"] == "mixamorig:Spine2"  # Spine1 merged
    assert mapping["Toes_R"] == "mixamorig:RightToeBase"
    assert set(mapping) == set(JOINT_NAMES)


def test_unmappable_rig_error_lists_the_missing_joints():
    names = ["root", "body", "arm_L", "hand_L"]
    with pytest.raises(RigMappingError) as err:
        resolve_mapping(names, [-1, 0, 1, 2])
    msg = str(err.value)
    for joint in ("Foot_L", "Foot_R", "Hand_R", "Hips"):
        assert joint in msg
    assert "Hand_L=hand_L" in msg and "mapping preset" in msg  # what it found, and the fix


def test_unknown_preset_is_rejected_with_the_known_ones():
    with pytest.raises(RigMappingError, match="mixamo"):
        resolve_mapping(["Hips"], [-1], "no-such-rig")


@pytest.mark.parametrize("path", [BANDAI_WALK, CMU_CGSPEED, CMU_FBX])
def test_canonical_and_back_is_lossless_on_mapped_joints(path, tmp_path):
    from blender_addon.core.bvh import read_bvh, write_bvh

    loaded = load_bvh_clip(path)
    out = tmp_path / "back.bvh"
    write_bvh(bvh_from_canonical(loaded, loaded.clip), out)
    rot_a, pos_a = loaded.motion.global_transforms()
    rot_b, pos_b = read_bvh(out).global_transforms()
    sel = list(loaded.rig_map.bone_index)
    assert rotation_error_deg(rot_a[:, sel], rot_b[:, sel]).max() < 1e-3
    hips = sel[0]
    assert np.abs(pos_a[:, hips] - pos_b[:, hips]).max() < 1e-4  # file units, 6 decimals


def test_bandai_qpos_forward_kinematics_reproduces_global_joint_positions(bandai_walk):
    clip, rm = bandai_walk.clip, bandai_walk.rig_map
    humanoid = build_humanoid(clip.skeleton)
    model = humanoid.compile()
    layout = QposLayout.of(humanoid, model)
    qpos = pose_to_qpos(layout, clip.root_pos_m, clip.local_quat_wxyz)
    data = mujoco.MjData(model)
    body = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in JOINT_NAMES]
    sim_pos = []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        sim_pos.append(data.xpos[body].copy())
    _, pos = bandai_walk.motion.global_transforms()
    ref = quat_rotate(rm.axes_quat_wxyz, pos[:, list(rm.bone_index)]) * rm.unit_scale_m
    err = np.linalg.norm(np.array(sim_pos) - ref, axis=-1)
    assert err.mean() < 0.01
    assert err[:, 0].max() < 1e-6  # the root is placed exactly


def test_cmu_clip_retargets_onto_the_default_humanoid_with_feet_on_the_floor(default_humanoid):
    clip = load_bvh_clip(CMU_CGSPEED).clip.on_skeleton(default_humanoid.skeleton)
    model = default_humanoid.compile()
    layout = QposLayout.of(default_humanoid, model)
    qpos = pose_to_qpos(layout, clip.root_pos_m, clip.local_quat_wxyz)
    data = mujoco.MjData(model)
    feet = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)
            for n in ("Foot_L", "Toes_L", "Foot_R", "Toes_R")]
    lowest = []
    for q in qpos[::4]:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        low = np.inf
        for g in feet:  # lowest corner of each foot box
            half = model.geom_size[g]
            corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).T.reshape(-1, 3) * half
            world = data.geom_xpos[g] + corners @ data.geom_xmat[g].reshape(3, 3).T
            low = min(low, world[:, 2].min())
        lowest.append(low)
    assert abs(min(lowest)) < 0.03


def test_auto_mapper_maps_a_rig_no_preset_names():
    """Unreal Engine 5 mannequin names (no preset has them): five spine bones, two neck bones,
    twist bones beside the limbs, toes named ball_l."""
    names, parents = [], []

    def add(name, parent):
        names.append(name)
        parents.append(names.index(parent) if parent else -1)

    add("root", None)
    add("pelvis", "root")
    for n, p in (("spine_01", "pelvis"), ("spine_02", "spine_01"), ("spine_03", "spine_02"),
                 ("spine_04", "spine_03"), ("spine_05", "spine_04"), ("neck_01", "spine_05"),
                 ("neck_02", "neck_01"), ("head", "neck_02")):
        add(n, p)
    for s in ("l", "r"):
        for n, p in (("clavicle", "spine_05"), ("upperarm", "clavicle"),
                     ("upperarm_twist_01", "upperarm"), ("lowerarm", "upperarm"),
                     ("lowerarm_twist_01", "lowerarm"), ("hand", "lowerarm"),
                     ("index_01", "hand"), ("thigh", "pelvis"), ("thigh_twist_01", "thigh"),
                     ("calf", "thigh"), ("calf_twist_01", "calf"), ("foot", "calf"),
                     ("ball", "foot")):
            add(f"{n}_{s}", f"{p}_{s}" if p not in ("spine_05", "pelvis") else p)
    assert PRESETS.keys().isdisjoint({"ue5", "unreal"})
    mapping = auto_map(names, parents)
    assert set(mapping) == set(JOINT_NAMES)
    assert (mapping["Hips"], mapping["Spine"], mapping["Chest"]) == ("pelvis", "spine_01",
                                                                     "spine_05")
    assert (mapping["Neck"], mapping["Head"]) == ("neck_01", "head")
    assert [mapping[f"{j}_R"] for j in ("Shoulder", "UpperArm", "LowerArm", "Hand")] == [
        "clavicle_r", "upperarm_r", "lowerarm_r", "hand_r"]
    assert [mapping[f"{j}_L"] for j in ("UpperLeg", "LowerLeg", "Foot", "Toes")] == [
        "thigh_l", "calf_l", "foot_l", "ball_l"]


def test_rigify_deform_names_are_detected_and_give_the_same_motion(tmp_path):
    """A CMU clip with its bones renamed to Rigify's deform names (DEF-spine ... DEF-spine.006
    carry no 'head' word): detected as the Rigify preset, the same canonical motion as the
    original names give, and mapped back exactly."""
    import re

    from blender_addon.core.bvh import read_bvh, write_bvh

    rename = {PRESETS["cmu_cgspeed"][j]: PRESETS["rigify"][j] for j in JOINT_NAMES}
    text = re.sub(r"(JOINT\s+)(\S+)", lambda m: m.group(1) + rename.get(m.group(2), m.group(2)),
                  CMU_CGSPEED.read_text())
    text = re.sub(r"(ROOT\s+)(\S+)", lambda m: m.group(1) + rename.get(m.group(2), m.group(2)),
                  text)
    src = tmp_path / "rigify.bvh"
    src.write_text(text)
    loaded, original = load_bvh_clip(src), load_bvh_clip(CMU_CGSPEED)
    assert loaded.rig_map.preset == "rigify"
    np.testing.assert_allclose(loaded.clip.local_quat_wxyz, original.clip.local_quat_wxyz,
                               atol=1e-9)
    np.testing.assert_allclose(loaded.clip.root_pos_m, original.clip.root_pos_m, atol=1e-9)
    out = tmp_path / "back.bvh"
    write_bvh(bvh_from_canonical(loaded, loaded.clip), out)
    rot_a, _ = loaded.motion.global_transforms()
    rot_b, _ = read_bvh(out).global_transforms()
    sel = list(loaded.rig_map.bone_index)
    assert rotation_error_deg(rot_a[:, sel], rot_b[:, sel]).max() < 1e-3


def test_auto_mapper_finds_the_root_where_the_spine_branches_off_above_the_pelvis():
    """Character Creator / iClone (CC_Base_*): the spine (Waist) and the legs' Pelvis are
    siblings under CC_Base_Hip; twist and share bones beside the limbs."""
    names, parents = [], []

    def add(name, parent):
        names.append("CC_Base_" + name)
        parents.append(names.index("CC_Base_" + parent) if parent else -1)

    add("BoneRoot", None)
    add("Hip", "BoneRoot")
    for n, p in (("Pelvis", "Hip"), ("Waist", "Hip"), ("Spine01", "Waist"),
                 ("Spine02", "Spine01"), ("NeckTwist01", "Spine02"),
                 ("NeckTwist02", "NeckTwist01"), ("Head", "NeckTwist02"), ("JawRoot", "Head")):
        add(n, p)
    for s in ("L", "R"):
        for n, p in (("Clavicle", "Spine02"), ("Upperarm", "Clavicle"),
                     ("UpperarmTwist01", "Upperarm"), ("Forearm", "Upperarm"),
                     ("ForearmTwist01", "Forearm"), ("Hand", "Forearm"), ("Thigh", "Pelvis"),
                     ("ThighTwist01", "Thigh"), ("Calf", "Thigh"), ("KneeShareBone", "Calf"),
                     ("Foot", "Calf"), ("ToeBase", "Foot")):
            add(f"{s}_{n}", f"{s}_{p}" if p not in ("Spine02", "Pelvis") else p)
    mapping = auto_map(names, parents)
    assert set(mapping) == set(JOINT_NAMES)
    assert [mapping[j] for j in ("Hips", "Spine", "Chest", "Neck", "Head")] == [
        "CC_Base_Hip", "CC_Base_Waist", "CC_Base_Spine02", "CC_Base_NeckTwist01", "CC_Base_Head"]
    assert [mapping[f"{j}_L"] for j in ("UpperLeg", "LowerLeg", "Foot", "Toes", "LowerArm")] == [
        "CC_Base_L_Thigh", "CC_Base_L_Calf", "CC_Base_L_Foot", "CC_Base_L_ToeBase",
        "CC_Base_L_Forearm"]


def test_a_performer_of_other_proportions_maps_to_the_same_canonical_motion(tmp_path,
                                                                           default_humanoid):
    """Every bone 0.9-1.1 × its length (the legs one common factor, with the root's travel:
    the same motion by a performer of other proportions) gives the same motion on the
    humanoid: the retarget carries rotations and scales the root path with the legs, so
    bone-length scaling of the training mocap is no augmentation at all."""
    from blender_addon.core.bvh import read_bvh, write_bvh
    from blender_addon.core.kinematics import forward_kinematics

    rng = np.random.default_rng(0)
    motion = read_bvh(BANDAI_WALK)
    legs = 1.08
    for j, joint in enumerate(motion.joints):
        factor = legs if ("Leg" in joint.name or joint.name.startswith(("Foot", "Toes"))) \
            else rng.uniform(0.9, 1.1)
        joint.offset = joint.offset * factor
        if joint.end_site is not None:
            joint.end_site = joint.end_site * factor
        cols = motion.channel_slice(j).start + np.array(
            [i for i, c in enumerate(joint.channels) if "position" in c], dtype=int)
        motion.channel_values[:, cols] *= legs
    write_bvh(motion, tmp_path / "other_proportions.bvh")
    sk = default_humanoid.skeleton
    a = load_bvh_clip(BANDAI_WALK).clip.on_skeleton(sk)
    b = load_bvh_clip(tmp_path / "other_proportions.bvh").clip.on_skeleton(sk)
    assert rotation_error_deg(a.local_quat_wxyz, b.local_quat_wxyz).max() < 0.5
    pos_a = forward_kinematics(sk, a.root_pos_m, a.local_quat_wxyz)[1]
    pos_b = forward_kinematics(sk, b.root_pos_m, b.local_quat_wxyz)[1]
    assert np.linalg.norm(pos_a - pos_b, axis=-1).max() < 2e-3
    assert np.linalg.norm(a.root_pos_m[-1] - a.root_pos_m[0]) > 1.0  # it walks somewhere
