"""Range (Z) error of the node's maths on seeded simulated approaches, and ~/target coverage.

For each seed: render a simulated approach (``siamsa sim approach`` at 800x600, 10 Hz, 3.0 m to
0.5 m, 80 frames, like the demo clip), track it with the bundled model from the released init
box, compute the node's pinhole position of every box (``siamsa_ros.geometry.position_m``, so
the exact maths of ``~/position``) and run the ``~/target`` filter over them
(``siamsa_core.control.estimator``, the node's defaults; as the node, not on ``lost`` frames,
which restart it). Printed per tracker setting: the
|Z| error as a fraction of the true range (median and p90) from the width alone and from the
area, the X / Y errors, the filtered Z error and the share of frames whose true position lies
in ``~/target``'s 95 % ellipsoid. ``--json`` keeps every figure.

    python scripts/approach_range_report.py --seeds 0-19 --profile default --json out.json
    python scripts/approach_range_report.py --demo     # the demo clip, as JPEG, as in its bag
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def demo_frames():
    """The demo clip's frames as the bag carries them (JPEG-decoded), with their truth."""
    import glob
    import os
    import tempfile
    from types import SimpleNamespace

    import cv2

    from siamsa_core.sim.demo import DEMO_NAME, render_demo_sequence

    root = render_demo_sequence(os.path.join(tempfile.gettempdir(), 'siamsa_demo_clip'))
    boxes = np.loadtxt(os.path.join(root, 'anno', DEMO_NAME + '.txt'), delimiter=',')
    truth = np.loadtxt(os.path.join(root, 'truth', DEMO_NAME + '.csv'), delimiter=',',
                       skiprows=1)
    paths = sorted(glob.glob(os.path.join(root, 'data_seq', DEMO_NAME, '*.jpg')))
    return [SimpleNamespace(image_bgr=cv2.imread(path), box_xywh=box, position_m=row[2:5])
            for path, box, row in zip(paths, boxes, truth)]


def _seeds(text):
    first, _, last = text.partition('-')
    return list(range(int(first), int(last or first) + 1))


def track_sequence(frames, camera, gain, model, rows, object_size_m=(0.30, 0.20),
                   size_source='network'):
    """Track one rendered approach with ``size_rate_gain=gain`` and ``size_source``; append
    per-frame figures."""
    from siamsa_core import SiamSATracker
    from siamsa_core.control import estimator
    from siamsa_core.runs.ope import release_init_box
    from siamsa_core.tracking.backend import model_tracker_config
    from siamsa_ros.geometry import PinholeCamera, position_m

    # The model's recorded settings (as the node applies them), then this report's two.
    tracker = SiamSATracker(model, model_tracker_config(model, size_rate_gain=gain,
                                                        size_source=size_source))
    config = estimator.EstimatorConfig()
    cam = PinholeCamera(camera.fx, camera.fy, camera.cx, camera.cy)
    init = release_init_box(frames[0].box_xywh)
    state = tracker.start(frames[0].image_bgr, init)
    boxes, scores, statuses = [init], [1.0], ['tracking']
    for frame in frames[1:]:
        state, result = tracker.step(state, frame.image_bgr)
        boxes.append(result.box_xywh)
        scores.append(result.score)
        statuses.append(result.status.value)
    filt = None
    for index, (frame, box, score) in enumerate(zip(frames, boxes, scores)):
        true = frame.position_m
        width_only = position_m(box, init, cam, object_width_m=object_size_m[0])
        area = position_m(box, init, cam, object_width_m=object_size_m[0],
                          object_height_m=object_size_m[1])
        rows['z_width'].append(abs(width_only[2] - true[2]) / true[2])
        rows['z_area'].append(abs(area[2] - true[2]) / true[2])
        rows['x'].append(abs(area[0] - true[0]) / true[2])
        rows['y'].append(abs(area[1] - true[1]) / true[2])
        if statuses[index] == 'lost':  # as the node: no ~/target, the filter restarts
            filt = None
            continue
        meas = estimator.measurement(area, box[2:], (cam.fx, cam.fy), score,
                                     round(index * 1e8), config)
        filt, _ = estimator.step(filt, meas, config)
        target = estimator.estimate(filt, config)
        rows['z_target'].append(abs(target.position_m[2] - true[2]) / true[2])
        rows['inside'].append(estimator.mahalanobis_sq(target, true)
                              <= estimator.CHI2_3DOF_95)


def summarise(rows):
    """Median / p90 of each error list and the 95 % coverage share."""
    out = {}
    for name, values in rows.items():
        values = np.asarray(values, np.float64)
        if name == 'inside':
            out['coverage_95'] = float(values.mean())
        else:
            out[f'{name}_median'] = float(np.median(values))
            out[f'{name}_p90'] = float(np.percentile(values, 90))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', default='0-19')
    parser.add_argument('--profile', default='default', choices=('calm', 'default', 'stress'))
    parser.add_argument('--gains', default='0,0.5', help='size_rate_gain values to compare')
    parser.add_argument('--size-sources', default='network',
                        help='TrackerConfig.size_source values to compare (network, flow), '
                        'each with every gain')
    parser.add_argument('--frames', type=int, default=80)
    parser.add_argument('--demo', action='store_true',
                        help='the demo clip (bags/demo_approach) instead of --seeds')
    parser.add_argument('--json')
    args = parser.parse_args(argv)

    import siamsa_core
    from siamsa_core.network.checkpoint import default_checkpoint
    from siamsa_core.runtime import configure_threads
    from siamsa_core.sim.approach import PROFILES, ApproachConfig, render_approach

    configure_threads(1)
    model = siamsa_core.load_model(default_checkpoint('no bundled model'))
    settings = [(float(g), source) for source in args.size_sources.split(',')
                for g in args.gains.split(',')]
    rows = {setting: {k: [] for k in ('z_width', 'z_area', 'x', 'y', 'z_target', 'inside')}
            for setting in settings}
    if args.demo:
        from siamsa_core.sim.demo import DEMO_CONFIG

        frames = demo_frames()
        for gain, source in settings:
            track_sequence(frames, DEMO_CONFIG.camera, gain, model, rows[gain, source],
                           size_source=source)
        args.profile, args.seeds = 'demo clip', '2022'
    for seed in [] if args.demo else _seeds(args.seeds):
        config = ApproachConfig(frames=args.frames, start_range_m=3.0, end_range_m=0.5,
                                disturbances=PROFILES[args.profile], seed=seed)
        frames = list(render_approach(config))
        for gain, source in settings:
            track_sequence(frames, config.camera, gain, model, rows[gain, source],
                           size_source=source)
    report = {'profile': args.profile, 'seeds': args.seeds, 'settings': {}}
    for gain, source in settings:
        figures = summarise(rows[gain, source])
        name = f'size_rate_gain={gain:g}'
        if source != 'network':
            name += f',size_source={source}'
        report['settings'][name] = figures
        pct = {k: 100 * v for k, v in figures.items()}
        print(f'{args.profile} seeds {args.seeds} size_rate_gain {gain:g} size_source {source}: '
              f'Z (width) {pct["z_width_median"]:.1f} / {pct["z_width_p90"]:.1f} %, '
              f'Z (area) {pct["z_area_median"]:.1f} / {pct["z_area_p90"]:.1f} %, '
              f'X {pct["x_median"]:.2f} / {pct["x_p90"]:.2f} %, '
              f'Y {pct["y_median"]:.2f} / {pct["y_p90"]:.2f} %, '
              f'~/target Z {pct["z_target_median"]:.1f} / {pct["z_target_p90"]:.1f} %, '
              f'95 % coverage {pct["coverage_95"]:.1f} % (median / p90 of range)', flush=True)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump(report, handle, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
