"""Blender tests run in the bpy module: a private user folder, the add-on registered once, and
a factory-fresh empty scene around each test. Without bpy these tests error (never skip)."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="pib-blender-user-")

import bpy  # noqa: E402  (an ImportError here is an error on purpose: CI installs bpy)
import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
for p in (ROOT, ROOT / "tests"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))


_exit_status = [0]


def pytest_sessionfinish(session, exitstatus):
    _exit_status[0] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Leave without bpy's interpreter-exit teardown: once Rigify has generated a rig it hangs
    on bpy 4.5 and segfaults on 4.2, after every test has passed and been reported."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_exit_status[0])


def pytest_configure(config):
    config.addinivalue_line("markers", "extension_build: builds the extension zip and installs "
                            "it in a bare bpy venv (in the normal suite; ~10-20 s once cached)")


@pytest.fixture(scope="session", autouse=True)
def registered_addon():
    import blender_addon

    blender_addon.register()
    yield
    blender_addon.unregister()


@pytest.fixture(autouse=True)
def empty_scene():
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    yield


@pytest.fixture
def scene(tmp_path):
    """The Bandai walk (keys every 30 frames) saved as a .blend: (path, armature, its keys)."""
    from rigs import action_state, bandai_rig

    obj = bandai_rig(30)
    path = tmp_path / "walk.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    return path, obj.name, action_state(obj)
