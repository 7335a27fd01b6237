"""``siamsa run-ope``: one-pass evaluation over a UAMT-layout dataset."""

from __future__ import annotations

import argparse
import sys

from siamsa_core.cli.common import (add_model_arguments, add_tracker_arguments,
                                    add_tracker_kind_arguments, tracker_factory, video_list)


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``run-ope`` subcommand."""
    ope = commands.add_parser('run-ope', help='one-pass evaluation over a UAMT-layout dataset')
    ope.add_argument('--dataset', required=True, help='dataset root (data_seq/ and anno/)')
    ope.add_argument('--out', required=True, help='folder for <video>.txt result files')
    ope.add_argument('--videos', help='comma-separated subset of videos')
    ope.add_argument('--no-progress', action='store_true', help='no progress bars')
    add_model_arguments(ope)
    add_tracker_arguments(ope)
    add_tracker_kind_arguments(ope)
    ope.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from siamsa_core.datasets import UAMTDataset
    from siamsa_core.runs.ope import run_ope

    videos = video_list(args.videos)
    dataset = UAMTDataset(args.dataset, videos)
    make_tracker, description = tracker_factory(args)
    print(f'OPE on {dataset.root}: {len(dataset)} videos -> {args.out} ({description})',
          file=sys.stderr)
    run_ope(make_tracker, dataset, args.out, progress=not args.no_progress, log=print)
    return 0
