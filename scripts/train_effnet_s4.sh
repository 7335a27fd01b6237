#!/usr/bin/env bash
# Train SiamSA iros22 heads on a frozen ImageNet EfficientNet-Lite0 cut after stage 4 (stages 3-4
# dilated to stride 8): the pretrained-backbone recipe, round 2 (configs/train_effnet_s4.json).
#   scripts/train_effnet_s4.sh            # render the simulated approaches, train (a stopped run
#                                         # resumes), then score every epoch on held-back data
# The steps are scripts/train_recipe.sh's (model selection: scripts/select_epoch.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
exec scripts/train_recipe.sh configs/train_effnet_s4.json
