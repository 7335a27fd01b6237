#!/usr/bin/env python3
"""The closed-loop simulation without ROS: many seeds fast, for tuning the filter or the law.

``siamsa sim closed-loop`` runs the tracker node and the controller node as processes over DDS
and records everything. This script flies the same simulated vehicle and camera
(``siamsa_core.sim.closed_loop``) through the same maths in one process, with the settings
the simulator gives the node (``siamsa_ros.closed_loop.APPROACH_PARAMS``): the tracker
(``size_rate_gain``, ``size_source``), the node's pinhole position
(``siamsa_ros.geometry.position_m``, the card's size), the ``~/target`` filter
(``siamsa_core.control.estimator``, reset on ``lost``, ``target_scale_bias``) and the reference law
(``siamsa_core.control.controller``). No bag, no plots: per episode and in all the figures of
``siamsa sim closed-loop``, and the share of frames whose true position lies inside the
``~/target`` 95 % ellipsoid. The network runs on torch here (the node: OpenVINO by default), so
single episodes can differ slightly; use it for statistics over many seeds and confirm a
change with ``siamsa sim closed-loop``. About 4 episodes a minute on one core of this CPU.

    python scripts/closed_loop_in_process.py --seeds 100-199 [--profile default] \\
        [--set size_source=network] [--controller lateral_gain=2.0] \\
        [--estimator center_noise_fraction=0.04] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from siamsa_ros.closed_loop import APPROACH_PARAMS, approach_tracker_settings  # noqa: E402

TRACKER_SETTINGS = tuple(f'{name}={json.dumps(value)}'
                         for name, value in approach_tracker_settings().items())
OBJECT_SIZE_M = (APPROACH_PARAMS['object_width_m'], APPROACH_PARAMS['object_height_m'])
SCALE_BIAS = APPROACH_PARAMS['target_scale_bias']


def _config(cls, items, base):
    """``base`` with the ``KEY=JSON`` overrides ``items`` of its fields."""
    from siamsa_core.cli.common import dataclass_overrides

    return dataclasses.replace(base, **dataclass_overrides(cls, items, f'{cls.__name__} field'))


def _bias_key(scale_bias: float) -> str:
    """The key of a ``scale_bias`` in ``target_inside_95_by_bias`` and its summary."""
    return f'{scale_bias:g}'


def fly(config, tracker, estimator_config, controller_config, coverage_biases=()):
    """One episode; returns the figures of ``score_episode`` plus the ``~/target`` coverage.

    ``coverage_biases``: further ``scale_bias`` values whose coverage is counted from the same
    flight (``scale_bias`` only widens the reported covariance; the filter and the commands do
    not depend on it), as ``target_inside_95_by_bias``.
    """
    from siamsa_core.control import controller, estimator
    from siamsa_core.runs.ope import release_init_box
    from siamsa_core.sim.closed_loop import ClosedLoopCamera, Vehicle, score_episode
    from siamsa_ros.geometry import PinholeCamera, position_m

    # The same random streams as siamsa_ros.closed_loop.run_episode.
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 16]))
    vehicle, camera = Vehicle(config, rng), ClosedLoopCamera(config)
    cam = config.camera
    pinhole = PinholeCamera(cam.fx, cam.fy, cam.cx, cam.cy)
    law_state, filt = controller.ControllerState(), None
    times, truth, statuses, target_frames = [], [], [], 0
    frames = []  # per frame: what the tracker said and what the truth was (--series)
    # Coverage of the filter as set (key None) and as each further scale_bias would report it.
    reporting = {None: estimator_config}
    reporting.update({_bias_key(b): dataclasses.replace(estimator_config, scale_bias=b)
                      for b in coverage_biases})
    inside = dict.fromkeys(reporting, 0)
    for index in range(config.frames):
        stamp_ns = round(index * 1e9 / config.rate_hz)
        position = vehicle.position_m.copy()
        image, box = camera.render(index, position)
        score, tracked_box, target = float('nan'), None, None
        if index == 0:
            # As over DDS: the first image reaches the node before its init box, so the node
            # answers it idle and the controller with a zero command.
            init = release_init_box(box)
            state = tracker.start(image, init)
            status = 'idle'
            law_state, command = controller.stop(controller.Mode.IDLE)
        else:
            state, result = tracker.step(state, image)
            status = result.status.value
            score, tracked_box = result.score, list(result.box_xywh)
            if status == 'lost':  # as the nodes: no ~/target, the filter restarts; a stop
                filt = None
                law_state = controller.looming(law_state, controller_config, None, stamp_ns)
                law_state, command = controller.command(law_state, controller_config, None,
                                                        status, None, stamp_ns)
            else:
                measured = position_m(result.box_xywh, init, pinhole,
                                      object_width_m=OBJECT_SIZE_M[0],
                                      object_height_m=OBJECT_SIZE_M[1])
                meas = estimator.measurement(measured, result.box_xywh[2:], (cam.fx, cam.fy),
                                             result.score, stamp_ns, estimator_config)
                filt, _ = estimator.step(filt, meas, estimator_config)
                target = estimator.estimate(filt, estimator_config)
                target_frames += 1
                for key, reported in reporting.items():
                    inside[key] += int(estimator.mahalanobis_sq(
                        estimator.estimate(filt, reported), position) <= estimator.CHI2_3DOF_95)
                # The controller node's looming input: ~/scale's x, sqrt(w h) of the box.
                law_state = controller.looming(law_state, controller_config,
                                               float(np.sqrt(result.box_xywh[2]
                                                             * result.box_xywh[3])), stamp_ns)
                law_state, command = controller.command(
                    law_state, controller_config, target.position_m, status, stamp_ns,
                    stamp_ns, range_sigma_m=float(np.sqrt(target.position_covariance[2, 2])),
                    velocity_mps=target.velocity_mps)
        frames.append({'t_s': index / config.rate_hz, 'true_m': position.tolist(),
                       'true_box_xywh': [float(v) for v in box], 'box_xywh': tracked_box,
                       'score': score, 'status': status, 'mode': command.mode.value,
                       'estimate_m': None if target is None or status == 'lost'
                       else target.position_m.tolist(),
                       'command_mps': [float(v) for v in command.velocity_mps],
                       'ttc_s': law_state.ttc_s})
        times.append(index / config.rate_hz)
        truth.append(position)
        statuses.append(status)
        vehicle.command(index / config.rate_hz, command.velocity_mps)
        vehicle.advance(1.0 / config.rate_hz)
    figures = score_episode(config, times, np.array(truth), statuses,
                            [f['mode'] for f in frames])
    figures['target_frames'], figures['target_inside_95'] = target_frames, inside.pop(None)
    figures['target_inside_95_by_bias'] = inside
    figures['series'] = frames
    return figures


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', default='0-19', help='e.g. 100-199 or 3,5,8')
    parser.add_argument('--profile', default='default', choices=('calm', 'default', 'stress'))
    parser.add_argument('--duration', type=float, default=15.0, help='episode length, s')
    parser.add_argument('--checkpoint', help='default: the bundled model')
    parser.add_argument('--set', dest='tracker_set', action='append', default=[],
                        metavar='KEY=JSON', help='tracker setting (TrackerConfig), on top of '
                        f'{", ".join(TRACKER_SETTINGS)}')
    parser.add_argument('--controller', action='append', default=[], metavar='KEY=JSON',
                        help='ControllerConfig setting (default: the node\'s defaults)')
    parser.add_argument('--estimator', action='append', default=[], metavar='KEY=JSON',
                        help=f'EstimatorConfig setting (default: scale_bias {SCALE_BIAS}, '
                        'the rest its defaults)')
    parser.add_argument('--coverage-bias', default='', metavar='B1,B2,...',
                        help='also report the coverage that these scale_bias values would give '
                        'on the same flights (e.g. 0,0.02,0.05)')
    parser.add_argument('--json', help='write the summary and every episode here')
    parser.add_argument('--series', help='write every episode\'s per-frame record here (JSON)')
    args = parser.parse_args(argv)

    import siamsa_core
    from siamsa_core.cli.common import tracker_config
    from siamsa_core.control.controller import ControllerConfig
    from siamsa_core.control.estimator import EstimatorConfig
    from siamsa_core.network.checkpoint import default_checkpoint
    from siamsa_core.runtime import configure_threads
    from siamsa_core.sim.closed_loop import ClosedLoopConfig, summarise
    from siamsa_ros.closed_loop import parse_seeds

    configure_threads(1)
    model = siamsa_core.load_model(args.checkpoint or default_checkpoint('no bundled model'))
    tracking = tracker_config(model, list(TRACKER_SETTINGS) + args.tracker_set)
    estimating = _config(EstimatorConfig, args.estimator, EstimatorConfig(scale_bias=SCALE_BIAS))
    law = _config(ControllerConfig, args.controller, ControllerConfig())
    biases = [float(b) for b in args.coverage_bias.split(',') if b]
    episodes, series = [], []
    for seed in parse_seeds(args.seeds):
        config = ClosedLoopConfig(profile=args.profile, seed=seed, duration_s=args.duration)
        figures = fly(config, siamsa_core.SiamSATracker(model, tracking), estimating, law, biases)
        series.append({'seed': seed, 'frames': figures.pop('series')})
        episodes.append(figures)
        print(f'seed {seed:3d}: {"success" if figures["success"] else "FAILURE"}  final range '
              f'error {100 * figures["final_range_error_m"]:+.1f} cm  lateral '
              f'{100 * figures["final_lateral_m"]:.1f} cm  min range '
              f'{figures["min_range_m"]:.3f} m  losses {figures["tracking_losses"]}  '
              f'reacquired {figures["reacquisitions"]}  blind '
              f'{figures["time_without_estimate_s"]:.1f} s  ttc guard '
              f'{figures["ttc_guard_triggers"]}  back-offs {figures["backoffs"]}', flush=True)
    summary = summarise(episodes)
    frames = sum(e['target_frames'] for e in episodes)
    summary['target_coverage_95'] = (sum(e['target_inside_95'] for e in episodes) / frames
                                     if frames else None)
    summary['target_coverage_95_by_bias'] = {
        key: sum(e['target_inside_95_by_bias'][key] for e in episodes) / frames
        for key in map(_bias_key, biases)} if frames else {}
    summary.update({'profile': args.profile, 'seeds': args.seeds, 'in_process': True,
                    'tracker_set': args.tracker_set, 'controller': args.controller,
                    'estimator': args.estimator})
    coverage = summary['target_coverage_95']
    print(f'{args.profile}, in process: success {100 * summary["success_rate"]:.0f} % of '
          f'{len(episodes)} episodes ({summary["contacts"]} contacts); final range error '
          f'median {100 * summary["final_range_error_median_m"]:.1f} cm, lateral median '
          f'{100 * summary["final_lateral_median_m"]:.1f} cm; tracking losses '
          f'{summary["tracking_losses"]}; ~/target 95 % ellipsoid coverage '
          f'{100 * coverage if coverage is not None else float("nan"):.1f} %; min range '
          f'{summary["min_range_m"]:.3f} m; re-acquisitions {summary["reacquisitions"]}; '
          f'time without a valid estimate {summary["time_without_estimate_s"]:.1f} s (max '
          f'{summary["time_without_estimate_max_s"]:.1f} s per episode); ttc guard triggers '
          f'{summary["ttc_guard_triggers"]}; back-offs {summary["backoffs"]}')
    for bias, share in summary['target_coverage_95_by_bias'].items():
        print(f'  with scale_bias {bias}: coverage {100 * share:.1f} %')
    if args.series:
        with open(args.series, 'w', encoding='utf-8') as handle:
            json.dump({'episodes': series}, handle)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump(dict(summary, per_episode=episodes), handle, indent=2)
    return 0


if __name__ == '__main__':
    from siamsa_core.errors import ConfigError

    try:
        sys.exit(main())
    except ConfigError as exc:
        sys.exit(f'error: {exc}')
