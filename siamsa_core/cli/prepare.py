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


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``prepare`` subcommand."""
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
