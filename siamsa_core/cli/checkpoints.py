"""``siamsa convert`` and ``siamsa info``: checkpoint conversion and inspection."""

from __future__ import annotations

import argparse
import json

from siamsa_core.config import VARIANTS


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``convert``, ``info`` and ``set-defaults`` subcommands."""
    convert = commands.add_parser('convert', help='release checkpoint -> project format')
    convert.add_argument('--input', required=True, help='the authors\' model.pth')
    convert.add_argument('--variant', required=True, choices=VARIANTS)
    convert.add_argument('--out', required=True, help='output checkpoint (.pt)')
    convert.add_argument('--group-norm-groups', type=int, default=None,
                         help='GroupNorm groups of a width-reduced checkpoint (default: '
                         'min(32, channels // 4))')
    convert.add_argument('--note', help='free text stored in the provenance')
    convert.set_defaults(func=run_convert)

    info = commands.add_parser('info', help='check that a checkpoint loads strictly; print its '
                               'layout, config, provenance')
    info.add_argument('checkpoint')
    info.set_defaults(func=run_info)

    defaults = commands.add_parser(
        'set-defaults', help='copy a checkpoint with the tracker settings it was validated with',
        description='Write a copy of a checkpoint (this project\'s format) that records tracker '
        'settings: every tracker that runs the copy (CLI, node, Python API, exported graphs) '
        'starts from them instead of the release\'s, and a caller\'s own settings still replace '
        'them. The weights and model config are unchanged. Choose the settings on the '
        'cross-validation folds, never on datasets/val.')
    defaults.add_argument('checkpoint', help='a checkpoint in this project\'s format')
    defaults.add_argument('out', help='the copy to write')
    defaults.add_argument('--set', dest='items', action='append', default=[],
                          metavar='KEY=VALUE', help='a TrackerConfig field (repeatable)')
    defaults.add_argument('--clear', action='store_true',
                          help='record none (the release\'s settings); excludes --set')
    defaults.set_defaults(func=run_set_defaults)


def run_convert(args: argparse.Namespace) -> int:
    """Run ``siamsa convert``."""
    from siamsa_core.network.checkpoint import convert_release_checkpoint

    model = convert_release_checkpoint(args.input, args.out, args.variant,
                                       group_norm_groups=args.group_norm_groups,
                                       note=args.note)
    config = model.config
    print(f'converted {args.input} -> {args.out}: {config.variant}, backbone '
          f'{list(config.backbone_channels)}, head {config.head_channels}, '
          f'GroupNorm {config.group_norm_groups} groups')
    return 0


def run_set_defaults(args: argparse.Namespace) -> int:
    """Run ``siamsa set-defaults``."""
    import os

    from siamsa_core.cli.common import dataclass_overrides
    from siamsa_core.config import TRACKER_DEFAULTS_KEY, TrackerConfig
    from siamsa_core.errors import ConfigError
    from siamsa_core.network.checkpoint import load_model, save_derived_checkpoint

    if args.clear == bool(args.items):
        raise ConfigError('give --set KEY=VALUE (one or more) or --clear')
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


def run_info(args: argparse.Namespace) -> int:
    """Run ``siamsa info``: exit 2 unless the tensors load strictly into the stored model.

    A release-layout file is checked against the iros22 architecture inferred from its shapes
    (both variants have the same layout).
    """
    from siamsa_core.network.checkpoint import load_model, read_checkpoint

    contents = read_checkpoint(args.checkpoint)
    load_model(args.checkpoint, variant=None if contents.layout == 'siamsa' else 'iros22')
    info = {'layout': contents.layout, 'loads_strictly': True,
            'tensors': len(contents.state_dict),
            'parameters': int(sum(t.numel() for k, t in contents.state_dict.items()
                                  if not k.endswith(('running_mean', 'running_var',
                                                     'num_batches_tracked', 'basis'))))}
    if contents.model_config is not None:
        info['model_config'] = contents.model_config.to_dict()
    info.update(contents.metadata)
    print(json.dumps(info, indent=2, default=str))
    return 0
