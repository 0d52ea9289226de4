#!/usr/bin/env bash
# Regenerate the physics half of docs/results.md's figures from two training runs: export their
# checkpoints, evaluate on the validation clips (>= 3 s, keys every 1 s, assist 0) without and
# with random pushes (policy vs the paper's baseline), the baseline fed the learned kinematic
# reference, the key tracker at assist 1, the gates table and the training curves.
#
#   bash scripts/physics_results.sh [KEYS_CKPT] [TRACKING_CKPT] [-- EVALUATE_ARGS...]
#
# Needs the trainer's venv (.venv-train, or PY=...) and the cache (python -m trainer prepare).
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PY:-.venv-train/bin/python}"
KEYS="${1:-runs/keys_sum/last.pt}"; TRACK="${2:-runs/tracking_sum/last.pt}"
shift $(( $# < 2 ? $# : 2 )); [ "${1:-}" = "--" ] && shift
OUT="${OUT:-docs/results}"; mkdir -p "$OUT" build
"$PY" -m trainer export "$KEYS" --out build/keys_policy.onnx
"$PY" -m trainer export "$TRACK" --out build/tracking_policy.onnx
common=(--data cache/bandai.npz --split trainer/splits/bandai_split.json "$@")
# two at a time: one per core
"$PY" -m trainer evaluate --policy build/keys_policy.onnx --baseline build/tracking_policy.onnx \
    "${common[@]}" --out "$OUT/no_pushes" > "$OUT/no_pushes.log" 2>&1 &
"$PY" -m trainer evaluate --policy build/keys_policy.onnx --baseline build/tracking_policy.onnx \
    --pushes random:0 "${common[@]}" --out "$OUT/pushes" > "$OUT/pushes.log" 2>&1
wait
"$PY" -m trainer evaluate --policy build/tracking_policy.onnx --baseline tracker \
    --reference kinematic "${common[@]}" --out "$OUT/learned_reference" \
    > "$OUT/learned_reference.log" 2>&1 &
"$PY" -m trainer evaluate --policy baseline --baseline none --assist 1 "${common[@]}" \
    --out "$OUT/key_tracker_assist1" > "$OUT/key_tracker_assist1.log" 2>&1
wait
"$PY" -m trainer gates "$OUT/no_pushes" "$OUT/pushes" > "$OUT/gates.md"
"$PY" -m trainer curves keys_sum=runs/keys_sum tracking_sum=runs/tracking_sum \
    keys_product=runs/keys_product tracking_product=runs/tracking_product \
    keys_product_lowterm=runs/keys_product_lowterm --out "$OUT/curves.png"
cat "$OUT"/*.log | tr '\r' '\n' | grep -E '^ *(policy|baseline) \('  # past tqdm's bars
cat "$OUT/gates.md"
