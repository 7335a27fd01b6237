#!/usr/bin/env bash
# Reproduce the bundled default model: synthetic approaches, pre-cropping, training.
#   scripts/train_default.sh            # everything (resumes a stopped run)
#   SKIP_DATA=1 scripts/train_default.sh  # data already in runs/default_data
# Reads ../shared/datasets/{train,train_extra,train_images}; never datasets/val.
set -euo pipefail
cd "$(dirname "$0")/.."
SIAMSA=${SIAMSA:-.venv/bin/siamsa}
DATA=runs/default_data
SHARED=${SHARED:-../shared/datasets}
if [ -z "${SKIP_DATA:-}" ]; then
  mkdir -p "$DATA"
  # 16 synthetic approaches (seeds 1000-1015; the demo clip is seed 2022), three profiles.
  profiles=(default stress calm)
  for i in $(seq 0 15); do
    seed=$((1000 + i))
    [ -f "$DATA/sim_train/anno/approach_$seed.txt" ] && continue
    "$SIAMSA" sim approach --out "$DATA/sim_train" --seed "$seed" --frames 80 \
      --profile "${profiles[$((i % 3))]}" --size 640x480 --camera-info 496,496,319.5,239.5
  done
  for name in train train_extra; do
    [ -f "$DATA/c511/$name/train.json" ] || \
      "$SIAMSA" prepare --kind uamt --root "$SHARED/$name" --out "$DATA/c511/$name"
  done
  [ -f "$DATA/c511/train_images/train.json" ] || \
    "$SIAMSA" prepare --kind images --root "$SHARED/train_images" --out "$DATA/c511/train_images"
  [ -f "$DATA/c511/sim/train.json" ] || \
    "$SIAMSA" prepare --kind uamt --root "$DATA/sim_train" --out "$DATA/c511/sim"
fi
resume=()
[ -f runs/default/train_state.pt ] && resume=(--resume)
exec "$SIAMSA" train --config configs/train_default.json "${resume[@]}"
