#!/usr/bin/env bash
# Re-make the bundled demo bag bags/demo_approach/ and its truth files from the simulator config
# siamsa_core.sim.demo.DEMO_CONFIG (deterministic: a test checks the committed bag against it).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$PY" -c "import sys; from siamsa_core.sim.demo import render_demo_sequence; render_demo_sequence(sys.argv[1])" "$work"
rm -rf bags/demo_approach
"$(dirname "$PY")/siamsa" bag from-sequence --dataset "$work" --video demo_approach --out bags/demo_approach
cp "$work/truth/demo_approach.csv" bags/demo_approach_truth.csv
cp "$work/truth/demo_approach.json" bags/demo_approach_truth.json
du -sh bags/demo_approach
