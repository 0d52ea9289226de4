"""Build the Blender extension zips: stage ``blender_addon/`` with ``blender_manifest.toml`` and
the ``mujoco-core`` and ``onnxruntime`` wheels, build with Blender's own extension tool (from
the bpy wheel, no Blender binary needed) and validate every zip with Blender's validator.

    python scripts/build_extension.py [--out dist] [--platforms linux-x64,windows-x64,macos-arm64]
        [--pythons 3.11,3.13] [--wheels-dir DIR] [--no-split]

Run it with a Python that has bpy installed (any of 4.2-5.x): the tool ships inside the wheel.
Wheels are fetched with ``pip download --only-binary=:all: --platform ... --python-version ...
--no-deps`` into ``build/extension/wheels`` (kept between runs), or taken from ``--wheels-dir``.
numpy is not bundled: Blender ships it. Writes ``physics_inbetween-<version>.zip`` (every
platform) and, unless ``--no-split``, one zip per platform; prints their paths.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mujoco-core==4.0.1", "onnxruntime==1.32.0")
# pip platform tags per Blender platform (no macOS x86_64 wheels exist for these versions)
PIP_PLATFORMS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64",
                  "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": [f"macosx_{v}_0_arm64" for v in (14, 13, 12, 11)],
}
EXCLUDE = shutil.ignore_patterns("__pycache__", "*.pyc", "clips")


def blender_ext_tool() -> Path:
    """Blender's ``blender_ext.py`` (``blender --command extension ...``) inside the bpy wheel."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("error: run this with a Python that has the bpy wheel installed")
    base = Path(next(iter(spec.submodule_search_locations)))
    found = sorted(base.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise SystemExit(f"error: no blender_ext.py under {base}")
    return found[-1]


def download_wheels(platforms: list[str], pythons: list[str], cache: Path) -> list[Path]:
    cache.mkdir(parents=True, exist_ok=True)
    wheels = []
    for plat in platforms:
        for py in pythons:
            tag = "cp" + py.replace(".", "")
            for req in PACKAGES:
                name, version = req.split("==")
                pattern = f"{name.replace('-', '_')}-{version}-{tag}-{tag}-*.whl"
                have = [w for w in cache.glob(pattern) if _wheel_platform_ok(w, plat)]
                if not have:
                    cmd = [sys.executable, "-m", "pip", "download", "-q", "--only-binary=:all:",
                           "--no-deps", "-d", str(cache), "--python-version", py]
                    for p in PIP_PLATFORMS[plat]:
                        cmd += ["--platform", p]
                    subprocess.run(cmd + [req], check=True)
                    have = [w for w in cache.glob(pattern) if _wheel_platform_ok(w, plat)]
                if len(have) != 1:
                    raise SystemExit(f"error: expected one {req} wheel for {tag} {plat}, "
                                     f"found {[w.name for w in have]}")
                wheels.append(have[0])
    return wheels


def _wheel_platform_ok(wheel: Path, plat: str) -> bool:
    tags = wheel.stem.split("-")[-1].split(".")
    return any(t in PIP_PLATFORMS[plat] or (plat == "linux-x64" and t.startswith("manylinux")
                                              and t.endswith("x86_64")) for t in tags)


def stage(out_dir: Path, wheels: list[Path], platforms: list[str]) -> Path:
    """Copy the add-on, its manifest (with the wheels and platforms filled in) and the wheels."""
    stage_dir = out_dir / "stage"
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    shutil.copytree(ROOT / "blender_addon", stage_dir, ignore=EXCLUDE)
    (stage_dir / "wheels").mkdir()
    for w in wheels:
        shutil.copy2(w, stage_dir / "wheels" / w.name)
    text = (ROOT / "blender_manifest.toml").read_text()
    listed = ",\n".join(f'  "./wheels/{w.name}"' for w in wheels)
    plats = ", ".join(f'"{p}"' for p in platforms)
    text = re.sub(r"^platforms = .*$", f"platforms = [{plats}]", text, flags=re.M)
    text = text.replace("\n[permissions]", f"\nwheels = [\n{listed},\n]\n\n[permissions]", 1)
    (stage_dir / "blender_manifest.toml").write_text(text)
    return stage_dir


def run_tool(tool: Path, *args: str) -> str:
    done = subprocess.run([sys.executable, str(tool), *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"error: blender_ext {args[0]} failed:\n{done.stdout}{done.stderr}")
    return done.stdout


def build(out: Path, platforms: list[str], pythons: list[str], wheels_dir: Path | None,
          split: bool = True) -> list[Path]:
    tool = blender_ext_tool()
    cache = wheels_dir or ROOT / "build" / "extension" / "wheels"
    wheels = download_wheels(platforms, pythons, cache)
    out.mkdir(parents=True, exist_ok=True)
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    stage_dir = stage(ROOT / "build" / "extension", wheels, platforms)
    zips = [out / f"{manifest['id']}-{manifest['version']}.zip"]
    run_tool(tool, "build", "--source-dir", str(stage_dir), "--output-filepath", str(zips[0]))
    if split and len(platforms) > 1:
        run_tool(tool, "build", "--source-dir", str(stage_dir), "--output-dir", str(out),
                 "--split-platforms")
        zips += [out / f"{manifest['id']}-{manifest['version']}-{p.replace('-', '_')}.zip"
                 for p in platforms]
    for z in zips:
        if not z.is_file():
            raise SystemExit(f"error: Blender's tool did not write {z}")
        run_tool(tool, "validate", str(z))
    return zips


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=ROOT / "dist")
    p.add_argument("--platforms", default=",".join(PIP_PLATFORMS))
    p.add_argument("--pythons", default="3.11,3.13")
    p.add_argument("--wheels-dir", type=Path, default=None)
    p.add_argument("--no-split", action="store_true", help="only the all-platform zip")
    args = p.parse_args(argv)
    platforms = [x for x in args.platforms.split(",") if x]
    unknown = sorted(set(platforms) - set(PIP_PLATFORMS))
    if unknown:
        p.error(f"unknown platforms {unknown}; known: {', '.join(PIP_PLATFORMS)}")
    for z in build(args.out, platforms, [x for x in args.pythons.split(",") if x],
                   args.wheels_dir, split=not args.no_split):
        print(f"{z} ({z.stat().st_size / 1e6:.1f} MB, validated)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
