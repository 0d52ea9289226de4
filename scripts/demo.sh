#!/usr/bin/env bash
# The demo: in-between a bundled real clip (keys every 1 s) and write the result to out/.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/_venv.sh .venv -e .
mkdir -p out
.venv/bin/python -m blender_addon inbetween blender_addon/assets/clips/dataset-2_walk_elderly_004.bvh \
  --interval 1.0 --out out/demo_inbetween.bvh --report out/demo_report.json "$@"
echo "wrote out/demo_inbetween.bvh and out/demo_report.json"
