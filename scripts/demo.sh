#!/usr/bin/env bash
# The demo, in out/: in-between a bundled real clip (keys every 1 s; an elderly walk, a style the
# style split holds out) fully physically with the sampling planner, the default, from the
# command line (BVH in, BVH + report out), then the same in Blender (the bpy module): import the
# clip, keep keys every 1 s, bake headless with the add-on, save the .blend and render a contact
# sheet of the whole clip (Cycles on the CPU: the mocap above the bake). Takes a few minutes on
# 2 cores. CONTROLLER=policy or tracker for the other controllers (ASSIST=1 helps those).
# Extra arguments go to the contact sheet.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/_venv.sh .venv -e ".[blender]"
mkdir -p out
clip=blender_addon/assets/clips/dataset-2_walk_elderly_004.bvh
controller="${CONTROLLER:-planner}"
assist="${ASSIST:-0}"
.venv/bin/python -m blender_addon inbetween "$clip" --interval 1.0 --controller "$controller" \
  --assist "$assist" --progress --out out/demo_inbetween.bvh --report out/demo_report.json
.venv/bin/python scripts/contact_sheet.py "$clip" --interval 1.0 --controller "$controller" \
  --assist "$assist" --every 0.5 --samples 8 --size 240x320 --out out/demo_contact_sheet.png \
  --save-blend out/demo.blend "$@"
echo "wrote out/demo_inbetween.bvh, out/demo_report.json, out/demo.blend, out/demo_contact_sheet.png"
