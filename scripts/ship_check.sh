#!/usr/bin/env bash
# The figures behind shipping (or not) a default policy, session 4's results in docs/results.md:
# export a tracking policy trained on the learned reference and the paper's keys-only policy,
# then evaluate on the validation clips (>= 3 s, keys every 1 s), two runs at a time:
#   tracking policy vs the key tracker, both on the learned reference: assist 0 without and with
#   random pushes, and assist 1; the key tracker on the keys' slerp at assist 1 (today's
#   default with the dial up); the keys-only policy vs the tracking policy (the gates' pair).
#
#   bash scripts/ship_check.sh TRACKING_CKPT KEYS_CKPT [OUT_DIR]
#
# Needs the trainer's venv (.venv-train, or PY=...) and the cache (python -m trainer prepare).
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PY:-.venv-train/bin/python}"
TRACK="$1"; KEYS="$2"; OUT="${3:-docs/results/s4}"
mkdir -p "$OUT" build
"$PY" -m trainer export "$TRACK" --out build/ship_tracking.onnx
"$PY" -m trainer export "$KEYS" --out build/ship_keys.onnx
common=(--data cache/bandai.npz --split trainer/splits/bandai_split.json --min-seconds 3)
ev() { name="$1"; shift; "$PY" -m trainer evaluate "$@" "${common[@]}" --out "$OUT/$name" \
    > "$OUT/$name.log" 2>&1; }
ev tracking_a0 --policy build/ship_tracking.onnx --baseline tracker --reference kinematic &
ev tracking_a1 --policy build/ship_tracking.onnx --baseline tracker --reference kinematic \
    --assist 1
wait
ev tracking_pushes --policy build/ship_tracking.onnx --baseline tracker --reference kinematic \
    --pushes random:0 &
ev tracker_slerp_a1 --policy baseline --baseline none --assist 1
wait
ev keys_a0 --policy build/ship_keys.onnx --baseline build/ship_tracking.onnx \
    --reference kinematic &
ev keys_pushes --policy build/ship_keys.onnx --baseline build/ship_tracking.onnx \
    --reference kinematic --pushes random:0
wait
"$PY" -m trainer gates "$OUT/keys_a0" "$OUT/keys_pushes" > "$OUT/keys_gates.md"
"$PY" -m trainer gates "$OUT/tracking_a0" "$OUT/tracking_pushes" > "$OUT/tracking_gates.md"
"$PY" scripts/results_table.py "assist 0=$OUT/tracking_a0" "pushes=$OUT/tracking_pushes" \
    "assist 1=$OUT/tracking_a1" "assist 1=$OUT/tracker_slerp_a1" "keys vs tracking=$OUT/keys_a0" \
    "keys vs tracking, pushes=$OUT/keys_pushes" | tee "$OUT/table.md"
cat "$OUT/keys_gates.md" "$OUT/tracking_gates.md"
