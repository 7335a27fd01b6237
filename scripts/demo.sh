#!/usr/bin/env bash
# The README's main job: the simulated demo approach replayed through the live ROS 2 node.
# 1. the bundled bag bags/demo_approach (a simulated approach, 80 frames 800x600 at 10 Hz, with
#    CameraInfo and the exact 3-D truth; scripts/make_demo_bag.sh re-makes it);
# 2. `siamsa node` runs as its own process (DDS on localhost, a private domain);
# 3. the bag is replayed in lockstep, the node's outputs recorded;
# 4. tracking metrics and X / Y / Z / scale errors against truth are printed, and a plot of
#    estimated versus true X, Y, Z and scale is written.
# Uses the bundled default model (siamsa_core/weights/default.pt and its graphs default_onnx/,
# or $SIAMSA_DEFAULT_WEIGHTS); without it the demo stops with an error (an untrained model
# would track nothing, and figures printed from it would mean nothing).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-results/demo}
mkdir -p "$OUT"
BAG=${BAG:-bags/demo_approach}
rm -rf "$OUT/recorded.mcap"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 120 ))}
export FASTRTPS_DEFAULT_PROFILES_FILE=${FASTRTPS_DEFAULT_PROFILES_FILE:-$PWD/config/fastdds_large_images.xml}
# More node parameters, e.g. DEMO_PARAMS="-p size_calibration:=0" (split on spaces).
read -r -a EXTRA_PARAMS <<< "${DEMO_PARAMS:-}"
WEIGHTS=${SIAMSA_DEFAULT_WEIGHTS:-siamsa_core/weights/default.pt}
missing=()
[ -f "$WEIGHTS" ] || missing+=("$WEIGHTS")
if [ -z "${SIAMSA_DEFAULT_WEIGHTS:-}" ]; then
  for graph in template track; do
    [ -f "siamsa_core/weights/default_onnx/$graph.onnx" ] ||
      missing+=("siamsa_core/weights/default_onnx/$graph.onnx")
  done
fi
if [ ${#missing[@]} -gt 0 ]; then
  echo "[demo] error: the demo's model is missing: ${missing[*]} (make default-onnx rebuilds" \
    "the graphs from default.pt; an untrained model is no demo)" >&2
  exit 1
fi
# The simulated object is a 0.30 x 0.20 m card: the node's Z comes from its box area, with the
# approach-aware size update (size_rate_gain) so that the box keeps up with the approach, and
# the box's scale from the card's own image expansion (size_source:=flow, docs/closing_the_loop.md)
# and the ~/target covariance's range term sized for the flow (target_scale_bias:=0.05).
.venv/bin/siamsa node --ros-args -p image_transport:=compressed -p object_width_m:=0.30 \
  -p object_height_m:=0.20 -p size_rate_gain:=0.5 -p size_source:=flow \
  -p target_scale_bias:=0.05 "${EXTRA_PARAMS[@]}" \
  > "$OUT/node.log" 2>&1 &
NODE_PID=$!
trap 'kill -INT $NODE_PID 2>/dev/null || true; wait $NODE_PID 2>/dev/null || true' EXIT
.venv/bin/siamsa bag replay "$BAG" --lockstep --record "$OUT/recorded.mcap" \
  --results-out "$OUT/demo_approach.txt"
# The plot says what it shows (the approach, the model, the backend); `bag eval` adds a line with
# the AUC and the X / Y / Z errors.
MODEL="bundled model (EfficientNet-Lite0)"
[ -n "${SIAMSA_DEFAULT_WEIGHTS:-}" ] && MODEL="model $(basename "$WEIGHTS")"
BACKEND=$(sed -n 's/.*tracker: .*, \(OpenVINO [a-z0-9]*\|ONNX Runtime [a-z0-9]*\|torch [a-z0-9]*\).*/\1/p' \
  "$OUT/node.log" | head -n 1)
.venv/bin/siamsa bag eval "$OUT/recorded.mcap" --json "$OUT/metrics.json" \
  --plot "$OUT/position_vs_truth.png" --title "Simulated approach to a 0.30 x 0.20 m card \
(3.0 to 0.5 m) through the ROS 2 node, estimate vs truth"$'\n'"SiamSA, $MODEL, \
${BACKEND:-default backend}, box scale from optical flow" > /dev/null
.venv/bin/python - "$OUT/metrics.json" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
print(f"[demo] tracking ({m['frames']} frames, release mode): AUC {m['auc']:.3f}  "
      f"P@20 {m['p20']:.3f}  NP@0.2 {m['np20']:.3f}  NP-AUC {m['np_auc']:.3f}")
p = m.get('position', {})
for axis in 'xyz':
    print(f"[demo] {axis.upper()} error: median {p[axis + '_median_m']:.3f} m "
          f"({100 * p[axis + '_median_fraction_of_range']:.1f} % of range), "
          f"p90 {p[axis + '_p90_m']:.3f} m ({100 * p[axis + '_p90_fraction_of_range']:.1f} %)")
print(f"[demo] scale error: median {p['scale_median_error']:.3f}, p90 {p['scale_p90_error']:.3f}")
t = m.get('target')
if t:
    print(f"[demo] ~/target (filtered) Z error: median {100 * t['z_median_fraction_of_range']:.1f} % "
          f"of range, p90 {100 * t['z_p90_fraction_of_range']:.1f} %; true position inside the "
          f"95 % ellipsoid in {100 * t['coverage_95']:.1f} % of {t['frames_with_target']} frames")
PY
echo "[demo] results in $OUT: metrics.json, position_vs_truth.png, demo_approach.txt"
