#!/usr/bin/env python3
"""Write a copy of a checkpoint that records the tracker settings it was validated with.

The weights and the model config are unchanged. Every tracker that runs the copy (CLI, node,
Python API, and graphs exported from it) starts from these settings instead of the release's,
and a caller's own settings (``--set``, node parameters) still replace them. Choose them on
held-back training data, never on ``datasets/val`` (``docs/training.md``).

    .venv/bin/python scripts/set_tracker_defaults.py siamsa_core/weights/default.pt \
        /tmp/default.pt --set size_calibration=0.5 --set size_calibration_fade=0.7
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('checkpoint', help='a checkpoint in this project\'s format')
    parser.add_argument('out')
    parser.add_argument('--set', dest='items', action='append', default=[],
                        metavar='KEY=VALUE', help='a TrackerConfig field (repeatable)')
    parser.add_argument('--clear', action='store_true',
                        help='record none (the release\'s settings); excludes --set')
    args = parser.parse_args()
    from siamsa_core.cli.common import dataclass_overrides
    from siamsa_core.config import TRACKER_DEFAULTS_KEY, TrackerConfig
    from siamsa_core.network.checkpoint import load_model, save_derived_checkpoint

    if args.clear == bool(args.items):
        parser.error('give --set KEY=VALUE (one or more) or --clear')
    settings = dataclass_overrides(TrackerConfig, args.items, 'tracker setting')
    model = load_model(args.checkpoint)
    before = model.checkpoint_metadata.get(TRACKER_DEFAULTS_KEY, {})
    text = ', '.join(f'{k}={v}' for k, v in sorted(settings.items())) or 'none'
    save_derived_checkpoint(model, args.out, 'tracker_defaults_from',
                            f'{os.path.basename(args.checkpoint)}, tracker settings recorded: '
                            f'{text}', tracker_defaults=settings)
    print(f'wrote {args.out}: tracker settings {text} (were: '
          f'{", ".join(f"{k}={v}" for k, v in sorted(before.items())) or "none"})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
