"""The extension as users get it: ``scripts/build_extension.py`` builds and validates the zips
(wheels fetched with ``pip download`` once, cached under ``build/extension/wheels``): every
platform's and Python's, and one for this platform and Python that a separate venv, with this
bpy but neither mujoco nor onnxruntime (nor this repository), installs with
``bpy.ops.extensions.package_install_files``, enables and bakes a real rig with, in a
subprocess. That venv links this bpy and its requirements from the test environment (no
second ~1 GB install per bpy version).

Part of the normal suite on purpose (CI runs it); ``-m "not extension_build"`` leaves it out.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from rigs import BANDAI_WALK, TINY_KINEMATIC

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
PY = f"{sys.version_info.major}.{sys.version_info.minor}"
TAG = f"cp{sys.version_info.major}{sys.version_info.minor}"

pytestmark = pytest.mark.extension_build


def _closure(name: str) -> list[importlib.metadata.Distribution]:
    """``name``'s distribution and everything it requires (installed here), once each."""
    seen: dict[str, importlib.metadata.Distribution] = {}
    todo = [name]
    while todo:
        key = todo.pop().lower().replace("_", "-")
        if key in seen:
            continue
        try:
            dist = importlib.metadata.distribution(key)
        except importlib.metadata.PackageNotFoundError:
            continue  # an optional or other-platform requirement
        seen[key] = dist
        for req in dist.requires or []:
            if "extra ==" not in req:
                todo.append(re.split(r"[\s;<>=!~\[(]", req, maxsplit=1)[0])
    return list(seen.values())


def bare_venv(tmp: Path) -> Path:
    """A venv under ``tmp`` whose site-packages holds only this bpy and what it requires
    (numpy among them), linked from this environment: no mujoco, no onnxruntime, no editable
    install of this repository. Links, not a second install: each bpy is ~1 GB on disk."""
    venv = tmp / "bare"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = venv / "lib" / f"python{PY}" / "site-packages"
    for dist in _closure("bpy"):
        top = {Path(str(f)).parts[0] for f in dist.files or [] if not str(f).startswith("..")}
        for name in top:
            src = Path(dist.locate_file(name))
            if src.exists() and not (site / name).exists():
                (site / name).symlink_to(src)
    return venv / "bin" / "python"


def build(out: Path, *args: str) -> list[Path]:
    """Run the build script; the zips it printed as validated."""
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "build_extension.py"),
                           "--out", str(out), *args], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    printed = [Path(line.split(" (")[0]) for line in done.stdout.splitlines()
               if line.endswith("MB, validated)")]
    assert printed and all(z.is_file() for z in printed)
    assert sorted(printed) == sorted(out.glob("*.zip"))
    return printed


def manifest_of(zip_path: Path) -> tuple[dict, set[str]]:
    with zipfile.ZipFile(zip_path) as z:
        return tomllib.loads(z.read("blender_manifest.toml").decode()), set(z.namelist())


@pytest.fixture(scope="module")
def built_zip(tmp_path_factory) -> Path:
    zips = build(tmp_path_factory.mktemp("dist"), "--platforms", "linux-x64", "--pythons", PY,
                 "--no-split")
    assert len(zips) == 1
    return zips[0]


def test_the_full_build_makes_a_validated_zip_per_platform_with_cp311_and_cp313_wheels(
        tmp_path):
    zips = {z.name: z for z in build(tmp_path)}
    assert sorted(zips) == sorted(["physics_inbetween-0.1.0.zip"] + [
        f"physics_inbetween-0.1.0-{p}.zip" for p in ("linux_x64", "windows_x64", "macos_arm64")])
    manifest, names = manifest_of(zips["physics_inbetween-0.1.0.zip"])
    assert len([n for n in names if n.startswith("wheels/")]) == 12  # 2 packages, 2 Pythons, 3 OS
    for plat, tag in (("linux-x64", "x86_64"), ("windows-x64", "win_amd64"),
                      ("macos-arm64", "arm64")):
        manifest, names = manifest_of(zips[f"physics_inbetween-0.1.0-{plat.replace('-', '_')}.zip"])
        generated = manifest["build"]["generated"]  # what Blender's split wrote for the platform
        assert generated["platforms"] == [plat]
        wheels = sorted(n for n in names if n.startswith("wheels/"))
        assert sorted(w.removeprefix("./") for w in generated["wheels"]) == wheels
        assert sorted((w.split("-")[0], w.split("-")[2]) for w in wheels) == sorted(
            (f"wheels/{pkg}", py) for pkg in ("mujoco_core", "onnxruntime")
            for py in ("cp311", "cp313"))
        assert all(tag in w for w in wheels)


def test_the_built_zip_holds_the_add_on_its_manifest_and_this_platforms_wheels(built_zip):
    manifest, names = manifest_of(built_zip)
    assert manifest["id"] == "physics_inbetween" and manifest["platforms"] == ["linux-x64"]
    wheels = sorted(w.removeprefix("./") for w in manifest["wheels"])
    assert wheels == sorted(n for n in names if n.startswith("wheels/"))
    assert [w.split("/")[1].split("-")[0] for w in wheels] == ["mujoco_core", "onnxruntime"]
    assert all(f"-{TAG}-{TAG}-" in w and "x86_64" in w for w in wheels)
    for need in ("__init__.py", "batch.py", "blender/panel.py", "blender/bake.py",
                 "blender/report_text.py", "core/engine.py", "core/kinematic_model.py",
                 "assets/default_skeleton.json", "assets/policy.onnx",
                 "assets/policy.LICENSE.md"):
        assert need in names
    assert not [n for n in names if "numpy" in n or "__pycache__" in n or "/clips/" in n]


def test_the_zip_installs_enables_and_bakes_in_a_bpy_without_mujoco_or_onnxruntime(
        built_zip, tmp_path):
    python = bare_venv(tmp_path)
    user = tmp_path / "user"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    done = subprocess.run([str(python), str(HERE / "extension_smoke.py"), str(built_zip),
                           str(user), str(BANDAI_WALK), str(TINY_KINEMATIC)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    found = json.loads(next(line for line in done.stdout.splitlines()
                            if line.startswith("{")))
    assert found["missing_before"] == {"mujoco": True, "onnxruntime": True,
                                       "blender_addon": True}
    assert found["install"] == ["FINISHED"] and found["enabled"]
    user_dir = found["user"]
    for key in ("addon_file", "mujoco_file", "onnxruntime_file"):  # all from the install
        assert found[key].startswith(user_dir), (key, found[key])
    for mode, suffix in (("PHYSICS", "_physics"), ("KINEMATIC", "_kinematic")):
        baked = found["baked"][mode]
        assert baked["result"] == ["FINISHED"] and baked["mode"] == mode.lower()
        assert baked["action"] == found["original"] + suffix
        assert baked["frames"] == 271  # one key per frame, frames 1-271
    assert found["baked"]["PHYSICS"]["policy"].startswith("tracking policy v1")  # the bundled one
