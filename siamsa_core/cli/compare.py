"""``siamsa compare``: SiamSA and peer trackers under one protocol, accuracy and speed."""

from __future__ import annotations

import argparse
import os
import sys

from siamsa_core.cli.common import (add_model_arguments, add_tracker_arguments, tracker_config,
                                    video_list)
from siamsa_core.errors import ConfigError
from siamsa_core.evaluation.metrics import MODES

SPEED_COLUMNS = [('fps', 'frames/s', '8.1f')]


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``compare`` subcommand."""
    parser = commands.add_parser(
        'compare', help='run SiamSA and peer trackers on the same sequences and compare',
        description='Runs each tracker with the released OPE protocol (init from '
        '(x+0.5, y+0.5, w, h) of the first gt box) on the same sequences in one process, then '
        'scores them. Speed is frames/s of the tracker step alone (image decoding excluded).')
    parser.add_argument('--dataset', required=True, help='dataset root or pysot JSON index')
    parser.add_argument('--trackers', default='siamsa,nano,vit,mil',
                        help='comma-separated: siamsa, nano, vit, mil, csrt, kcf '
                        '(default: siamsa,nano,vit,mil)')
    parser.add_argument('--peers', default=os.environ.get('SIAMSA_PEERS'),
                        help='folder with the peer model files (NanoTrack, VitTrack ONNX); '
                        'default: $SIAMSA_PEERS')
    parser.add_argument('--out', default=os.path.join('results', 'compare'),
                        help='folder for <tracker>/<video>.txt results (default: '
                        'results/compare)')
    parser.add_argument('--mode', choices=MODES, default='release',
                        help='scoring mode (default: release)')
    parser.add_argument('--videos', help='comma-separated subset of videos')
    parser.add_argument('--json', help='write figures and speeds here')
    parser.add_argument('--report', help='write a report folder (tables, PNG plots) here')
    parser.add_argument('--no-progress', action='store_true', help='no progress bars')
    add_model_arguments(parser)
    add_tracker_arguments(parser)
    parser.set_defaults(func=run)


def _siamsa_factory(args):
    import siamsa_core
    from siamsa_core.cli.common import load_cli_model

    model = load_cli_model(args)
    config = tracker_config(model, args.tracker_set)
    label = 'siamsa-untrained' if args.random_weights else 'siamsa'
    return label, lambda: siamsa_core.SiamSATracker(model, config)


def _speed(runs):
    frames = sum(r.frames - 1 for r in runs.values())
    seconds = sum(r.step_ms_mean * (r.frames - 1) for r in runs.values() if r.frames > 1) / 1e3
    return {'fps': frames / seconds if seconds > 0 else None, 'tracked_frames': frames,
            'step_ms_mean': 1e3 * seconds / frames if frames else None}


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    import cv2

    from siamsa_core.datasets import open_dataset
    from siamsa_core.evaluation import evaluate_trackers, scale_variation_profile
    from siamsa_core.evaluation.peers import PeerUnavailableError, peer_factory
    from siamsa_core.evaluation.report import format_table, write_json, write_report
    from siamsa_core.runs.ope import run_ope
    from siamsa_core.runtime import configure_threads

    names = [n.strip() for n in args.trackers.split(',') if n.strip()]
    if not names:
        raise ConfigError('--trackers lists no tracker')
    if len(set(names)) != len(names):
        raise ConfigError(f'--trackers lists a tracker twice: {names}')
    videos = video_list(args.videos)
    dataset = open_dataset(args.dataset, videos)
    # Build every factory first, so a missing model or OpenCV module fails before any run.
    # A peer that this OpenCV build lacks is skipped with a notice; a missing model file is an
    # error.
    factories, unavailable = {}, {}
    for name in names:
        if name == 'siamsa':
            label, factory = _siamsa_factory(args)
            factories[label] = (factory, None)
            continue
        try:
            factories[name] = (peer_factory(name, args.peers), name)
        except PeerUnavailableError as exc:
            unavailable[name] = str(exc)
            print(f'skipping {name}: {exc}', file=sys.stderr)
    if not factories:
        raise ConfigError('none of the requested trackers can run here: '
                          + '; '.join(unavailable.values()))
    threads = configure_threads(args.threads)
    folders, speeds = {}, {}
    for label, (factory, peer) in factories.items():
        # The network of each tracker gets the same thread count: torch's for SiamSA,
        # OpenCV's (DNN) for the peers.
        cv2.setNumThreads(threads if peer else 1)
        print(f'== {label}: {len(dataset)} videos', file=sys.stderr)
        folder = os.path.join(args.out, label)
        runs = run_ope(factory, dataset, folder, progress=not args.no_progress,
                       log=lambda text: print(text, file=sys.stderr))
        folders[label], speeds[label] = folder, _speed(runs)
    cv2.setNumThreads(1)
    results = evaluate_trackers(dataset, args.out, args.mode, folders)
    print(f'{dataset.name}: {len(dataset)} videos, mode {args.mode}, {threads} thread(s)')
    print(format_table(results, speeds, SPEED_COLUMNS))
    for name in unavailable:
        print(f'{name}: not run (unavailable in this OpenCV build)')
    profile = scale_variation_profile(dataset) if (args.json or args.report) else None
    if args.json:
        write_json(args.json, results, args.mode, dataset.name, profile, speeds)
    if args.report:
        write_report(results, args.report, profile, dataset.name, speeds, SPEED_COLUMNS)
        print(f'report written to {args.report}', file=sys.stderr)
    return 0
