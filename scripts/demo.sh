#!/usr/bin/env bash
# The demo, in out/: in-between a bundled real clip (keys every 1 s) from the command line
# (BVH in, BVH + report out), then the same in Blender (the bpy module): import the clip, keep
# keys every 1 s, bake headless with the add-on, save the .blend and render a contact sheet
# (Cycles on the CPU: the mocap above the bake). Extra arguments go to the contact sheet.
# ASSIST (default 1): the assist dial for both; the default policy still falls within ~2 s on
# its own (ASSIST=0, fully physical), at 1 it finishes the clip (docs/results.md, Session 4).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/_venv.sh .venv -e ".[blender]"
mkdir -p out
clip=blender_addon/assets/clips/dataset-2_walk_elderly_004.bvh
assist="${ASSIST:-1}"
.venv/bin/python -m blender_addon inbetween "$clip" --interval 1.0 --assist "$assist" \
  --out out/demo_inbetween.bvh --report out/demo_report.json
.venv/bin/python scripts/contact_sheet.py "$clip" --interval 1.0 --assist "$assist" --every 0.5 --seconds 6 \
  --samples 8 --size 240x320 --out out/demo_contact_sheet.png --save-blend out/demo.blend "$@"
echo "wrote out/demo_inbetween.bvh, out/demo_report.json, out/demo.blend, out/demo_contact_sheet.png"
