"""Every core module imports with bpy and torch blocked (the core must never need them)."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from pathlib import Path

import blender_addon.core as core

ROOT = Path(__file__).resolve().parents[1]
MODULES = sorted(m.name for m in pkgutil.iter_modules(core.__path__))


def test_every_core_module_imports_with_bpy_and_torch_blocked():
    assert len(MODULES) >= 15
    code = ("import sys, importlib\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('bpy', 'torch', 'bpy_extras', 'mathutils'):\n"
            "            raise ImportError('blocked ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            f"for m in {MODULES!r}:\n"
            "    importlib.import_module('blender_addon.core.' + m)\n"
            "assert 'torch' not in sys.modules and 'bpy' not in sys.modules\n"
            "print('ok', len(sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr


def test_the_bpy_free_blender_modules_import_with_bpy_blocked():
    names = sorted(m.name for m in pkgutil.iter_modules([str(ROOT / "blender_addon" / "blender")])
                   if m.name.endswith("_logic") or m.name in ("rotation_modes", "bake_options",
                                                             "report_text"))
    assert len(names) >= 6
    code = ("import sys, importlib\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('bpy', 'bpy_extras', 'mathutils', 'mujoco',\n"
            "                                  'onnxruntime'):\n"
            "            raise ImportError('blocked ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            f"for m in {names!r}:\n"
            "    importlib.import_module('blender_addon.blender.' + m)\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr


def test_a_real_planner_inbetween_runs_with_bpy_and_torch_blocked(tmp_path):
    """Not only imports: a whole CLI run (the planner, the learned reference, a BVH written)
    with bpy and torch unimportable."""
    from fixture_paths import BANDAI_10S

    from blender_addon.core.bvh import read_bvh, write_bvh

    motion = read_bvh(BANDAI_10S)
    clip = tmp_path / "walk_2s.bvh"
    write_bvh(motion.__class__(motion.joints, motion.frame_time_s, motion.channel_values[:61]),
              clip)
    out = tmp_path / "o.bvh"
    code = ("import sys\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('bpy', 'torch', 'bpy_extras', 'mathutils'):\n"
            "            raise ImportError('blocked ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            "from blender_addon.cli import main\n"
            f"code = main(['inbetween', {str(clip)!r}, '--out', {str(out)!r}, '--budget', '20'])\n"
            "assert 'torch' not in sys.modules and 'bpy' not in sys.modules\n"
            "sys.exit(code)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    assert read_bvh(out).num_frames == 61


def test_no_function_in_the_add_on_is_longer_than_60_lines():
    import ast

    long = []
    for path in sorted((ROOT / "blender_addon").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > 60:
                    long.append(f"{path.relative_to(ROOT)}:{node.name} ({lines})")
    assert not long
