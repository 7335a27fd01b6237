#!/usr/bin/env python3
"""Where a tracker's boxes go wrong: robustness, centre, scale and aspect, beside OpenCV peers.

Each tracker runs OPE (release mode) on held-back data and every frame after the first with a
usable truth is split into:

- *tracked*: share of frames whose box centre lies within half the truth's size
  ``sqrt(w h)`` of the truth's centre (the rest count as lost);
- on tracked frames, medians of the centre error over ``sqrt(w h)``, of ``|log|`` of the
  scale ratio ``sqrt(w h) / sqrt(w_gt h_gt)`` (and its signed median, the bias), and of
  ``|log|`` of the aspect ratio ``(w / h) / (w_gt / h_gt)`` (and its bias); the per-frame
  parts are :func:`siamsa_core.evaluation.metrics.box_error_components`.

Default sets: the bundled recipe's five held-back training videos and the 24 held-back
simulated approaches (``scripts/render_approaches.sh runs/data/sim_select24 3000 24 photo``).
``datasets/val`` is never read unless named.

    .venv/bin/python scripts/box_error_report.py --onnx-dir siamsa_core/weights/default_onnx \
        --peers nano --json results/box_errors.json
"""

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RECIPE = os.path.join(ROOT, 'configs', 'train_effnet_shapes.json')
FIELDS = ('auc', 'tracked', 'centre', 'scale', 'scale_bias', 'aspect', 'aspect_bias')


def summary(errors, aucs):
    """The :data:`FIELDS` of one tracker on one set."""
    tracked = errors[errors[:, 3] > 0]
    return {'auc': float(np.mean(aucs)), 'tracked': float(errors[:, 3].mean()),
            'centre': float(np.median(tracked[:, 0])),
            'scale': float(np.median(np.abs(tracked[:, 1]))),
            'scale_bias': float(np.median(tracked[:, 1])),
            'aspect': float(np.median(np.abs(tracked[:, 2]))),
            'aspect_bias': float(np.median(tracked[:, 2]))}


def _sets(args):
    from siamsa_core.datasets import UAMTDataset

    if args.set:
        sets = []
        for text in args.set:
            root, _, names = text.partition('=')
            sets.append(UAMTDataset(root, [n for n in names.split(',') if n] or None))
        return sets
    with open(RECIPE, encoding='utf-8') as handle:
        validation = json.load(handle)['validation']
    root = os.path.normpath(os.path.join(os.path.dirname(RECIPE), validation['root']))
    return [UAMTDataset(root, list(validation['videos'])),
            UAMTDataset(os.path.join(ROOT, 'runs', 'data', 'sim_select24'))]


def _trackers(args):
    """``(label, make_tracker)`` for every tracker asked for."""
    import siamsa_core
    from siamsa_core.deploy.builder import build_backend
    from siamsa_core.evaluation.peers import peer_factory

    trackers = []
    for folder in args.onnx_dir or ():
        backend = build_backend(None, 'openvino', 'fp32', onnx_dir=folder,
                                num_threads=args.threads)
        trackers.append((os.path.basename(os.path.normpath(folder)),
                         lambda b=backend: siamsa_core.SiamSATracker(b)))
    for name in args.peers.split(',') if args.peers else ():
        trackers.append((name, peer_factory(name, args.peers_dir)))
    return trackers


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--onnx-dir', action='append',
                        help='graphs of `siamsa export` (repeatable), run by OpenVINO fp32')
    parser.add_argument('--peers', default='', help='OpenCV peers, e.g. nano,vit')
    parser.add_argument('--peers-dir', default=os.path.join(ROOT, '..', 'shared', 'peers'))
    parser.add_argument('--set', action='append', metavar='ROOT[=VIDEO,...]',
                        help='a UAMT-layout set (repeatable; default: the held-back videos of '
                        'configs/train_effnet_shapes.json and runs/data/sim_select24)')
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--json', help='write the table here')
    args = parser.parse_args()
    from siamsa_core.evaluation import evaluate_video
    from siamsa_core.evaluation.metrics import box_error_components
    from siamsa_core.runs.ope import track_video

    trackers = _trackers(args)
    if not trackers:
        parser.error('give --onnx-dir and / or --peers')
    table = []
    print(f'{"tracker":>24} {"set":>14}  ' + '  '.join(f'{f:>11}' for f in FIELDS))
    for dataset in _sets(args):
        for label, make in trackers:
            errors, aucs = [], []
            for name in dataset.video_names:
                clip = dataset.video(name)
                boxes, _ = track_video(make(), clip)
                errors.append(box_error_components(clip.gt_xywh, boxes))
                aucs.append(evaluate_video(clip.gt_xywh, np.asarray(boxes),
                                           mode='release')['auc'])
            row = {'tracker': label, 'set': dataset.name,
                   **summary(np.concatenate(errors), aucs)}
            table.append(row)
            print(f'{label:>24} {dataset.name:>14}  '
                  + '  '.join(f'{row[f]:>11.3f}' for f in FIELDS), flush=True)
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump(table, handle, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
