#!/usr/bin/env bash
# Speed or accuracy of every backend / precision, in one run (run it on an otherwise idle machine).
#   scripts/backend_report.sh speed [OUT]      # every speed figure of the README; OUT=results/speed
#   scripts/backend_report.sh accuracy [OUT]   # AUC of each inference path on datasets/val;
#                                              # OUT=results/precision
# speed: full-size iros22 (random weights: speed does not depend on their values) and the
# bundled default model; torch fp32 (with the release-style baseline in the same run), torch
# bf16, ONNX Runtime fp32 and int8 (calibrated on ../shared/datasets/train crops), OpenVINO
# fp32, bf16 and int8 (the same calibrated graph).
# accuracy: reduced precision is a default only when its AUC is within 0.01 of fp32; the
# bundled model unless CHECKPOINT is set.
set -euo pipefail
cd "$(dirname "$0")/.."
what=${1:?usage: scripts/backend_report.sh speed|accuracy [OUT]}
SIAMSA=${SIAMSA:-.venv/bin/siamsa}
CALIB=${CALIB:-../shared/datasets/train}
THREADS=${THREADS:-2}
videos=(UAV123_10fps_bike1 UAVDT_S1606 other_Biker OTB_MotorRolling)
export_int8() { "$SIAMSA" export "$@" --int8 --calibration-dataset "$CALIB" \
  --calibration-videos "${videos[@]}" --calibration-pairs 4; }

if [ "$what" = accuracy ]; then
OUT=${2:-results/precision}
VAL=${VAL:-../shared/datasets/val}
model=()
[ -n "${CHECKPOINT:-}" ] && model=(--checkpoint "$CHECKPOINT")
mkdir -p "$OUT"
export_int8 "${model[@]}" --out "$OUT/onnx" > "$OUT/export.log" 2>&1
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
exit 0
fi
[ "$what" = speed ] || { echo "usage: scripts/backend_report.sh speed|accuracy [OUT]" >&2; exit 2; }
OUT=${2:-results/speed}
STEPS=${STEPS:-100}
# Real frames: a 640x360 UAV123@10fps sequence (speed only; any sequence works).
FRAMES=(--dataset "${FRAMES_DATASET:-../shared/datasets/val}" --video "${FRAMES_VIDEO:-UAV123_10fps_building4}")
mkdir -p "$OUT"
run() { local name=$1; shift; echo "== $name"; "$SIAMSA" bench --steps "$STEPS" --threads "$THREADS" --json "$OUT/$name.json" "${FRAMES[@]}" "$@" 2>/dev/null | sed 's/^/   /'; }

# Full-size iros22.
full=(--random-weights --width 1.0)
export_int8 "${full[@]}" --out "$OUT/onnx_full" > "$OUT/export_full.log" 2>&1
run full_torch_fp32 "${full[@]}"
run full_torch_bf16 "${full[@]}" --precision bf16 --no-baseline
run full_onnx_fp32 "${full[@]}" --backend onnx --onnx-dir "$OUT/onnx_full" --no-baseline
run full_onnx_int8 "${full[@]}" --backend onnx --precision int8 --onnx-dir "$OUT/onnx_full" --no-baseline
run full_openvino_fp32 "${full[@]}" --backend openvino --onnx-dir "$OUT/onnx_full" --no-baseline
run full_openvino_bf16 "${full[@]}" --backend openvino --precision bf16 --onnx-dir "$OUT/onnx_full" --no-baseline
run full_openvino_int8 "${full[@]}" --backend openvino --precision int8 --onnx-dir "$OUT/onnx_full" --no-baseline

# The bundled default model.
export_int8 --out "$OUT/onnx_default" > "$OUT/export_default.log" 2>&1
run default_torch_fp32
run default_torch_bf16 --precision bf16 --no-baseline
run default_onnx_fp32 --backend onnx --onnx-dir "$OUT/onnx_default" --no-baseline
run default_onnx_int8 --backend onnx --precision int8 --onnx-dir "$OUT/onnx_default" --no-baseline
run default_openvino_fp32 --backend openvino --onnx-dir "$OUT/onnx_default" --no-baseline
run default_openvino_bf16 --backend openvino --precision bf16 --onnx-dir "$OUT/onnx_default" --no-baseline
run default_openvino_int8 --backend openvino --precision int8 --onnx-dir "$OUT/onnx_default" --no-baseline
echo "JSON in $OUT"
