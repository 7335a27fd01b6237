#!/usr/bin/env bash
# Render COUNT simulated approaches (seeds FIRST..FIRST+COUNT-1, profiles default / stress / calm
# in turn, 80 frames of 640x480) into OUT in the UAMT layout; clips already there are skipped.
#   scripts/render_approaches.sh OUT FIRST COUNT [photo|procedural]
set -euo pipefail
cd "$(dirname "$0")/.."
SIAMSA=${SIAMSA:-.venv/bin/siamsa}
out=$1 first=$2 count=$3 textures=${4:-photo}
profiles=(default stress calm)
for i in $(seq 0 $((count - 1))); do
  seed=$((first + i))
  [ -f "$out/anno/approach_$seed.txt" ] && continue
  "$SIAMSA" sim approach --out "$out" --seed "$seed" --frames 80 --profile "${profiles[$((i % 3))]}" \
    --size 640x480 --camera-info 496,496,319.5,239.5 --textures "$textures"
done
