"""``siamsa tune``: grid-search penalty_k, window_influence and lr on held-back sequences."""

from __future__ import annotations

import argparse
import json
import os
import sys

from siamsa_core.cli.common import (add_model_arguments, add_tracker_arguments, load_cli_backend,
                                    tracker_config, video_list)


def _floats(text: str):
    try:
        return [float(v) for v in text.split(',') if v]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected comma-separated numbers, got {text!r}'
                                         ) from None


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``tune`` subcommand."""
    parser = commands.add_parser(
        'tune', help='grid-search the tracker hyper-parameters on held-back sequences',
        description='Score every combination of penalty_k, window_influence and lr with an '
        'OPE (release-mode AUC) on sequences kept in memory. Use sequences the model did not '
        'train on and that you do not report.')
    parser.add_argument('--dataset', required=True, help='UAMT-layout root (data_seq/, anno/)')
    parser.add_argument('--videos', help='comma-separated subset of videos (default: all)')
    parser.add_argument('--max-frames', type=int, default=0,
                        help='first N frames of each video only (default: all)')
    parser.add_argument('--penalty-k', type=_floats, default=[0.04, 0.079, 0.15],
                        help='values to try (default 0.04,0.079,0.15; release 0.079)')
    parser.add_argument('--window-influence', type=_floats, default=[0.3, 0.44, 0.55],
                        help='values to try (default 0.3,0.44,0.55; release 0.44)')
    parser.add_argument('--lr', type=_floats, default=[0.2, 0.31, 0.45],
                        help='values to try (default 0.2,0.31,0.45; release 0.31)')
    parser.add_argument('--json', help='write every grid point (best first) here')
    add_model_arguments(parser)
    add_tracker_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from siamsa_core.datasets import UAMTDataset
    from siamsa_core.runs.tuning import load_clips, tune_tracker

    videos = video_list(args.videos)
    dataset = UAMTDataset(args.dataset, videos)
    _, backend = load_cli_backend(args)
    base = tracker_config(backend, args.tracker_set)
    clips = load_clips(dataset, args.max_frames)
    grid = {'penalty_k': args.penalty_k, 'window_influence': args.window_influence,
            'lr': args.lr}
    print(f'tuning on {len(clips)} videos, {sum(len(c.frames) for c in clips)} frames in '
          f'memory', file=sys.stderr)
    results = tune_tracker(backend, base, clips, grid,
                           log=lambda line: print(line, file=sys.stderr))
    release = {name: getattr(base, name) for name in grid}
    release_auc = next((r.mean_auc for r in results if r.settings == release), None)
    print(f'{"penalty_k":>9} {"window":>7} {"lr":>6} {"AUC":>6}')
    for row in results[:10]:
        s = row.settings
        print(f'{s["penalty_k"]:>9g} {s["window_influence"]:>7g} {s["lr"]:>6g} '
              f'{row.mean_auc:6.3f}')
    if release_auc is not None:
        print(f'release settings {release}: AUC {release_auc:.3f}')
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump({'dataset': dataset.root, 'videos': [c.name for c in clips],
                       'max_frames': args.max_frames, 'release': release,
                       'results': [r.to_dict() for r in results]}, handle, indent=2)
        print(f'grid written to {args.json}', file=sys.stderr)
    return 0
