"""Rigs whose bone names say nothing (``Bone``, ``Bone.001``, ...) map by their rest pose's shape:
each convention's skeleton and a real CMU file with every name replaced map to the same joints
as their names do, whichever way the rig faces, and carry the same motion; a rig that is no
humanoid gets an error that says what its shape lacks."""

from __future__ import annotations

import re

import numpy as np
import pytest
from fixture_paths import CMU_CGSPEED
from rig_conventions import CONVENTIONS, convention_bvh

from blender_addon.core.bvh import parse_bvh
from blender_addon.core.clip import load_bvh_clip, source_skeleton_from_bvh
from blender_addon.core.rig_names import RigMappingError, resolve_mapping
from blender_addon.core.rig_shape import rest_shape_of_bones, rest_shape_z_up, shape_map
from blender_addon.core.rotations import quat_from_axis_angle, quat_rotate


def _anonymous(text: str) -> tuple[str, list[str]]:
    """The BVH text with joint i renamed ``Bone.{i:03d}``; the original names in order."""
    names = re.findall(r"^\s*(?:ROOT|JOINT)\s+(\S+)", text, flags=re.M)
    counter = iter(range(len(names)))
    renamed = re.sub(r"^(\s*(?:ROOT|JOINT)\s+)\S+",
                     lambda m: f"{m.group(1)}Bone.{next(counter):03d}", text, flags=re.M)
    return renamed, names


def _cases() -> dict[str, str]:
    return {**{name: convention_bvh(name) for name in sorted(CONVENTIONS)},
            "cmu_cgspeed": CMU_CGSPEED.read_text()}


@pytest.mark.parametrize("name", sorted(_cases()))
def test_a_rig_with_meaningless_names_maps_to_the_joints_its_names_give(name, tmp_path):
    text = _cases()[name]
    named = tmp_path / "named.bvh"
    named.write_text(text)
    plain, names = _anonymous(text)
    anon = tmp_path / "anon.bvh"
    anon.write_text(plain)
    by_names = load_bvh_clip(named)
    by_shape = load_bvh_clip(anon)
    assert by_shape.rig_map.preset == "auto"
    assert {j: names[int(b.split(".")[1])] for j, b in by_shape.rig_map.bones.items()} == \
        by_names.rig_map.bones
    np.testing.assert_allclose(by_shape.clip.local_quat_wxyz, by_names.clip.local_quat_wxyz,
                               atol=1e-9)
    np.testing.assert_allclose(by_shape.clip.root_pos_m, by_names.clip.root_pos_m, atol=1e-9)


def _rest(name: str) -> tuple[list[int], np.ndarray, np.ndarray, dict[str, int]]:
    motion = parse_bvh(convention_bvh(name))
    src = source_skeleton_from_bvh(motion)
    _, bones = resolve_mapping(src.names, list(src.parents))
    pos, tip = rest_shape_z_up(src)
    return list(src.parents), pos, tip, {j: src.names.index(b) for j, b in bones.items()}


@pytest.mark.parametrize("turn_deg", [90.0, 180.0, -90.0])
def test_left_and_right_come_from_where_the_toes_point_whichever_way_the_rig_faces(turn_deg):
    parents, pos, tip, expected = _rest("vrm_humanoid")
    q = quat_from_axis_angle(np.array([0.0, 0.0, np.radians(turn_deg)]))
    assert shape_map(parents, quat_rotate(q, pos), quat_rotate(q, tip)) == expected
    mirrored = np.array([-1.0, 1.0, 1.0])  # a mirror swaps the sides
    swapped = shape_map(parents, pos * mirrored, tip * mirrored)
    assert swapped["Hand_L"] == expected["Hand_R"] and swapped["Foot_R"] == expected["Foot_L"]


def test_blender_bones_heads_and_tails_give_the_same_shape():
    parents, pos, tip, expected = _rest("mpfb_game_engine")
    leaf = np.ones(len(parents), dtype=bool)
    leaf[[p for p in parents if p >= 0]] = False
    # a Blender bone's tail is its child's head, or the chain's end for the last bone
    tail = np.array([tip[j] if leaf[j] else pos[parents.index(j)] for j in range(len(pos))])
    head2, tip2 = rest_shape_of_bones(parents, pos, tail)
    assert shape_map(parents, head2, tip2) == expected


def test_a_rig_that_is_no_humanoid_is_refused_with_what_its_shape_lacks():
    names = [f"Bone.{i:03d}" for i in range(6)]
    parents = [-1, 0, 1, 2, 3, 4]
    pos = np.array([[0.0, 0.0, 0.2 * i] for i in range(6)])
    with pytest.raises(RigMappingError, match=r"no bone found.*by its rest pose: the rig has 1 "
                                              r"chain ends"):
        resolve_mapping(names, parents, shape=(pos, pos))
