#!/usr/bin/env bash
# The whole test suite: lint, then pytest with the real bpy wheel, MuJoCo and ONNX Runtime.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/_venv.sh .venv-test -e ".[test,blender]"
.venv-test/bin/ruff check blender_addon trainer tests
.venv-test/bin/python -m pytest -q "$@"
