#!/usr/bin/env bash
# The README's main job: one-pass evaluation of the bundled demo approach sequence.
# Uses the bundled default weights when the package has them; until then an untrained
# (random, seeded) model, which checks the pipeline but tracks nothing.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-results/demo}
MODEL_ARGS=()
if [ ! -f siamsa_core/weights/default.pt ]; then
  echo "[demo] no bundled default weights yet: running an UNTRAINED model (pipeline check)"
  MODEL_ARGS=(--random-weights --width 0.25)
fi
.venv/bin/siamsa run-ope --dataset bags/demo_sequence --out "$OUT" "${MODEL_ARGS[@]}"
echo "[demo] result files: $(ls "$OUT"/*.txt | tr '\n' ' ')"
