"""BVH reading, writing and posing on real clips (Bandai-Namco, CMU) and on broken copies."""

import functools
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from blender_addon.core import bvh
from blender_addon.core.rotations import matrix_from_quat, quat_from_euler, quat_normalize

DATA = Path(__file__).parent / "data"
BANDAI = DATA / "bandai"
BANDAI_WALK = BANDAI / "dataset-2_walk_normal_001.bvh"
BANDAI_LONG = BANDAI / "dataset-2_walk_elderly_004.bvh"  # 466 frames, 15.5 s
CMU_CGSPEED = DATA / "cmu" / "131_01.bvh"
CMU_FROM_FBX = DATA / "cmu" / "07_01_cmu.bvh"
BANDAI_CLIPS = sorted(BANDAI.glob("*.bvh"))
ROUND_TRIP_CLIPS = [BANDAI_WALK, CMU_CGSPEED, CMU_FROM_FBX]


@functools.cache
def _read(path: Path) -> bvh.BvhMotion:
    return bvh.read_bvh(path)  # shared between tests: use .copy() before changing one


def test_bandai_header_and_skeleton_are_read_as_in_the_file():
    m = _read(BANDAI_WALK)
    assert (m.num_frames, m.channel_values.shape[1], len(m.joints)) == (273, 132, 22)
    assert m.joint_names[:3] == ["joint_Root", "Hips", "Spine"]
    assert m.frame_time_s == pytest.approx(0.0333333) and m.fps == pytest.approx(30.0, abs=1e-3)
    assert m.parents[:4].tolist() == [-1, 0, 1, 2]
    assert m.channel_slice(1) == slice(6, 12)
    assert {m.rotation_order(j) for j in range(22)} == {"ZXY"}
    assert sum(j.end_site is not None for j in m.joints) == 5
    np.testing.assert_allclose(m.offsets[1], [-0.726466, 93.3139, -2.00062])
    np.testing.assert_allclose(m.channel_values[0, 6:9], [1.12056, 93.1488, -543.347])


def test_cgspeed_file_with_crlf_and_three_channel_joints_is_read():
    assert b"\r\n" in CMU_CGSPEED.read_bytes()[:100]
    m = _read(CMU_CGSPEED)
    assert (m.num_frames, len(m.joints), m.channel_values.shape[1]) == (994, 31, 6 + 30 * 3)
    assert m.joint_names[1] == "LHipJoint"  # the file has "JOINT LHipJoint \r"
    assert m.joints[0].channels[:3] == ("Xposition", "Yposition", "Zposition")
    assert m.rotation_order(0) == "ZYX" and m.rotation_order(5) == "ZYX"
    assert m.frame_time_s == pytest.approx(1 / 120, abs=1e-7)


@pytest.mark.parametrize("path", ROUND_TRIP_CLIPS, ids=lambda p: p.name)
def test_write_then_read_reproduces_hierarchy_and_channel_values(path, tmp_path):
    m = _read(path)
    bvh.write_bvh(m, tmp_path / "out.bvh")
    back = bvh.read_bvh(tmp_path / "out.bvh")
    assert back.joint_names == m.joint_names
    assert back.parents.tolist() == m.parents.tolist()
    assert [j.channels for j in back.joints] == [j.channels for j in m.joints]
    for a, b in zip(back.joints, m.joints, strict=True):
        assert (a.end_site is None) == (b.end_site is None)
        if a.end_site is not None:
            np.testing.assert_allclose(a.end_site, b.end_site, atol=1e-5)
    np.testing.assert_allclose(back.offsets, m.offsets, atol=1e-5)
    np.testing.assert_allclose(back.channel_values, m.channel_values, atol=1e-5, rtol=0)
    assert back.frame_time_s == pytest.approx(m.frame_time_s, abs=1e-7)


def test_written_file_uses_tabs_and_seven_decimal_frame_time(tmp_path):
    bvh.write_bvh(_read(BANDAI_WALK), tmp_path / "out.bvh")
    text = (tmp_path / "out.bvh").read_text()
    assert "\n\tJOINT Hips\n" in text and "\n\t\tOFFSET -0.726466 93.313900 -2.000620\n" in text
    assert "\nFrames:\t273\nFrame Time:\t0.0333333\n" in text


@pytest.mark.parametrize("path", ROUND_TRIP_CLIPS, ids=lambda p: p.name)
def test_local_rotations_match_scipy_intrinsic_euler_in_each_joints_order(path):
    m = _read(path)
    frames = np.arange(0, m.num_frames, 7)
    got = matrix_from_quat(m.local_rotations_quat_wxyz()[frames])
    checked = 0
    for j in range(len(m.joints)):
        cols = [m.channel_slice(j).start + k for k, c in enumerate(m.joints[j].channels)
                if c.endswith("rotation")]
        if not cols:
            continue
        want = Rotation.from_euler(m.rotation_order(j), m.channel_values[frames][:, cols],
                                   degrees=True).as_matrix()
        np.testing.assert_allclose(got[:, j], want, atol=1e-12)
        checked += 1
    assert checked == len(m.joints)


def test_local_translations_take_position_channels_else_offsets():
    m = _read(CMU_CGSPEED)
    t = m.local_translations()
    np.testing.assert_array_equal(t[:, 0], m.channel_values[:, 0:3])
    np.testing.assert_array_equal(t[5, 1:], m.offsets[1:])


def test_forward_kinematics_of_a_hand_built_two_joint_file():
    text = ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition "
            "Zrotation Xrotation Yrotation\n JOINT b\n {\n  OFFSET 2 0 0\n  CHANNELS 3 "
            "Zrotation Xrotation Yrotation\n  End Site\n  {\n   OFFSET 0 0 1\n  }\n }\n}\n"
            "MOTION\nFrames: 1\nFrame Time: 0.5\n10 20 30 90 0 0 0 90 0\n")
    m = bvh.parse_bvh(text)
    rot_g, pos_g = m.global_transforms()
    # root turned 90 deg about Z: its +X offset child lands on +Y of the root position
    np.testing.assert_allclose(pos_g[0], [[10, 20, 30], [10, 22, 30]], atol=1e-12)
    # b adds 90 deg about X: total Rz(90) @ Rx(90) maps +Z to +X
    np.testing.assert_allclose(matrix_from_quat(rot_g[0, 1]) @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    assert m.fps == 2.0


def test_bandai_first_frame_stands_head_above_hips_and_toes_on_the_floor():
    m = _read(BANDAI_WALK)
    up = "XYZ".index(bvh.detect_up_axis(m))
    _, pos = m.global_transforms()
    idx = {n: i for i, n in enumerate(m.joint_names)}
    assert pos[0, idx["Head"], up] - pos[0, idx["Hips"], up] > 40.0  # cm
    toes = pos[0, [idx["Toes_L"], idx["Toes_R"]], up]
    assert np.all((toes > -2.0) & (toes < 10.0))


@pytest.mark.parametrize(("path", "axis"), [*((p, "Y") for p in BANDAI_CLIPS),
                                             (CMU_CGSPEED, "Y"), (CMU_FROM_FBX, "Z")],
                         ids=lambda v: getattr(v, "name", v))
def test_detect_up_axis_finds_the_tall_axis(path, axis):
    assert bvh.detect_up_axis(_read(path)) == axis


@pytest.mark.parametrize("path", BANDAI_CLIPS, ids=lambda p: p.name)
def test_detect_unit_scale_says_centimetres_for_bandai(path):
    assert bvh.detect_unit_scale_m(_read(path)) == 0.01


@pytest.mark.parametrize("path", [CMU_CGSPEED, CMU_FROM_FBX], ids=lambda p: p.name)
def test_detect_unit_scale_is_near_the_cmu_unit(path):
    assert bvh.detect_unit_scale_m(_read(path)) == pytest.approx(0.0564, rel=0.15)


@pytest.mark.parametrize(("factor", "scale_m"), [(0.01, 1.0), (1 / 2.54, 0.0254)])
def test_detect_unit_scale_recognises_metres_and_inches(factor, scale_m):
    m = _read(BANDAI_WALK).copy()
    for j, joint in enumerate(m.joints):
        joint.offset = joint.offset * factor
        cols = [m.channel_slice(j).start + k for k, c in enumerate(joint.channels)
                if c.endswith("position")]
        m.channel_values[:, cols] *= factor
    assert bvh.detect_unit_scale_m(m) == scale_m


def test_parses_every_frame_and_channel_of_the_466_frame_clip():
    assert bvh.parse_bvh(BANDAI_LONG.read_text()).channel_values.shape == (466, 132)


# --- malformed files: a 3-frame file cut from the Bandai walk (MOTION at line 132) -------------

def _small_lines() -> list[str]:
    lines = BANDAI_WALK.read_text().splitlines()
    assert lines[131] == "MOTION"
    return lines[:132] + ["Frames:\t3"] + lines[133:137]  # frames on lines 135-137


def _set_token(lines: list[str], line: int, index: int, token: str) -> list[str]:
    toks = lines[line - 1].split()
    toks[index] = token
    return lines[: line - 1] + [" ".join(toks)] + lines[line:]


BROKEN = {
    "truncated_hierarchy": (lambda ls: ls[:60], 60),
    "truncated_frames": (lambda ls: ls[:136], 136),
    "truncated_mid_line": (lambda ls: ls[:136] + [ls[136][:300]], 137),
    "channels_count_mismatch": (lambda ls: _set_token(ls, 5, 1, "5"), 5),
    "unknown_channel": (lambda ls: _set_token(ls, 9, 4, "Wrotation"), 9),
    "frame_missing_a_value": (lambda ls: ls[:135] + [ls[135].rsplit(" ", 1)[0]] + ls[136:], 136),
    "non_number": (lambda ls: _set_token(ls, 136, 40, "1.2.3"), 136),
    "nan": (lambda ls: _set_token(ls, 137, 7, "nan"), 137),
    "inf": (lambda ls: _set_token(ls, 135, 0, "-inf"), 135),
    "zero_frames": (lambda ls: ls[:132] + ["Frames: 0"] + ls[133:134], 133),
    "missing_motion": (lambda ls: ls[:131] + ls[132:], 132),
    "hierarchy_only": (lambda ls: ls[:131], 131),
    "zero_frame_time": (lambda ls: ls[:133] + ["Frame Time: 0"] + ls[134:], 134),
    "text_frame_time": (lambda ls: ls[:133] + ["Frame Time: fast"] + ls[134:], 134),
    "more_frames_than_declared": (lambda ls: ls + [ls[-1]], 138),
    "no_hierarchy_keyword": (lambda ls: ls[1:], 1),
}


@pytest.mark.parametrize("case", BROKEN)
def test_malformed_file_raises_bvh_error_naming_file_and_line(case, tmp_path):
    mutate, line = BROKEN[case]
    path = tmp_path / "broken.bvh"
    path.write_text("\n".join(mutate(_small_lines())) + "\n")
    with pytest.raises(bvh.BvhError) as err:
        bvh.read_bvh(path)
    assert f"broken.bvh:{line}: " in str(err.value)
    assert (err.value.path, err.value.line) == (str(path), line)


def test_small_cut_file_parses_with_crlf_blank_lines_and_extra_spaces():
    lines = _small_lines()
    messy = "\r\n".join(["", *("  " + ln + "   " for ln in lines[:134]), "", *lines[134:], ""])
    m, clean = bvh.parse_bvh(messy), bvh.parse_bvh("\n".join(lines))
    assert m.joint_names == clean.joint_names and m.num_frames == 3
    np.testing.assert_array_equal(m.channel_values, clean.channel_values)


def test_motion_rejects_channel_values_of_the_wrong_width():
    m = _read(BANDAI_WALK)
    with pytest.raises(ValueError, match="expected \\[F, 132\\]"):
        bvh.BvhMotion(m.joints, m.frame_time_s, np.zeros((2, 131)))


# --- with_local_rotations ---------------------------------------------------------------------

def _random_quats(shape: tuple[int, ...], seed: int) -> np.ndarray:
    return quat_normalize(np.random.default_rng(seed).normal(size=shape + (4,)))


@pytest.mark.parametrize("path", ROUND_TRIP_CLIPS, ids=lambda p: p.name)
def test_with_local_rotations_reproduces_random_rotations_through_a_written_file(path, tmp_path):
    m = _read(path)
    quats = _random_quats((40, len(m.joints)), seed=len(m.joints))
    locked_rad = np.array([[0.3, np.pi / 2, -1.1], [2.0, -np.pi / 2, 0.4]])  # middle angle ±90°
    for j in range(len(m.joints)):
        quats[5:7, j] = quat_from_euler(locked_rad, m.rotation_order(j))
    new = m.with_local_rotations(quats, frame_time_s=0.05)
    want = matrix_from_quat(quats)
    np.testing.assert_allclose(matrix_from_quat(new.local_rotations_quat_wxyz()), want, atol=1e-6)
    bvh.write_bvh(new, tmp_path / "new.bvh")
    back = bvh.read_bvh(tmp_path / "new.bvh")
    assert back.num_frames == 40 and back.frame_time_s == pytest.approx(0.05)
    np.testing.assert_allclose(matrix_from_quat(back.local_rotations_quat_wxyz()), want, atol=1e-6)


def test_with_local_rotations_of_own_rotations_keeps_the_pose():
    m = _read(CMU_FROM_FBX)
    new = m.with_local_rotations(m.local_rotations_quat_wxyz())
    np.testing.assert_allclose(new.global_transforms()[1], m.global_transforms()[1], atol=1e-9)
    np.testing.assert_array_equal(new.local_translations(), m.local_translations())


def test_with_local_rotations_sets_root_translation_and_repeats_other_positions():
    m = _read(BANDAI_WALK)
    root_translation = np.stack([np.arange(10.0), np.full(10, 90.0), -np.arange(10.0)], axis=1)
    new = m.with_local_rotations(_random_quats((10, 22), seed=3), root_translation,
                                 translation_joint=1)  # Bandai: the translation is on Hips
    np.testing.assert_array_equal(new.local_translations()[:, 1], root_translation)
    np.testing.assert_array_equal(new.local_translations()[:, 2:],
                                  np.broadcast_to(m.local_translations()[0, 2:], (10, 20, 3)))
    np.testing.assert_array_equal(new.channel_values[:, 0:3], 0.0)  # joint_Root stays put
