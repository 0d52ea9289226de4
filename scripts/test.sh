#!/usr/bin/env bash
# The whole test suite: lint, then pytest with the real bpy wheel, MuJoCo and ONNX Runtime
# (core, CLI, Blender add-on on bpy 5.0.1), then the Blender tests on bpy 4.2, 4.5 and 5.3, then
# the trainer's tests in a venv with torch and rsl_rl.
# Extra arguments go to every pytest run. PIB_DROP_VENVS=1 (set by .ci/run) deletes each venv
# once its tests ran, the trainer's too, so the disk holds one at a time (~1.5 GB each, ~6.5 GB
# with torch) and a CI clone leaves none behind.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/_venv.sh .venv-test -e ".[test,blender]"
.venv-test/bin/ruff check blender_addon trainer tests scripts
.venv-test/bin/python -m pytest -q --ignore=tests/trainer "$@"
if [ "${PIB_DROP_VENVS:-0}" = 1 ]; then rm -rf .venv-test; fi
bash scripts/test_blender_versions.sh "$@"
source scripts/_venv.sh .venv-train -e ".[test,trainer]"
status=0
.venv-train/bin/python -m pytest -q tests/trainer "$@" || status=$?
if [ "${PIB_DROP_VENVS:-0}" = 1 ]; then rm -rf .venv-train; fi
exit "$status"
