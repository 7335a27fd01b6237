"""How good are the teacher's pseudo labels where truth exists? (docs/training.md)

Seeds NanoTrack v2 on the *labelled* box of every ``--seed-frame-step``-th frame of each track
of a UAMT-layout collection, runs the pseudo-track procedure of
:mod:`siamsa_core.training.teacher` once per seed, and prints, for each threshold setting,
the IoU of the teacher's boxes with the ground truth over the frames a setting keeps and over
every frame the teacher ran (median, share >= 0.5). Choose settings on ``train`` only (never
``val``) and write down how many were compared.

    .venv/bin/python scripts/teacher_quality.py --root ../shared/datasets/train \\
        --peers ../shared/peers --settings 0.5:0.5 0.8:0.6 0.85:0.75
"""

import argparse
import dataclasses
import json
import sys
import time

from siamsa_core.errors import ConfigError
from siamsa_core.training.teacher import TeacherConfig, truth_check


def _setting(text):
    try:
        score, fb = (float(v) for v in text.split(':'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'a setting is MIN_SCORE:MIN_FB_IOU, got {text!r}')
    return score, fb


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--root', required=True, help='UAMT-layout collection (train only)')
    parser.add_argument('--peers', required=True, help='folder with NanoTrack v2\'s ONNX files')
    parser.add_argument('--settings', nargs='+', type=_setting,
                        default=[(0.5, 0.5), (0.8, 0.6), (0.85, 0.75)],
                        help='MIN_SCORE:MIN_FB_IOU pairs to compare')
    parser.add_argument('--seed-frame-step', type=int, default=15)
    parser.add_argument('--max-length', type=int, default=TeacherConfig.max_length)
    parser.add_argument('--videos', default=None, help='comma-separated subset')
    parser.add_argument('--json', default=None, help='also write the figures here')
    args = parser.parse_args(argv)
    if 'val' in args.root.rstrip('/').split('/')[-1:]:
        print('teacher_quality: choose settings on train, never on val', file=sys.stderr)
        return 2
    import cv2
    from tqdm import tqdm

    cv2.setNumThreads(1)
    try:
        configs = [TeacherConfig(seed_frame_step=args.seed_frame_step,
                                 max_length=args.max_length, min_score=s, min_fb_iou=f)
                   for s, f in args.settings]
    except ConfigError as exc:
        print(f'teacher_quality: {exc}', file=sys.stderr)
        return 2
    began = time.perf_counter()
    videos = args.videos.split(',') if args.videos else None
    with tqdm(desc='labelled seeds', unit='seed frame') as bar:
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


if __name__ == '__main__':
    sys.exit(main())
