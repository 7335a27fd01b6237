#!/usr/bin/env python3
"""Average the weights of several checkpoints of one training run (uniform weight averaging).

Per-epoch held-back AUCs of the pretrained-backbone runs swing by 0.05-0.1 from one epoch to the
next; the mean of the last epochs' weights (as in stochastic weight averaging, without its
batch-norm refresh: the heads' running statistics are averaged too) is one model that does not
depend on which epoch happened to land well. Every checkpoint must have the same model config;
the output keeps it, with ``head_logit_weight`` optionally replaced. Pick the epochs on held-back
data (``scripts/select_prior.py``), never on ``datasets/val``.

    .venv/bin/python scripts/average_checkpoints.py runs/effnet_prior/epoch_00{6,7,8}.pt \
        --head-weight 0.3 --out runs/effnet_prior/average_6-8_w0.3.pt
"""

import argparse
import dataclasses
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('checkpoints', nargs='+', help='two or more checkpoints of one run')
    parser.add_argument('--head-weight', type=float, help='head_logit_weight of the result')
    parser.add_argument('--out', required=True)
    args = parser.parse_args()
    if len(args.checkpoints) < 2:
        parser.error('give at least two checkpoints')
    import torch
    from siamsa_core.network.checkpoint import load_model, save_derived_checkpoint

    models = [load_model(path) for path in args.checkpoints]
    first = models[0]
    base = dataclasses.replace(first.config, head_logit_weight=1.0)
    for path, model in zip(args.checkpoints, models):
        if dataclasses.replace(model.config, head_logit_weight=1.0) != base:
            print(f'{path} has another model config than {args.checkpoints[0]}', file=sys.stderr)
            return 2
    states = [m.state_dict() for m in models]
    averaged = {}
    for name, value in states[0].items():
        if value.is_floating_point():
            averaged[name] = torch.stack([s[name] for s in states]).mean(0)
        else:  # e.g. batch-norm step counters: integers, not weights
            averaged[name] = value
    first.load_state_dict(averaged, strict=True)
    weight = first.config.head_logit_weight if args.head_weight is None else args.head_weight
    save_derived_checkpoint(first, args.out, 'averaged_from',
                            ', '.join(os.path.basename(p) for p in args.checkpoints),
                            head_logit_weight=weight)
    print(f'wrote {args.out}: mean of {len(models)} checkpoints, head_logit_weight '
          f'{first.config.head_logit_weight:g}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
