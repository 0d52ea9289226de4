"""``python -m blender_addon``: in-between a real clip, Blender reads the result, clear errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from fixture_paths import BANDAI_10S, BANDAI_WALK, CMU_CGSPEED, CMU_FBX

from blender_addon.cli import main
from blender_addon.core.bvh import read_bvh, write_bvh

ROOT = Path(__file__).resolve().parents[1]


def _blender_import(path: Path, tmp_path: Path) -> dict:
    """Import a BVH with Blender's own importer (the bpy module) in a fresh process."""
    script = textwrap.dedent(f"""
        import json, bpy
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        bpy.ops.import_anim.bvh(filepath={str(path)!r}, update_scene_fps=True,
                                update_scene_duration=True)
        obj = bpy.context.active_object
        scene = bpy.context.scene
        action = obj.animation_data.action
        if hasattr(action, "fcurves"):  # Blender 4.2 / 4.3
            curves = action.fcurves
        else:  # 4.4+: slotted actions
            from bpy_extras import anim_utils
            curves = anim_utils.action_get_channelbag_for_slot(
                action, obj.animation_data.action_slot).fcurves
        print(json.dumps({{"type": obj.type, "bones": len(obj.data.bones),
                           "keys": min(len(fc.keyframe_points) for fc in curves),
                           "fps": scene.render.fps / scene.render.fps_base}}))
    """)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "blender-user"))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env=env, timeout=300, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_inbetweens_a_ten_second_clip_that_blender_imports(tmp_path, capsys):
    out, report = tmp_path / "out.bvh", tmp_path / "report.json"
    assert main(["inbetween", str(BANDAI_10S), "--out", str(out), "--report", str(report),
                 "--policy", "none"]) == 0
    source, result = read_bvh(BANDAI_10S), read_bvh(out)
    last_key = (source.num_frames - 1) // 30 * 30
    assert result.num_frames == last_key + 1
    assert result.joint_names == source.joint_names
    assert result.frame_time_s == pytest.approx(source.frame_time_s)
    rep = json.loads(report.read_text())
    assert rep["fell"] is True and rep["fall_times_s"]  # the key tracker cannot balance
    assert len(rep["keys"]) == last_key // 30 + 1
    assert "falls: " in capsys.readouterr().out
    imported = _blender_import(out, tmp_path)
    assert imported["type"] == "ARMATURE" and imported["bones"] == len(source.joints)
    assert imported["keys"] == result.num_frames
    assert imported["fps"] == pytest.approx(30.0, abs=0.01)


def test_keeps_the_inputs_frame_rate_and_skeleton_for_a_cmu_clip(tmp_path):
    out = tmp_path / "cmu.bvh"
    assert main(["inbetween", str(CMU_CGSPEED), "--out", str(out), "--interval", "2",
                 "--policy", "none"]) == 0
    src, res = read_bvh(CMU_CGSPEED), read_bvh(out)
    assert res.frame_time_s == pytest.approx(src.frame_time_s)
    assert res.joint_names == src.joint_names
    assert res.num_frames == (src.num_frames - 1) // 240 * 240 + 1


def test_a_file_that_starts_with_a_bind_pose_is_said_to(tmp_path, capsys):
    assert main(["inbetween", str(CMU_FBX), "--out", str(tmp_path / "o.bvh"),
                 "--mode", "kinematic"]) == 0
    assert "07_01_cmu.bvh starts with 1 frame of an exported bind pose" in capsys.readouterr().err
    assert main(["inbetween", str(CMU_CGSPEED), "--out", str(tmp_path / "c.bvh"),
                 "--mode", "kinematic"]) == 0
    assert "bind pose" not in capsys.readouterr().err


@pytest.mark.parametrize("make, needle", [
    (lambda p: None, "No such file"),
    (lambda p: p.write_text("HIERARCHY\nROOT Hips\n{\n"), "bad.bvh:"),
    (lambda p: p.write_text(BANDAI_WALK.read_text().replace("Foot_L", "Paw_L")
                            .replace("Foot_R", "Paw_R")), "Foot_L"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, make, needle):
    bad = tmp_path / "bad.bvh"
    make(bad)
    assert main(["inbetween", str(bad), "--out", str(tmp_path / "o.bvh")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err
    assert not (tmp_path / "o.bvh").exists()


def test_bad_push_spec_and_bad_policy_exit_2(tmp_path, capsys):
    assert main(["inbetween", str(BANDAI_WALK), "--out", str(tmp_path / "o.bvh"),
                 "--push", "1.0:Chest:1,0:200"]) == 2
    assert "3 components" in capsys.readouterr().err
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    assert main(["inbetween", str(BANDAI_WALK), "--out", str(tmp_path / "o.bvh"),
                 "--policy", str(junk)]) == 2
    assert "junk.onnx" in capsys.readouterr().err
    assert not (tmp_path / "o.bvh").exists()


def test_help_runs_without_bpy_or_torch():
    code = ("import sys, runpy\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('bpy', 'torch'):\n"
            "            raise ImportError('blocked ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            "sys.argv = ['blender_addon', 'inbetween', '--help']\n"
            "runpy.run_module('blender_addon', run_name='__main__')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "--random-pushes" in out.stdout


def test_kinematic_reference_is_followed_and_recorded(tmp_path, capsys):
    tiny = Path(__file__).parent / "data" / "kinematic" / "tiny_kinematic.onnx"
    out = {}
    for ref in ("slerp", "kinematic"):
        args = [str(BANDAI_WALK), "--out", str(tmp_path / f"{ref}.bvh"), "--policy", "none",
                "--reference", ref, "--kinematic-model", str(tiny),
                "--report", str(tmp_path / f"{ref}.json")]
        assert main(["inbetween", *args]) == 0
        assert json.loads((tmp_path / f"{ref}.json").read_text())["reference"] == ref
        out[ref] = read_bvh(tmp_path / f"{ref}.bvh").channel_values
    assert f"({ref} reference)" in capsys.readouterr().out
    assert out["slerp"].shape == out["kinematic"].shape
    assert not (out["slerp"] == out["kinematic"]).all()


def test_a_policy_trained_on_the_learned_reference_gets_it_by_default(tmp_path, capsys):
    from policy_fixtures import linear_policy

    from blender_addon.core.defaults import default_humanoid, expected_spec

    policy = tmp_path / "tracking_kin.onnx"
    linear_policy(policy, expected_spec(default_humanoid(), observation="tracking",
                                        reference="kinematic", key_interval_s=(1 / 30, 1 / 30)))
    out = {}
    for name, extra in (("default", []), ("kinematic", ["--reference", "kinematic"]),
                        ("slerp", ["--reference", "slerp"])):
        report = tmp_path / f"{name}.json"
        assert main(["inbetween", str(BANDAI_WALK), "--out", str(tmp_path / f"{name}.bvh"),
                     "--policy", str(policy), "--report", str(report), *extra]) == 0
        out[name] = (json.loads(report.read_text())["reference"],
                     read_bvh(tmp_path / f"{name}.bvh").channel_values)
    assert out["default"][0] == "kinematic" and out["slerp"][0] == "slerp"
    assert (out["default"][1] == out["kinematic"][1]).all()
    assert not (out["default"][1] == out["slerp"][1]).all()
    assert "(kinematic reference)" in capsys.readouterr().out


def test_a_learned_reference_no_body_could_follow_is_replaced_and_said(tmp_path, capsys):
    """The walk's last key moved 12 m away: the learned motion to it is no body's."""
    motion = read_bvh(BANDAI_WALK)
    hips = motion.joint_names.index("Hips")
    column = sum(len(j.channels) for j in motion.joints[:hips]) + motion.joints[
        hips].channels.index("Xposition")
    values = motion.channel_values[:61].copy()
    values[60, column] += 1200.0  # cm: the key at 2 s
    far = tmp_path / "far.bvh"
    write_bvh(motion.__class__(motion.joints, motion.frame_time_s, values), far)
    report = tmp_path / "r.json"
    assert main(["inbetween", str(far), "--out", str(tmp_path / "o.bvh"), "--policy", "none",
                 "--reference", "kinematic", "--report", str(report)]) == 0
    err = capsys.readouterr().err
    assert "learned reference not used" in err and "unlike its training data" in err
    assert json.loads(report.read_text())["reference"] == "slerp"


def test_reference_is_refused_in_kinematic_mode(tmp_path, capsys):
    code = main(["inbetween", str(BANDAI_WALK), "--out", str(tmp_path / "o.bvh"), "--mode",
                 "kinematic", "--reference", "kinematic"])
    assert code == 2 and "--reference" in capsys.readouterr().err
    assert not (tmp_path / "o.bvh").exists()
