"""The rig conventions animators bring (Daz Genesis 8 and 9, VRoid and VRM, MPFB's game rig,
Rigify's metarig, the UE5 mannequin, Character Creator, Mixamo; Rigify DEF- and CMU in
test_retarget.py), each as its tool exports it (names, hierarchy with twist bones, A- or T-pose
rest, cm or m, Y or Z up): mapped, a real walk put on it and read back exactly, and
in-betweened end to end by the CLI."""

from __future__ import annotations

import numpy as np
import pytest
from fixture_paths import BANDAI_WALK
from rig_conventions import CONVENTIONS, EXPECTED_TRUNK, convention_bvh

from blender_addon.cli import main
from blender_addon.core.bvh import write_bvh
from blender_addon.core.clip import bvh_from_canonical, load_bvh_clip
from blender_addon.core.keyframes import keys_every
from blender_addon.core.retarget import rotation_error_deg
from blender_addon.core.rig_names import bone_side
from blender_addon.core.skeleton import JOINT_NAMES

TRUNK = ("Hips", "Spine", "Chest", "Neck", "Head")


def _walk_on(name: str, tmp_path):
    """The convention's rig carrying the first 3 s of a real walk, as a BVH file."""
    rest = tmp_path / f"{name}_rest.bvh"
    rest.write_text(convention_bvh(name))
    loaded = load_bvh_clip(rest)
    walk = load_bvh_clip(BANDAI_WALK).clip.resampled(30.0)
    n = 91
    walk = walk.cut(0, n)
    path = tmp_path / f"{name}.bvh"
    write_bvh(bvh_from_canonical(loaded, walk), path)
    return loaded, walk, path


@pytest.mark.parametrize("name", sorted(CONVENTIONS))
def test_the_convention_maps_and_carries_a_walk_exactly(name, tmp_path):
    loaded, walk, path = _walk_on(name, tmp_path)
    bones = loaded.rig_map.bones
    assert set(bones) == set(JOINT_NAMES)
    assert tuple(bones[j] for j in TRUNK) == EXPECTED_TRUNK[name]
    for side in ("L", "R"):  # limbs on their own side, twist bones skipped
        for j in ("UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot"):
            bone = bones[f"{j}_{side}"]
            assert "twist" not in bone.lower()
            assert bone_side(bone) == side
    back = load_bvh_clip(path)
    assert back.rig_map.bones == bones
    assert rotation_error_deg(back.clip.local_quat_wxyz, walk.local_quat_wxyz).max() < 1e-3


@pytest.mark.parametrize("name", sorted(CONVENTIONS))
def test_the_cli_inbetweens_the_convention_and_keeps_its_skeleton(name, tmp_path):
    _, _, path = _walk_on(name, tmp_path)
    out = tmp_path / "out.bvh"
    assert main(["inbetween", str(path), "--out", str(out), "--mode", "kinematic"]) == 0
    given, got = load_bvh_clip(path), load_bvh_clip(out)
    assert got.motion.joint_names == given.motion.joint_names
    keys_in = keys_every(given.clip, 1.0)
    keys_out = keys_every(got.clip, 1.0)
    assert rotation_error_deg(keys_out.local_quat_wxyz, keys_in.local_quat_wxyz).max() < 0.05
    assert np.abs(keys_out.root_pos_m - keys_in.root_pos_m).max() < 1e-3
