"""``siamsa prepare``: pre-crop a UAMT or still-image dataset into pysot's crop511 layout, or
(``--kind teacher``) write the teacher's pseudo tracks of a UAMT-layout collection."""

from __future__ import annotations

import argparse
import os
import time
from typing import TYPE_CHECKING

from siamsa_core.training.config import PREPARE_KINDS

if TYPE_CHECKING:
    from siamsa_core.training.teacher import TeacherConfig

TEACHER_KIND = 'teacher'


def _setting(text: str):
    try:
        score, fb = (float(v) for v in text.split(':'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'a setting is MIN_SCORE:MIN_FB_IOU, got {text!r}'
                                         ) from None
    return score, fb


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``prepare`` and ``teacher-check`` subcommands."""
    from siamsa_core.training.teacher import PROPOSALS, TeacherConfig

    defaults = TeacherConfig()
    prepare = commands.add_parser('prepare', help='pre-crop training data to 511x511 crops '
                                  '(pysot crop511 layout + train.json), or write teacher '
                                  'pseudo tracks (--kind teacher)')
    prepare.add_argument('--kind', choices=PREPARE_KINDS + (TEACHER_KIND,), required=True,
                         help='uamt: data_seq/ + anno/; got10k: GOT-10k train or val folder '
                         '(list.txt); images: images + boxes.json; teacher: NanoTrack v2 '
                         'pseudo tracks of a UAMT-layout collection (docs/training.md)')
    prepare.add_argument('--root', required=True, help='dataset folder')
    prepare.add_argument('--out', required=True, help='output folder (teacher: named like the '
                         'collection, e.g. runs/teacher/train)')
    prepare.add_argument('--no-progress', action='store_true', help='no progress bar')
    teacher = prepare.add_argument_group('teacher (--kind teacher)')
    teacher.add_argument('--peers', default=os.environ.get('SIAMSA_PEERS'),
                         help='folder with NanoTrack v2\'s ONNX files (default $SIAMSA_PEERS)')
    teacher.add_argument('--seeds-per-frame', type=int, default=defaults.seeds_per_frame,
                         help=f'seed boxes per seed frame (default {defaults.seeds_per_frame})')
    teacher.add_argument('--seed-frame-step', type=int, default=defaults.seed_frame_step,
                         help='seed on every n-th stored frame (default '
                         f'{defaults.seed_frame_step})')
    teacher.add_argument('--max-length', type=int, default=defaults.max_length,
                         help='longest pseudo track, stored frames with the seed frame '
                         f'(default {defaults.max_length})')
    teacher.add_argument('--min-score', type=float, default=defaults.min_score,
                         help='lowest teacher score of a kept frame, 0..1 (default '
                         f'{defaults.min_score})')
    teacher.add_argument('--min-fb-iou', type=float, default=defaults.min_fb_iou,
                         help='lowest forward-backward IoU, 0..1 (default '
                         f'{defaults.min_fb_iou})')
    teacher.add_argument('--min-edge-density', type=float, default=defaults.min_edge_density,
                         help='lowest share of edge pixels in a seed box, 0 = no filter '
                         f'(default {defaults.min_edge_density})')
    teacher.add_argument('--max-label-iou', type=float, default=defaults.max_label_iou,
                         help='highest IoU of a seed box with the labelled box, 1 = no filter '
                         f'(default {defaults.max_label_iou})')
    teacher.add_argument('--proposals', choices=PROPOSALS, default=defaults.proposals,
                         help='seed boxes: random (default) or mser (boxes of the frame\'s '
                         'MSER regions)')
    teacher.add_argument('--seed', type=int, default=defaults.seed,
                         help=f'seed of the seed boxes (default {defaults.seed})')
    teacher.add_argument('--overwrite', action='store_true',
                         help='replace the pseudo tracks of an earlier run in --out')
    prepare.set_defaults(func=run)

    check = commands.add_parser(
        'teacher-check', help='how good the teacher\'s pseudo labels are where truth exists',
        description='Seed NanoTrack v2 on the labelled box of every --seed-frame-step-th frame '
        'of each track of a UAMT-layout collection, run the pseudo-track procedure once per '
        'seed, and print for each MIN_SCORE:MIN_FB_IOU setting the IoU of the teacher\'s boxes '
        'with the truth over the frames it keeps and over every frame it ran (median, share '
        '>= 0.5). Choose settings on train, never on val; write down how many were compared.')
    check.add_argument('--root', required=True, help='UAMT-layout collection (train only)')
    check.add_argument('--peers', default=os.environ.get('SIAMSA_PEERS'),
                       help='folder with NanoTrack v2\'s ONNX files (default $SIAMSA_PEERS)')
    check.add_argument('--settings', nargs='+', type=_setting,
                       default=[(0.5, 0.5), (0.8, 0.6), (0.85, 0.75)],
                       help='MIN_SCORE:MIN_FB_IOU pairs to compare (default 0.5:0.5 0.8:0.6 '
                       '0.85:0.75)')
    check.add_argument('--seed-frame-step', type=int, default=15,
                       help='seed on every N-th stored frame (default 15)')
    check.add_argument('--max-length', type=int, default=defaults.max_length,
                       help=f'frames per seed (default {defaults.max_length})')
    check.add_argument('--videos', help='comma-separated subset of videos')
    check.add_argument('--json', help='also write the figures here')
    check.set_defaults(func=run_teacher_check)


def teacher_config(args: argparse.Namespace) -> 'TeacherConfig':
    """The :class:`~siamsa_core.training.teacher.TeacherConfig` of the options (checked)."""
    from siamsa_core.training.teacher import TeacherConfig

    return TeacherConfig(seeds_per_frame=args.seeds_per_frame,
                         seed_frame_step=args.seed_frame_step, max_length=args.max_length,
                         min_score=args.min_score, min_fb_iou=args.min_fb_iou,
                         min_edge_density=args.min_edge_density,
                         max_label_iou=args.max_label_iou, seed=args.seed,
                         proposals=args.proposals)


def run_teacher(args: argparse.Namespace) -> int:
    """``--kind teacher``: pseudo tracks of ``--root`` written to ``--out``."""
    from siamsa_core.errors import ConfigError
    from siamsa_core.training import teacher

    config = teacher_config(args)
    teacher.check_output_dir(args.root, args.out)
    if not args.overwrite and os.path.exists(os.path.join(args.out, 'anno')):
        raise ConfigError(f'{args.out} already holds pseudo tracks: pass --overwrite or '
                          'remove it')
    make_teacher = teacher.teacher_factory(args.peers)
    began = time.perf_counter()
    bar = None
    progress = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=teacher.count_seed_frames(args.root, config),
                   desc=f'teacher {os.path.basename(os.path.normpath(args.root))}',
                   unit='seed frame')
        progress = bar.update
    try:
        tracks, counts = teacher.pseudo_tracks(args.root, args.peers, config,
                                               progress=progress, make_teacher=make_teacher)
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - began
    settings = teacher.config_dict(config)
    settings['outcomes'] = dict(counts.outcomes)
    settings['seconds'] = round(seconds, 1)
    teacher.write_pseudo_tracks(tracks, args.root, args.out, settings, overwrite=args.overwrite)
    outcomes = ', '.join(f'{k} {v}' for k, v in counts.outcomes.items())
    print(f'{counts.tracks} pseudo tracks, {counts.frames} frames, mean length '
          f'{counts.mean_length:.1f}, acceptance {100 * counts.acceptance:.1f} % of '
          f'{counts.seeds} seeds ({outcomes}), {seconds:.0f} s; wrote {args.out} (train from '
          f'it with a source {{"kind": "uamt", "root": "{args.out}"}})')
    return 0


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    import cv2

    cv2.setNumThreads(1)
    if args.kind == TEACHER_KIND:
        return run_teacher(args)

    from siamsa_core.training.config import SourceConfig
    from siamsa_core.training.prepare import prepare_crop511

    counts = prepare_crop511(SourceConfig(args.kind, args.root), args.out,
                             progress=not args.no_progress)
    print(f'wrote {counts["crops"]} crops of {counts["videos"]} videos and '
          f'{args.out}/train.json; train from it with a source {{"kind": "crop511", "root": '
          f'"{args.out}"}}')
    return 0


def run_teacher_check(args: argparse.Namespace) -> int:
    """Run ``siamsa teacher-check``."""
    import dataclasses
    import json
    import sys

    import cv2
    from tqdm import tqdm

    from siamsa_core.errors import ConfigError
    from siamsa_core.training.teacher import TeacherConfig, truth_check

    if os.path.basename(os.path.normpath(args.root)) == 'val':
        raise ConfigError('choose the teacher\'s settings on train, never on val')
    if not args.peers:
        raise ConfigError('the teacher needs --peers DIR (NanoTrack v2\'s ONNX files) or '
                          '$SIAMSA_PEERS')
    cv2.setNumThreads(1)
    configs = [TeacherConfig(seed_frame_step=args.seed_frame_step, max_length=args.max_length,
                             min_score=score, min_fb_iou=fb) for score, fb in args.settings]
    began = time.perf_counter()
    videos = args.videos.split(',') if args.videos else None
    with tqdm(desc='labelled seeds', unit='seed frame', file=sys.stderr) as bar:
        results = truth_check(args.root, args.peers, configs, videos=videos,
                              progress=bar.update)
    seconds = time.perf_counter() - began
    print(f'{args.root}: {results[0]["seeds"]} labelled seeds (every {args.seed_frame_step}th '
          f'frame), up to {args.max_length} frames each, {len(configs)} settings compared, '
          f'{seconds:.0f} s')
    print('min_score min_fb_iou | accepted mean_len | kept: frames median_IoU >=0.5 | '
          'all: frames median_IoU >=0.5')
    for config, result in zip(configs, results):
        print(f'{config.min_score:9.2f} {config.min_fb_iou:10.2f} | '
              f'{result["kept"]:4d}/{result["seeds"]:<4d} {result["mean_length"]:7.1f} | '
              f'{result["frames_kept"]:11d} {result["median_kept"]:10.3f} '
              f'{result["share50_kept"]:5.3f} | {result["frames_all"]:10d} '
              f'{result["median_all"]:10.3f} {result["share50_all"]:5.3f}')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump({'root': args.root, 'seconds': seconds,
                       'settings': [dataclasses.asdict(c) for c in configs],
                       'results': results}, handle, indent=1)
    return 0
