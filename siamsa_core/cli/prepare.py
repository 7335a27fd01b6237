"""``siamsa prepare``: pre-crop a UAMT or still-image dataset into pysot's crop511 layout."""

from __future__ import annotations

import argparse

from siamsa_core.training.config import PREPARE_KINDS


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``prepare`` subcommand."""
    prepare = commands.add_parser('prepare', help='pre-crop training data to 511x511 crops '
                                  '(pysot crop511 layout + train.json)')
    prepare.add_argument('--kind', choices=PREPARE_KINDS, required=True,
                         help='uamt: data_seq/ + anno/; got10k: GOT-10k train or val folder '
                         '(list.txt); images: images + boxes.json')
    prepare.add_argument('--root', required=True, help='dataset folder')
    prepare.add_argument('--out', required=True, help='output folder')
    prepare.add_argument('--no-progress', action='store_true', help='no progress bar')
    prepare.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    import cv2

    from siamsa_core.training.config import SourceConfig
    from siamsa_core.training.prepare import prepare_crop511

    cv2.setNumThreads(1)
    counts = prepare_crop511(SourceConfig(args.kind, args.root), args.out,
                             progress=not args.no_progress)
    print(f'wrote {counts["crops"]} crops of {counts["videos"]} videos and '
          f'{args.out}/train.json; train from it with a source {{"kind": "crop511", "root": '
          f'"{args.out}"}}')
    return 0
