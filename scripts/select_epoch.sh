#!/usr/bin/env bash
# Score every epoch of the default model's training runs on held-back simulated approaches
# (seeds 3000-3023, never trained on; SIMS=6 for the first six, which rounds 1-8 used), next
# to the held-back train videos that each run's log.json already holds; prints one line per
# epoch. The shipped epoch is the best mean of the two.
#   scripts/select_epoch.sh runs/effnet runs/effnet_stage2 > results/select.txt
set -euo pipefail
cd "$(dirname "$0")/.."
SIAMSA=${SIAMSA:-.venv/bin/siamsa}
SIMS=${SIMS:-24}
SEL=runs/data/sim_select$([ "$SIMS" = 6 ] || echo "$SIMS")
scripts/render_approaches.sh "$SEL" 3000 "$SIMS" photo > /dev/null
for run in "$@"; do
  for ckpt in "$run"/epoch_*.pt; do
    name=$(basename "$run")_$(basename "$ckpt" .pt)
    out=results/select_$(basename "$SEL")/$name
    [ -f "$out.json" ] || {
      "$SIAMSA" run-ope --dataset "$SEL" --out "$out" --checkpoint "$ckpt" --backend onnx \
        --threads 1 --no-progress > /dev/null 2>&1
      "$SIAMSA" eval --dataset "$SEL" --results "$out" --json "$out.json" > /dev/null
    }
    .venv/bin/python - "$run" "$ckpt" "$out.json" <<'PY'
import json, os, sys
run, ckpt, sim = sys.argv[1:]
epoch = int(os.path.basename(ckpt)[6:9])
log = json.load(open(os.path.join(run, 'log.json')))
real = next(e['validation']['auc'] for e in log['epochs'] if e['epoch'] == epoch)
report = json.load(open(sim))
sim_auc = report['auc'] if 'auc' in report else report['overall']['auc']
print(f'{os.path.basename(run):16s} epoch {epoch:2d}  held-back videos {real:.3f}  '
      f'sim approaches {sim_auc:.3f}  mean {(real + sim_auc) / 2:.3f}')
PY
  done
done
