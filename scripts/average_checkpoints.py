#!/usr/bin/env python3
"""Average the weights of several checkpoints (uniform or weighted weight averaging).

Per-epoch held-back AUCs of the pretrained-backbone runs swing by 0.05-0.1 from one epoch to the
next; the mean of the last epochs' weights (as in stochastic weight averaging, without its
batch-norm refresh: the heads' running statistics are averaged too) is one model that does not
depend on which epoch happened to land well. The same works across runs that started from one
checkpoint (a "model soup"), and between a run's start and its end (``--weights`` and
``--grow``: e.g. 0.5 of round 6, grown to the skip backbone, and 0.5 of round 11). Every
checkpoint must have the same model config, after ``--grow`` has grown those whose backbone the
first's extends (``checkpoint.grown_model``: the new skip conv at zero); the output keeps it,
with ``head_logit_weight`` optionally replaced. Pick the candidates on held-back data
(``scripts/select_prior.py``), never on ``datasets/val``.

    .venv/bin/python scripts/average_checkpoints.py runs/effnet_prior/epoch_00{6,7,8}.pt \
        --head-weight 0.3 --out runs/effnet_prior/average_6-8_w0.3.pt
    .venv/bin/python scripts/average_checkpoints.py siamsa_core/weights/default.pt \
        archive/effnet_shapes/default_round6.pt --grow --weights 0.7,0.3 --out runs/wise_0.7.pt
"""

import argparse
import dataclasses
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('checkpoints', nargs='+', help='two or more checkpoints of one model')
    parser.add_argument('--weights', help='comma-separated weight per checkpoint, normalised to '
                        'sum 1 (default: equal)')
    parser.add_argument('--grow', action='store_true', help='grow checkpoints whose backbone '
                        "the first checkpoint's extends into it first")
    parser.add_argument('--head-weight', type=float, help='head_logit_weight of the result')
    parser.add_argument('--out', required=True)
    args = parser.parse_args()
    if len(args.checkpoints) < 2:
        parser.error('give at least two checkpoints')
    weights = [1.0] * len(args.checkpoints)
    if args.weights:
        try:
            weights = [float(w) for w in args.weights.split(',')]
        except ValueError:
            parser.error(f'--weights must be numbers, got {args.weights!r}')
        if len(weights) != len(args.checkpoints) or min(weights) < 0 or sum(weights) <= 0:
            parser.error(f'--weights needs {len(args.checkpoints)} non-negative numbers with a '
                         f'positive sum, got {args.weights!r}')
    import torch
    from siamsa_core.config import backbone_spec
    from siamsa_core.network.checkpoint import grown_model, load_model, save_derived_checkpoint

    models = [load_model(path) for path in args.checkpoints]
    first = models[0]
    if args.grow:
        extended = backbone_spec(first.config.backbone).extends
        models = [grown_model(m, first.config.backbone)
                  if extended and m.config.backbone == extended else m for m in models]
    base = dataclasses.replace(first.config, head_logit_weight=1.0)
    for path, model in zip(args.checkpoints, models):
        if dataclasses.replace(model.config, head_logit_weight=1.0) != base:
            print(f'{path} has another model config than {args.checkpoints[0]}', file=sys.stderr)
            return 2
    states = [m.state_dict() for m in models]
    share = torch.tensor(weights, dtype=torch.float64) / sum(weights)
    averaged = {}
    for name, value in states[0].items():
        if value.is_floating_point():
            stacked = torch.stack([s[name].double() for s in states])
            averaged[name] = torch.tensordot(share, stacked, dims=1).to(value.dtype)
        else:  # e.g. batch-norm step counters: integers, not weights
            averaged[name] = value
    first.load_state_dict(averaged, strict=True)
    weight = first.config.head_logit_weight if args.head_weight is None else args.head_weight
    sources = ', '.join(f'{os.path.basename(p)} x {float(w):.3g}'
                        for p, w in zip(args.checkpoints, share))
    save_derived_checkpoint(first, args.out, 'averaged_from', sources, head_logit_weight=weight)
    print(f'wrote {args.out}: weighted mean of {sources}, head_logit_weight '
          f'{first.config.head_logit_weight:g}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
