#!/usr/bin/env bash
# Accuracy of each inference path on datasets/val (issue: reduced precision only as a default
# when its AUC is within 0.01 of fp32). Uses the bundled model unless CHECKPOINT is set.
#   scripts/precision_accuracy.sh [OUT]     # default OUT=results/precision
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-results/precision}
SIAMSA=${SIAMSA:-.venv/bin/siamsa}
VAL=${VAL:-../shared/datasets/val}
CALIB=${CALIB:-../shared/datasets/train}
THREADS=${THREADS:-2}
model=()
[ -n "${CHECKPOINT:-}" ] && model=(--checkpoint "$CHECKPOINT")
mkdir -p "$OUT"
"$SIAMSA" export "${model[@]}" --out "$OUT/onnx" --int8 --calibration-dataset "$CALIB" \
  --calibration-videos UAV123_10fps_bike1 UAVDT_S1606 other_Biker OTB_MotorRolling \
  --calibration-pairs 4 > "$OUT/export.log" 2>&1
ope() { local name=$1; shift; "$SIAMSA" run-ope --dataset "$VAL" --out "$OUT/$name" --threads "$THREADS" --no-progress "${model[@]}" "$@" 2>/dev/null; }
ope torch-fp32
ope torch-bf16 --precision bf16
ope onnx-fp32 --backend onnx --onnx-dir "$OUT/onnx"
ope onnx-int8 --backend onnx --precision int8 --onnx-dir "$OUT/onnx"
ope openvino-fp32 --backend openvino --onnx-dir "$OUT/onnx"
ope openvino-bf16 --backend openvino --precision bf16 --onnx-dir "$OUT/onnx"
ope openvino-int8 --backend openvino --precision int8 --onnx-dir "$OUT/onnx"
for name in torch-fp32 torch-bf16 onnx-fp32 onnx-int8 openvino-fp32 openvino-bf16 openvino-int8; do
  "$SIAMSA" eval --dataset "$VAL" --results "$OUT/$name" --json "$OUT/$name.json" | tail -n 1
done
