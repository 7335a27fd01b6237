"""``siamsa train``: train a SiamSA model from a config file (see ``configs/``).

Distributed: ``torchrun --nproc_per_node N -m siamsa_core.cli train --config FILE``.
"""

from __future__ import annotations

import argparse

from siamsa_core.cli.common import parse_overrides


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``train`` subcommand."""
    train = commands.add_parser('train', help='train a SiamSA model (config file: JSON/YAML)')
    train.add_argument('--config', required=True, help='training config (.json, or .yaml with '
                       'PyYAML installed); see configs/train_uamt.json')
    train.add_argument('--resume', action='store_true',
                       help='continue from output_dir/train_state.pt (after its last epoch)')
    train.add_argument('--stop-after-epoch', type=int, metavar='N',
                       help='stop after epoch N; the learning-rate schedule stays that of the '
                       'configured epochs, so --resume later continues it unchanged')
    train.add_argument('--set', action='append', default=[], metavar='KEY=JSON',
                       help='override a config value, e.g. --set epochs=2 --set optim.base_lr='
                       '0.005 (repeatable)')
    train.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    import cv2

    from siamsa_core.training.config import load_config
    from siamsa_core.training.engine import Trainer

    from siamsa_core.errors import ConfigError

    cv2.setNumThreads(1)
    if args.stop_after_epoch is not None and args.stop_after_epoch < 1:
        raise ConfigError(f'--stop-after-epoch must be >= 1, got {args.stop_after_epoch}')
    config = load_config(args.config, parse_overrides(args.set))
    trainer = Trainer(config, resume=args.resume, log=print)
    try:
        history = trainer.run(stop_after_epoch=args.stop_after_epoch)
    finally:
        trainer.close()
    if trainer.rank == 0 and history:
        last = history[-1]
        print(f'done: {last["epoch"]} epochs, {last["step"]} steps; checkpoint '
              f'{trainer.checkpoint_path(last["epoch"])}')
    return 0
