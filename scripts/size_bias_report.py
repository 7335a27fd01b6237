#!/usr/bin/env python3
"""The network's size regression alone, per video: its bias, how much of a wrong search size it
keeps, and whether the init frame predicts the bias (never val unless named).

Teacher forcing: on every frame with a usable truth the tracker searches once at the true
centre, at the true size times ``k`` (0.8, 1.0, 1.25), with no size update, and the chosen box
is compared with the truth as ``ln(regressed / true)`` of ``w`` and ``h``. Per video it prints
the medians at each ``k``; ``keeps`` is the slope of those medians over ``ln k`` (0: the
regression finds the true size whatever size it searched at; 1: it returns the size it was
given); ``init`` is the same measurement on the init frame around the init box, which is what
``TrackerConfig.size_calibration`` measures; the last line gives, over the videos, the
correlation between the init frame's bias and the video's median bias at ``k`` 1.

    .venv/bin/python scripts/size_bias_report.py [--onnx-dir DIR] [--dataset ROOT]
        [--videos a,b] [--threads N]

Default: the bundled model's graphs on OpenVINO fp32 and the five held-back training videos.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from scripts.heldback_size_source import held_back_videos  # noqa: E402

SIZE_FACTORS = (0.8, 1.0, 1.25)


def regressed_size_log(tracker, state, image, center_xy, size_wh) -> np.ndarray:
    """``ln(regressed / size_wh)`` ``(2,)`` of one search at ``center_xy`` and ``size_wh``."""
    probe = state.copy()
    probe.center_xy = np.asarray(center_xy, float)
    box = tracker.search_box(probe, image, size_wh)
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.log(box[2:] / size_wh)


def video_report(tracker, clip):
    """``(init bias (2,), {k: per-frame ln(regressed / true) (N, 2)})`` of one video."""
    truth = np.asarray(clip.gt_xywh, float)
    frames = list(clip.frames())
    state = tracker.start(frames[0], truth[0])
    init = regressed_size_log(tracker, state, frames[0], state.center_xy, state.size_wh)
    per_k = {k: [] for k in SIZE_FACTORS}
    for image, box in zip(frames[1:], truth[1:]):
        if not (np.all(np.isfinite(box)) and box[2] >= 2 and box[3] >= 2):
            continue
        center = box[:2] + (box[2:] - 1) / 2
        for k in SIZE_FACTORS:
            error = regressed_size_log(tracker, state, image, center, box[2:] * k)
            per_k[k].append(error + np.log(k))  # relative to the truth, not to the search size
    return init, {k: np.array(v).reshape(-1, 2) for k, v in per_k.items()}


def kept_share(medians) -> np.ndarray:
    """Slope of the median ``ln(regressed / true)`` ``(2,)`` over ``ln k`` between the
    smallest and the largest search-size factor: the share of a wrong size the output keeps."""
    low, high = SIZE_FACTORS[0], SIZE_FACTORS[-1]
    return (medians[high] - medians[low]) / np.log(high / low)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--onnx-dir', default=os.path.join('siamsa_core', 'weights',
                                                           'default_onnx'))
    parser.add_argument('--dataset', default='../shared/datasets/train')
    parser.add_argument('--videos', default=held_back_videos())
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    import siamsa_core
    from siamsa_core.datasets import UAMTDataset
    from siamsa_core.deploy.builder import build_backend

    backend = build_backend(None, 'openvino', 'fp32', onnx_dir=args.onnx_dir,
                            num_threads=args.threads)
    tracker = siamsa_core.SiamSATracker(backend)
    dataset = UAMTDataset(args.dataset, args.videos.split(',') if args.videos else None)
    heads = '  '.join(f'k={k}: w / h' for k in SIZE_FACTORS)
    print(f'{"video":28s} {heads}   keeps w / h    init w / h')
    inits, medians, pooled = [], [], {k: [] for k in SIZE_FACTORS}
    for name in dataset.video_names:
        init, per_k = video_report(tracker, dataset.video(name))
        med = {k: np.median(v, axis=0) for k, v in per_k.items() if len(v)}
        if len(med) < len(SIZE_FACTORS):
            continue
        for k, v in per_k.items():
            pooled[k].append(v)
        keeps = kept_share(med)
        inits.append(init)
        medians.append(med[1.0])
        cells = '  '.join(f'{med[k][0]:+.3f} / {med[k][1]:+.3f}' for k in SIZE_FACTORS)
        print(f'{name[:28]:28s} {cells}   {keeps[0]:.2f} / {keeps[1]:.2f}    '
              f'{init[0]:+.3f} / {init[1]:+.3f}', flush=True)
    med = {k: np.median(np.concatenate(v), axis=0) for k, v in pooled.items()}
    keeps = kept_share(med)
    cells = '  '.join(f'{med[k][0]:+.3f} / {med[k][1]:+.3f}' for k in SIZE_FACTORS)
    print(f'{"all frames":28s} {cells}   {keeps[0]:.2f} / {keeps[1]:.2f}')
    if len(inits) >= 3:
        inits, medians = np.array(inits), np.array(medians)
        corr = [np.corrcoef(inits[:, i], medians[:, i])[0, 1] for i in range(2)]
        print(f'init-frame bias vs video median bias (k=1), correlation over {len(inits)} '
              f'videos: w {corr[0]:.2f}, h {corr[1]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
