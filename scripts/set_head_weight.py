#!/usr/bin/env python3
"""Write a copy of a correlation-prior checkpoint with another ``head_logit_weight``.

The weights are unchanged; only the model config (how much the trained classification heads
count next to the generic correlation prior) and the provenance note change. The weight is
chosen on held-back training data (``scripts/select_epoch.sh``), never on ``datasets/val``.

    .venv/bin/python scripts/set_head_weight.py runs/effnet_prior/epoch_004.pt 0.3 \
        runs/effnet_prior_w/epoch_004_w0.3.pt
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('checkpoint')
    parser.add_argument('weight', type=float, help='head_logit_weight in [0, 1]')
    parser.add_argument('out')
    args = parser.parse_args()
    from siamsa_core.network.checkpoint import load_model, save_derived_checkpoint

    model = load_model(args.checkpoint)
    if not model.config.correlation_prior:
        print(f'{args.checkpoint} has no correlation prior', file=sys.stderr)
        return 2
    save_derived_checkpoint(model, args.out, 'head_logit_weight_from',
                            f'{os.path.basename(args.checkpoint)}, head_logit_weight set to '
                            f'{args.weight:g}', head_logit_weight=args.weight)
    print(f'wrote {args.out}: head_logit_weight {args.weight:g}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
