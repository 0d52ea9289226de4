"""The batch script both ways: ``python blender_addon/batch.py SCENE.blend ...`` with the bpy
module (a real process), and Blender's ``... --python batch.py -- ARGS`` argument path."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import bpy
import pytest
from rigs import action_state

from blender_addon.batch import main, parse_random, split_argv
from blender_addon.blender.bake_options import RandomPushSpec

BATCH = Path(__file__).resolve().parents[2] / "blender_addon" / "batch.py"


def run_script(*args, tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    return subprocess.run([sys.executable, str(BATCH), *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=300, cwd=tmp_path)


def test_arguments_after_double_dash_are_the_scripts_under_blender():
    argv = ["blender", "-b", "s.blend", "--python", "batch.py", "--", "--armature", "A"]
    assert split_argv(argv) == (["--armature", "A"], True)
    assert split_argv(["batch.py", "s.blend", "--armature", "A"]) == (
        ["s.blend", "--armature", "A"], False)
    assert parse_random("4") == RandomPushSpec(4)
    assert parse_random("4:0.5:300") == RandomPushSpec(4, 0.5, 300.0)
    with pytest.raises(ValueError, match="numbers expected"):
        parse_random("x:1")


def test_bpy_module_run_bakes_and_saves_with_exit_code_0(scene, tmp_path):
    path, name, keys_before = scene
    out, report = tmp_path / "out" / "baked.blend", tmp_path / "report.json"
    done = run_script(path, "--armature", name, "--out", out, "--policy", "none",
                      "--push", "61:Chest:0,1,0:200:0.2", "--random-pushes", "2",
                      "--report", report, tmp_path=tmp_path)
    assert done.returncode == 0, done.stderr
    assert f"{out}: 271 frames baked into" in done.stdout
    rep = json.loads(report.read_text())
    assert rep["pushes"] >= 2 and rep["timings_s"]["simulate_s"] > 0
    bpy.ops.wm.open_mainfile(filepath=str(out))
    obj = bpy.data.objects[name]
    assert obj.animation_data.action.name.endswith("_physics")
    assert action_state(obj, obj.physics_inbetween.source_action) == keys_before


def test_bpy_module_run_exits_3_when_the_simulation_blows_up(scene, tmp_path):
    path, name, _ = scene
    out = tmp_path / "never.blend"
    done = run_script(path, "--armature", name, "--out", out, "--policy", "none",
                      "--push", "40:Chest:1,0,0:1e6", tmp_path=tmp_path)
    assert done.returncode == 3
    assert done.stderr.strip().splitlines()[-1].startswith("error: character 0: the simulation")
    assert not out.exists()


def test_blender_style_run_bakes_the_open_scene(scene, tmp_path, capsys):
    path, name, _ = scene
    out = tmp_path / "from_blender.blend"
    argv = ["blender", "-b", str(path), "--python", str(BATCH), "--", "--armature", name,
            "--out", str(out), "--policy", "none", "--in-place", "--seed", "3"]
    assert main(argv) == 0
    assert out.is_file()
    obj = bpy.data.objects[name]
    assert obj.physics_inbetween.source_action.name.endswith("_keys")  # in place
    assert "271 frames" in capsys.readouterr().out


@pytest.mark.parametrize("extra, needle", [
    (["--armature", "Nobody"], "no object 'Nobody' in the scene; armatures: "),
    (["--push", "1:Chest:1,0:200"], "3 components"),
    (["--push", "1:Tail:1,0,0:200"], "unknown body 'Tail'"),
    (["--policy", "missing.onnx"], "does not exist"),
    (["--random-pushes", "1:0"], "rate must be > 0"),
    (["--mapping", "missing.json"], "No such file"),
])
def test_bad_input_exits_2_with_one_line_and_saves_nothing(scene, tmp_path, capsys, extra,
                                                           needle):
    path, name, _ = scene
    out = tmp_path / "never.blend"
    args = ["--armature", name, "--out", str(out), "--policy", "none"]
    argv = ["batch.py", str(path), *args, *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err
    assert not out.exists()


def test_missing_scene_and_bad_options_exit_2(tmp_path, capsys):
    assert main(["batch.py", str(tmp_path / "none.blend"), "--armature", "A", "--out",
                 str(tmp_path / "o.blend")]) == 2
    assert "no such .blend file" in capsys.readouterr().err
    assert main(["batch.py", "s.blend", "--armature", "A"]) == 2  # argparse: --out missing
    assert main(["blender", "--", "--help"]) == 0


def test_same_seed_same_file_twice(scene, tmp_path):
    path, name, _ = scene
    results = []
    for i in range(2):
        out = tmp_path / f"run{i}.blend"
        assert main(["batch.py", str(path), "--armature", name, "--out", str(out),
                     "--policy", "none", "--random-pushes", "5", "--seed", "2"]) == 0
        obj = bpy.data.objects[name]
        results.append(action_state(obj))
    assert results[0] == results[1]
