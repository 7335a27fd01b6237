"""``siamsa eval``: score result folders against a dataset (table, JSON, report)."""

from __future__ import annotations

import argparse
import sys

from siamsa_core.cli.common import video_list
from siamsa_core.evaluation.metrics import MODES


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``eval`` subcommand."""
    parser = commands.add_parser(
        'eval', help='score OPE result folders (AUC, P@20, NP@0.2, NP-AUC)',
        description='Score one tracker\'s result folder, or a folder of tracker folders, '
        'against a dataset (UAMT layout, pysot JSON index or groundtruth_rect.txt folders).')
    parser.add_argument('--dataset', required=True, help='dataset root or pysot JSON index')
    parser.add_argument('--results', required=True,
                        help='folder of <video>.txt files, or of one such folder per tracker')
    parser.add_argument('--mode', choices=MODES, default='release',
                        help='release: the authors\' Python toolkit, bit for bit (default); '
                        'matlab: the OTB/UAV123 MATLAB convention of the published figures')
    parser.add_argument('--videos', help='comma-separated subset of videos')
    parser.add_argument('--json', help='write the figures (per tracker, video, attribute) here')
    parser.add_argument('--report', help='write a report folder (tables, PNG plots) here')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from siamsa_core.datasets import open_dataset
    from siamsa_core.evaluation import evaluate_trackers, scale_variation_profile
    from siamsa_core.evaluation.report import format_table, write_json, write_report

    videos = video_list(args.videos)
    dataset = open_dataset(args.dataset, videos)
    results = evaluate_trackers(dataset, args.results, args.mode)
    print(f'{dataset.name}: {len(dataset)} videos, mode {args.mode}')
    print(format_table(results))
    if args.json:
        write_json(args.json, results, args.mode, dataset.name, scale_variation_profile(dataset))
        print(f'figures written to {args.json}', file=sys.stderr)
    if args.report:
        write_report(results, args.report, scale_variation_profile(dataset), dataset.name)
        print(f'report written to {args.report}', file=sys.stderr)
    return 0
