#!/usr/bin/env python3
"""Does the tracker know when the target is not there? Long-term figures before / after.

Runs the bundled model over sequences with absent or hidden frames, once with the status rule
alone (``before``: the release's score rule) and once with the jump cues and re-acquisition
(``after``: ``--after`` settings, default the closed-loop simulator's), and reports per group
(``siamsa_core.evaluation.longterm``):

* VOT long-term tracking precision / recall / F-score (max over the confidence threshold),
  with the confidence ``score`` and ``-inf`` on ``lost`` frames;
* ``lost`` recall / precision on the frames where the target cannot be seen (real: the
  truth is NaN; simulated: fully occluded or out of view, ``visible_fraction == 0``).

Real: UAV123@10fps car14 and person12_2 (train) and group3_2 (val), the three sequences of
``../shared/datasets`` with absent frames, tracked with the model's own settings. Simulated:
open-loop stress approaches (``siamsa_core.sim.approach``, the stress profile, which includes
out-of-view drift) with a full occlusion of ``--full-occlusion`` frames, tracked with the
closed loop's tracker settings.

    python scripts/longterm_report.py [--sim-seeds 300-309] [--json out.json]
    python scripts/longterm_report.py --cost [--backend openvino|onnx|torch]   # the search's cost
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from siamsa_ros.closed_loop import APPROACH_PARAMS, approach_tracker_settings  # noqa: E402

DATASETS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), '..',
                        'shared', 'datasets')
REAL = (('train', 'UAV123_10fps_car14'), ('train', 'UAV123_10fps_person12_2'),
        ('val', 'UAV123_10fps_group3_2'))
# "after": the closed loop's tracker settings beyond the approach's size settings
# (siamsa_ros.closed_loop.APPROACH_PARAMS: the jump and appearance cues, re-acquisition).
CUES = tuple(name for name in approach_tracker_settings()
             if name not in ('size_rate_gain', 'size_source'))


def track(tracker, frames, gt_xywh):
    """``(boxes (n, 4), scores (n,), statuses)``; frame 0 is the init (score 1, tracking)."""
    from siamsa_core.runs.ope import release_init_box

    boxes, scores, statuses = [], [], []
    state = None
    for index, image in enumerate(frames):
        if index == 0:
            init = release_init_box(gt_xywh[0])
            state = tracker.start(image, init)
            boxes.append(list(init))
            scores.append(1.0)
            statuses.append('tracking')
            continue
        state, result = tracker.step(state, image)
        boxes.append(list(result.box_xywh))
        scores.append(result.score)
        statuses.append(result.status.value)
    return np.array(boxes, np.float64), np.array(scores, np.float64), statuses


def figures(gt, boxes, scores, statuses, hidden, covered=None):
    """The long-term figures of one group (sequences concatenated).

    ``covered`` (simulated only): each frame's ``SimFrame.occluded_fraction``; the visible
    frames said ``lost`` are then also counted by how much of the target the partial occluder
    covered (``lost_visible_by_cover``: at least half / less / none). The figures themselves
    count every frame that is not hidden as visible, as VOT long-term does.
    """
    from siamsa_core.evaluation.longterm import absence_detection, longterm_curves

    lost = np.array([s == 'lost' for s in statuses])
    confidence = np.where(lost | ~np.isfinite(scores), -np.inf, scores)
    curves = longterm_curves(gt, boxes, confidence)
    absence = absence_detection(gt, lost, hidden)
    result = {'frames': len(gt), 'hidden_frames': absence['hidden_frames'],
              'f_max': curves['f_max'], 'precision_at_f_max': curves['precision_at_f_max'],
              'recall_at_f_max': curves['recall_at_f_max'],
              'lost_frames': absence['lost_frames'], 'lost_recall': absence['recall'],
              'lost_precision': absence['precision'],
              'reacquired': int(sum(s == 'reacquired' for s in statuses))}
    if covered is not None:
        wrong = lost & ~np.asarray(hidden, bool)
        covered = np.asarray(covered, np.float64)
        result['lost_visible_by_cover'] = {
            'half_or_more': int(np.sum(wrong & (covered >= 0.5))),
            'less_than_half': int(np.sum(wrong & (covered > 0) & (covered < 0.5))),
            'none': int(np.sum(wrong & (covered <= 0)))}
    return result


def reacquire_cost(backend: str, steps: int) -> int:
    """The wide search's cost: a tracked step against a lost step (re-acquisition on).

    Times ``steps`` steps each on one closed-loop frame (800x600, the card at 2 m): a normal
    step, a lost step whose searches find nothing (two network steps: around the loss and one
    grid window), a lost step with a candidate (four: the scale test's two more) and one with a
    candidate that grew while lost (the growth's searches more), with the node's settings of
    the closed loop and ``backend``, one thread. Prints p50 / p90 in ms and the number of grid
    windows for the init box.
    """
    import dataclasses
    import time

    from siamsa_core.runs.ope import release_init_box
    from siamsa_core.runtime import configure_threads
    from siamsa_core.sim.closed_loop import ClosedLoopCamera, ClosedLoopConfig
    from siamsa_ros.closed_loop import APPROACH_PARAMS
    from siamsa_ros.params import build_tracker, settings_with

    configure_threads(1)
    names = ('size_rate_gain', 'size_source') + CUES
    tracker, description = build_tracker(settings_with(
        backend=backend, threads=1, **{n: APPROACH_PARAMS[n] for n in names}))
    print(description.splitlines()[0])
    camera = ClosedLoopCamera(ClosedLoopConfig(profile='default', seed=0))
    position = np.array([0.0, 0.0, 2.0])
    first, box = camera.render(0, position)
    second, _ = camera.render(1, position)
    state = tracker.start(first, release_init_box(box))

    def timed(start):
        times = []
        for _ in range(steps):
            begin = time.perf_counter()
            tracker.step(start, second)
            times.append(1e3 * (time.perf_counter() - begin))
        return [float(v) for v in np.percentile(times, [50, 90])]

    here = tracker._start_search(state, state)  # lost at the card: a search state
    nowhere = dataclasses.replace(here, lost_center_xy=np.array([50.0, 50.0]),
                                  center_xy=np.array([50.0, 50.0]))
    # Lost when the card was e^0.35 smaller (it grew while hidden): the candidate regresses
    # larger, and the search grows towards it (reacquire_growth_rounds times in the frame).
    small = here.lost_size_wh * np.exp(-0.35)
    growing = dataclasses.replace(here, size_wh=small.copy(), lost_size_wh=small.copy(),
                                  lost_scale0=float(np.sqrt(small[0] * small[1])))
    print(json.dumps({'tracked_step_ms_p50_p90': timed(state),
                      'lost_step_no_candidate_ms_p50_p90': timed(nowhere),
                      'lost_step_with_candidate_ms_p50_p90': timed(here),
                      'lost_step_growing_candidate_ms_p50_p90': timed(growing),
                      'grid_windows_800x600': len(tracker.search_windows(state.size_wh,
                                                                         (800, 600)))}))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sim-seeds', default='300-309')
    parser.add_argument('--frames', type=int, default=100, help='frames per simulated approach')
    parser.add_argument('--full-occlusion', type=int, default=12,
                        help='frames of the full occlusion of each simulated approach')
    parser.add_argument('--after', action='append', default=None, metavar='KEY=JSON',
                        help='tracker settings of "after" (default: the closed loop\'s '
                        f'{", ".join(CUES)})')
    parser.add_argument('--skip-real', action='store_true')
    parser.add_argument('--json', help='write the figures here')
    parser.add_argument('--cost', action='store_true',
                        help='only time the wide search: a tracked against a lost step')
    parser.add_argument('--backend', default='auto', help='--cost: the inference backend')
    parser.add_argument('--steps', type=int, default=30, help='--cost: steps timed per case')
    args = parser.parse_args(argv)
    if args.cost:
        return reacquire_cost(args.backend, args.steps)

    import siamsa_core
    from siamsa_core.cli.common import tracker_config
    from siamsa_core.datasets import open_dataset
    from siamsa_core.network.checkpoint import default_checkpoint
    from siamsa_core.runtime import configure_threads
    from siamsa_core.sim.approach import PROFILES, ApproachConfig, render_approach
    from siamsa_ros.closed_loop import parse_seeds

    configure_threads(1)
    model = siamsa_core.load_model(default_checkpoint('no bundled model'))
    after = args.after if args.after is not None else [
        f'{name}={json.dumps(APPROACH_PARAMS[name])}' for name in CUES]
    approach = [f'{name}={json.dumps(APPROACH_PARAMS[name])}'
                for name in ('size_rate_gain', 'size_source')]
    groups = {}
    if not args.skip_real:
        videos = []
        for split, name in REAL:
            video = open_dataset(os.path.join(DATASETS, split), [name]).video(name)
            videos.append((name, list(video.frames()), video.gt_xywh, None, None))
        groups['real'] = (videos, [])
    sims = []
    for seed in parse_seeds(args.sim_seeds):
        config = ApproachConfig(frames=args.frames, start_range_m=3.0, end_range_m=0.5,
                                disturbances=PROFILES['stress'], seed=seed,
                                full_occlusion_frames=args.full_occlusion)
        frames = list(render_approach(config))
        gt = np.array([f.box_xywh for f in frames])
        hidden = np.array([f.visible_fraction <= 0 for f in frames])
        covered = np.array([f.occluded_fraction for f in frames])
        sims.append((f'sim{seed}', [f.image_bgr for f in frames], gt, hidden, covered))
    groups['simulated'] = (sims, approach)
    report = {}
    for group, (videos, base) in groups.items():
        for label, settings in (('before', base), ('after', base + after)):
            config = tracker_config(model, list(settings))
            gts, boxes, scores, statuses, hiddens, covers = [], [], [], [], [], []
            for name, frames, gt, hidden, covered in videos:
                b, s, st = track(siamsa_core.SiamSATracker(model, config), frames, gt)
                gts.append(gt)
                boxes.append(b)
                scores.append(s)
                statuses += st
                hiddens.append(~np.all(np.isfinite(gt), axis=1) if hidden is None else hidden)
                covers.append(covered)
                one = figures(gt, b, s, st, hiddens[-1], covered)
                print(f'{group:9s} {label:6s} {name:26s} F {one["f_max"]:.3f}  lost recall '
                      f'{one["lost_recall"]}  precision {one["lost_precision"]}  reacquired '
                      f'{one["reacquired"]}', flush=True)
            pooled = figures(np.concatenate(gts), np.concatenate(boxes),
                             np.concatenate(scores), statuses, np.concatenate(hiddens),
                             None if covers[0] is None else np.concatenate(covers))
            report[f'{group}/{label}'] = dict(pooled, settings=list(settings))
            print(f'{group} {label}: {json.dumps(pooled)}', flush=True)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump(report, handle, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
