#!/usr/bin/env python3
"""Click-to-track proposals measured: IoU of the proposed box on every first frame, and OPE
success AUC started from a click against started from the true box.

The click is the truth box's centre plus seeded Gaussian noise (``--noise-px``, default 2 px
per axis, kept inside the box): what an operator pointing at the target does. The "first
frame" of a sequence is its first frame with a finite truth box of at least 1 px.

    .venv/bin/python scripts/click_proposal_report.py            # the figures (all splits)
    .venv/bin/python scripts/click_proposal_report.py --tune     # the settings compared
        [--root ../shared/datasets] [--seed 0] [--noise-px 2] [--auc-splits val,train]

``--tune`` compares the candidate settings of :data:`CANDIDATES` on ``train`` and
``train_extra`` only (median IoU over their first frames) and never reads ``val``; the
defaults of :class:`~siamsa_core.tracking.proposal.ProposalConfig` are the setting chosen
that way. The proposals and the tracking use the bundled model's graphs on OpenVINO fp32 (the
node's default). The report gives the IoU per split and over all first frames, and the AUC on
the ``--auc-splits``.
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from siamsa_core.datasets import UAMTDataset, read_image_bgr  # noqa: E402
from siamsa_core.evaluation.metrics import overlap_ratio  # noqa: E402
from siamsa_core.tracking.proposal import ProposalConfig, propose_box  # noqa: E402

SPLITS = ('val', 'train', 'train_extra')
TUNE_SPLITS = ('train', 'train_extra')
# The grid --tune compares (chosen on TUNE_SPLITS only).
GRID = {'start_frac': (0.06, 0.1, 0.16), 'gain': (1.0, 1.5, 2.0), 'iterations': (2, 3, 4),
        'refine': ('none', 'grabcut')}
CANDIDATES = [dict(zip(GRID, values)) for values in itertools.product(*GRID.values())]


def cpu_name() -> str:
    """The CPU's model name (lscpu), for every timing."""
    try:
        out = subprocess.run(['lscpu'], capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            if line.startswith('Model name'):
                return line.split(':', 1)[1].strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return platform.processor() or 'unknown CPU'


def first_frames(root: str, split: str, seed: int, noise_px: float):
    """``[(split, video, frame_index, image, truth_xywh, click_xy)]`` for every sequence."""
    dataset = UAMTDataset(os.path.join(root, split))
    rng = np.random.default_rng([seed, SPLITS.index(split)])
    items = []
    for name in dataset.video_names:
        video = dataset.video(name)
        truth = np.asarray(video.gt_xywh, float)
        usable = np.all(np.isfinite(truth), axis=1) & (truth[:, 2] >= 1) & (truth[:, 3] >= 1)
        index = int(np.argmax(usable))
        x, y, w, h = truth[index]
        noise = rng.normal(0.0, noise_px, 2)
        click = (float(np.clip(x + w / 2 + noise[0], x, x + w - 1e-3)),
                 float(np.clip(y + h / 2 + noise[1], y, y + h - 1e-3)))
        items.append((split, name, index, read_image_bgr(video.frame_paths[index]),
                      truth[index], click))
    return items


def bundled_tracker(threads: int):
    """A tracker on the bundled model's graphs (OpenVINO fp32), as the node runs by default."""
    import siamsa_core
    from siamsa_core.deploy.builder import build_backend

    backend = build_backend(None, 'openvino', 'fp32', onnx_dir=os.path.join(
        'siamsa_core', 'weights', 'default_onnx'), num_threads=threads)
    return siamsa_core.SiamSATracker(backend)


def ious(items, tracker, config: ProposalConfig) -> np.ndarray:
    """IoU ``(N,)`` of the proposal with the truth on each item."""
    out = []
    for _, _, _, image, truth, click in items:
        box = np.asarray([propose_box(image, click, tracker, config)])
        out.append(float(overlap_ratio(box, truth[None])[0]))
    return np.asarray(out)


def tune(root: str, seed: int, noise_px: float, tracker) -> None:
    """Print the median IoU of every candidate setting on train + train_extra."""
    items = [i for split in TUNE_SPLITS for i in first_frames(root, split, seed, noise_px)]
    print(f'{len(CANDIDATES)} candidate settings on {len(items)} first frames of '
          f'{" + ".join(TUNE_SPLITS)} (val not read)')
    results = []
    for changes in CANDIDATES:
        values = ious(items, tracker, ProposalConfig().replace(**changes))
        results.append((float(np.median(values)), float(np.mean(values)), changes))
        print(f'median {results[-1][0]:.3f}  mean {results[-1][1]:.3f}  {changes}', flush=True)
    best = max(results, key=lambda r: (r[0], r[1]))
    print(f'best: median {best[0]:.3f} mean {best[1]:.3f} {best[2]}')


def ope_auc(tracker, video, init_box) -> float:
    """Success AUC (release mode) of one OPE run started from ``init_box`` on frame 0."""
    from siamsa_core.evaluation import evaluate_video

    boxes = [list(init_box)]
    for number, image in enumerate(video.frames()):
        if number == 0:
            tracker.init(image, init_box)
            continue
        boxes.append(list(tracker.update(image).box_xywh))
    return float(evaluate_video(video.gt_xywh, np.asarray(boxes), mode='release')['auc'])


def auc_report(root: str, split: str, items, config: ProposalConfig, tracker) -> None:
    """Print OPE AUC per video and the mean, from the true box and from the click's box."""
    import siamsa_core
    from siamsa_core.runs.ope import release_init_box

    backend = tracker.backend
    dataset = UAMTDataset(os.path.join(root, split))
    from_box, from_click = [], []
    for _, name, index, image, truth, click in items:
        if index != 0:
            print(f'  {name}: frame 0 has no truth box; OPE skipped')
            continue
        video = dataset.video(name)
        proposal = propose_box(image, click, tracker, config)
        from_box.append(ope_auc(siamsa_core.SiamSATracker(backend), video,
                                release_init_box(truth)))
        from_click.append(ope_auc(siamsa_core.SiamSATracker(backend), video, proposal))
        print(f'  {name:32s} AUC from box {from_box[-1]:.3f}  from click '
              f'{from_click[-1]:.3f}', flush=True)
    gap = np.mean(from_box) - np.mean(from_click)
    print(f'{split}: mean AUC from the true box {np.mean(from_box):.3f}, from a click '
          f'{np.mean(from_click):.3f} ({len(from_box)} videos; gap {gap:+.3f}, target <= 0.03)')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--root', default=os.path.join('..', 'shared', 'datasets'))
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--noise-px', type=float, default=2.0)
    parser.add_argument('--tune', action='store_true')
    parser.add_argument('--auc-splits', default='val')
    parser.add_argument('--threads', type=int, default=1)
    args = parser.parse_args()
    tracker = bundled_tracker(args.threads)
    if args.tune:
        tune(args.root, args.seed, args.noise_px, tracker)
        return 0
    config = ProposalConfig()
    print(f'proposal settings: {config}')
    print(f'click = truth centre + N(0, {args.noise_px} px) per axis (seed {args.seed})')
    all_values, per_split = [], {}
    for split in SPLITS:
        items = first_frames(args.root, split, args.seed, args.noise_px)
        per_split[split] = items
        start = time.perf_counter()
        values = ious(items, tracker, config)
        ms = (time.perf_counter() - start) * 1e3 / len(items)
        all_values.append(values)
        print(f'{split:12s} {len(values):3d} first frames: IoU median {np.median(values):.3f} '
              f'mean {values.mean():.3f}, >= 0.5 in {np.mean(values >= 0.5):.0%} '
              f'({ms:.0f} ms a proposal on {cpu_name()}, 1 thread)')
    values = np.concatenate(all_values)
    print(f'all          {len(values):3d} first frames: IoU median {np.median(values):.3f} '
          f'mean {values.mean():.3f} (target median >= 0.6)')
    for split in filter(None, args.auc_splits.split(',')):
        auc_report(args.root, split, per_split[split], config, tracker)
    return 0


if __name__ == '__main__':
    sys.exit(main())
