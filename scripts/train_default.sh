#!/usr/bin/env bash
# Reproduce the bundled default model (iros22 width 0.125, AlexNet-BN from scratch; val AUC
# 0.319): synthetic approaches, pre-cropping, training in stages.
#   scripts/train_default.sh            # everything (resumes a stopped stage)
#   SKIP_DATA=1 scripts/train_default.sh  # data already in runs/default_data
#   STAGES=1 scripts/train_default.sh     # stage 1 only (configs/train_default.json)
# Stage 1 trains from scratch (runs/default); stages 3, 3b and 4 each continue from its last
# epoch with photo-textured approaches (configs/train_default_stage*.json: 3 restarts the
# learning rate, 3b keeps it low, 4 adds mirrored, grey and more negative pairs). Stage 2 was
# abandoned (see the model card). Which epoch is shipped: the model card's selection rule.
# Reads ../shared/datasets/{train,train_extra,train_images}; never datasets/val.
set -euo pipefail
cd "$(dirname "$0")/.."
SIAMSA=${SIAMSA:-.venv/bin/siamsa}
DATA=runs/default_data
SHARED=${SHARED:-../shared/datasets}
if [ -z "${SKIP_DATA:-}" ]; then
  mkdir -p "$DATA"
  # 16 simulated approaches per set, three motion profiles; the demo clip is seed 2022.
  render_approaches() { scripts/render_approaches.sh "$1" "$2" 16 "$3"; }  # folder, seed, textures
  # Stage 1: seeds 1000-1015, procedural textures (the renderer has been refined since).
  render_approaches "$DATA/sim_train" 1000 procedural
  # Stages 2-4: seeds 1100-1115, photo textures.
  render_approaches "$DATA/sim_photo" 1100 photo
  for name in train train_extra; do
    [ -f "$DATA/c511/$name/train.json" ] || \
      "$SIAMSA" prepare --kind uamt --root "$SHARED/$name" --out "$DATA/c511/$name"
  done
  [ -f "$DATA/c511/train_images/train.json" ] || \
    "$SIAMSA" prepare --kind images --root "$SHARED/train_images" --out "$DATA/c511/train_images"
  [ -f "$DATA/c511/sim/train.json" ] || \
    "$SIAMSA" prepare --kind uamt --root "$DATA/sim_train" --out "$DATA/c511/sim"
  [ -f "$DATA/c511/sim_photo/train.json" ] || \
    "$SIAMSA" prepare --kind uamt --root "$DATA/sim_photo" --out "$DATA/c511/sim_photo"
fi
train_stage() {  # config, output folder, extra train options
  local resume=()
  [ -f "$2/train_state.pt" ] && resume=(--resume)
  "$SIAMSA" train --config "$1" "${resume[@]}" "${@:3}"
}
train_stage configs/train_default.json runs/default
[ "${STAGES:-all}" = 1 ] && exit 0
# Stage 3 was stopped after 3 of its 6 epochs (its held-back AUC stayed low).
train_stage configs/train_default_stage3.json runs/default_stage3 --stop-after-epoch 3
train_stage configs/train_default_stage3b.json runs/default_stage3b
train_stage configs/train_default_stage4.json runs/default_stage4
