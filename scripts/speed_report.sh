#!/usr/bin/env bash
# Every speed figure of the README in one run (run it on an otherwise idle machine).
#   scripts/speed_report.sh [OUT]          # default OUT=results/speed
# Full-size iros22 (random weights: speed does not depend on their values) and the bundled
# default model; torch fp32 (with the release-style baseline in the same run), torch bf16,
# ONNX Runtime fp32 and int8 (calibrated on ../shared/datasets/train crops), OpenVINO fp32,
# bf16 and int8 (the same calibrated graph).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-results/speed}
SIAMSA=${SIAMSA:-.venv/bin/siamsa}
CALIB=${CALIB:-../shared/datasets/train}
STEPS=${STEPS:-100}
THREADS=${THREADS:-2}
# Real frames: a 640x360 UAV123@10fps sequence (speed only; any sequence works).
FRAMES=(--dataset "${FRAMES_DATASET:-../shared/datasets/val}" --video "${FRAMES_VIDEO:-UAV123_10fps_building4}")
mkdir -p "$OUT"
videos=(UAV123_10fps_bike1 UAVDT_S1606 other_Biker OTB_MotorRolling)
run() { local name=$1; shift; echo "== $name"; "$SIAMSA" bench --steps "$STEPS" --threads "$THREADS" --json "$OUT/$name.json" "${FRAMES[@]}" "$@" 2>/dev/null | sed 's/^/   /'; }

# Full-size iros22.
full=(--random-weights --width 1.0)
"$SIAMSA" export "${full[@]}" --out "$OUT/onnx_full" --int8 --calibration-dataset "$CALIB" \
  --calibration-videos "${videos[@]}" --calibration-pairs 4 > "$OUT/export_full.log" 2>&1
run full_torch_fp32 "${full[@]}"
run full_torch_bf16 "${full[@]}" --precision bf16 --no-baseline
run full_onnx_fp32 "${full[@]}" --backend onnx --onnx-dir "$OUT/onnx_full" --no-baseline
run full_onnx_int8 "${full[@]}" --backend onnx --precision int8 --onnx-dir "$OUT/onnx_full" --no-baseline
run full_openvino_fp32 "${full[@]}" --backend openvino --onnx-dir "$OUT/onnx_full" --no-baseline
run full_openvino_bf16 "${full[@]}" --backend openvino --precision bf16 --onnx-dir "$OUT/onnx_full" --no-baseline
run full_openvino_int8 "${full[@]}" --backend openvino --precision int8 --onnx-dir "$OUT/onnx_full" --no-baseline

# The bundled default model.
"$SIAMSA" export --out "$OUT/onnx_default" --int8 --calibration-dataset "$CALIB" \
  --calibration-videos "${videos[@]}" --calibration-pairs 4 > "$OUT/export_default.log" 2>&1
run default_torch_fp32
run default_torch_bf16 --precision bf16 --no-baseline
run default_onnx_fp32 --backend onnx --onnx-dir "$OUT/onnx_default" --no-baseline
run default_onnx_int8 --backend onnx --precision int8 --onnx-dir "$OUT/onnx_default" --no-baseline
run default_openvino_fp32 --backend openvino --onnx-dir "$OUT/onnx_default" --no-baseline
run default_openvino_bf16 --backend openvino --precision bf16 --onnx-dir "$OUT/onnx_default" --no-baseline
run default_openvino_int8 --backend openvino --precision int8 --onnx-dir "$OUT/onnx_default" --no-baseline
echo "JSON in $OUT"
