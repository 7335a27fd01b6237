#!/usr/bin/env python3
"""Drift of ``size_source='flow'``'s scale over simulated approaches, per motion model.

The closed-loop simulator's camera (``siamsa_core.sim.closed_loop.ClosedLoopCamera``, seed
``S``, its photo card, turning, lights, noise and motion blur) flies straight from 2.5 to
0.5 m in 80 frames and holds there for 9 more, 5 cm right of and 3 cm above the axis. Along
the truth boxes (no tracker: the box and its motion are exact) the flow's scale change of each
frame pair is summed in ``ln`` against the true range ratio; at the end the card has turned and
turned back, so the sum is the flow's drift alone. Printed per seed and model, then the median
and largest ``|drift|`` per model; ``--without-centroid`` adds each model without
``FlowScaleConfig.window_centroid``.

    python scripts/flow_scale_drift.py --seeds 0-5,101-103,115,124,127 \\
        [--motion-models similarity,affine] [--without-centroid]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

START_M, END_M, APPROACH_FRAMES, HOLD_FRAMES = 2.5, 0.5, 80, 9
OFFSET_M = (0.05, -0.03)


def summed_log_error(seed: int, config) -> float:
    """``sum ln(flow scale / true range ratio)`` over the approach of seed ``seed`` with the
    ``FlowScaleConfig`` ``config`` (frames the flow gives no measurement for add nothing)."""
    from siamsa_core.sim.closed_loop import ClosedLoopCamera, ClosedLoopConfig
    from siamsa_core.tracking.flow_scale import measure_scale, to_gray

    camera = ClosedLoopCamera(ClosedLoopConfig(profile='default', seed=seed))
    previous, total = None, 0.0
    for index in range(APPROACH_FRAMES + HOLD_FRAMES + 1):
        z_m = START_M - (START_M - END_M) * min(1.0, index / APPROACH_FRAMES)
        image, box = camera.render(index, np.array([*OFFSET_M, z_m]))
        gray = to_gray(image)
        if previous is not None:
            prev_gray, prev_box, prev_z_m = previous
            shift = (box[:2] + box[2:] / 2) - (prev_box[:2] + prev_box[2:] / 2)
            measured = measure_scale(prev_gray, gray, prev_box, shift, config)
            if measured is not None:
                total += float(np.log(measured.scale / (prev_z_m / z_m)))
        previous = gray, box, z_m
    return total


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', default='0-5,101-103,115,124,127',
                        help='e.g. 0-5,124 (ranges and single seeds)')
    parser.add_argument('--motion-models', default='similarity,affine')
    parser.add_argument('--without-centroid', action='store_true',
                        help='also run each model with window_centroid=False')
    args = parser.parse_args(argv)

    import cv2

    from siamsa_core.tracking.flow_scale import FlowScaleConfig
    from siamsa_ros.closed_loop import parse_seeds

    cv2.setNumThreads(1)
    seeds = parse_seeds(args.seeds)
    configs = {}
    for model in (m for m in args.motion_models.split(',') if m):
        configs[model] = FlowScaleConfig(motion_model=model)
        if args.without_centroid:
            configs[f'{model} without centroid'] = FlowScaleConfig(motion_model=model,
                                                                   window_centroid=False)
    drifts = {name: [] for name in configs}
    for seed in seeds:
        row = []
        for name, config in configs.items():
            drifts[name].append(summed_log_error(seed, config))
            row.append(f'{name} {100 * drifts[name][-1]:+.1f} %')
        print(f'seed {seed:3d}: ' + ', '.join(row), flush=True)
    for model, values in drifts.items():
        magnitude = 100 * np.abs(values)
        print(f'{model}: |drift| median {np.median(magnitude):.1f} %, max '
              f'{magnitude.max():.1f} % over {len(values)} seeds (ln scale, in %)')
    return 0


if __name__ == '__main__':
    from siamsa_core.errors import SiamSAError

    try:
        sys.exit(main())
    except SiamSAError as exc:
        sys.exit(f'error: {exc}')
