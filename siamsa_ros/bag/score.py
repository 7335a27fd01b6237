"""Scoring a recorded replay: OPE metrics of the boxes, X / Y / Z and scale errors."""

from __future__ import annotations

import math
from typing import Dict, Optional, Tuple

import numpy as np

from siamsa_core.evaluation import evaluate_video
from siamsa_ros.bag.io import (DEFAULT_NODE, GROUND_TRUTH_POSITION_TOPIC, GROUND_TRUTH_TOPIC,
                               BagError, deserialize, output_topic, polygon_box, read_bag)
from siamsa_ros.conversions import stamp_to_ns
from siamsa_ros.target_eval import coverage_flags, odometry_position


def recorded_boxes(path: str, node_name: str = DEFAULT_NODE
                   ) -> Tuple[Dict[int, Tuple[float, ...]], Dict[int, Tuple[float, ...]]]:
    """``(predicted, ground_truth)`` boxes ``(x, y, w, h)`` by image stamp from a bag."""
    messages = read_bag(path, [output_topic('bbox', node_name), GROUND_TRUTH_TOPIC])
    predicted, truth = {}, {}
    for message in messages:
        msg = deserialize(message)
        target = predicted if message.topic == output_topic('bbox', node_name) else truth
        target[stamp_to_ns(msg.header.stamp)] = polygon_box(msg)
    return predicted, truth


def evaluate(recorded: str, gt_bag: Optional[str] = None, node_name: str = DEFAULT_NODE,
             allow_missing: bool = False) -> dict:
    """Score a recorded replay against the ground truth with the project's OPE metrics.

    The ground truth comes from ``gt_bag`` or else from the recorded bag itself (a replay
    ``--record`` copies it). Boxes are matched by image stamp; every ground-truth frame needs a
    box unless ``allow_missing`` (a missing box then counts as NaN, no overlap).
    """
    predicted, truth = recorded_boxes(recorded, node_name)
    if gt_bag:
        truth = recorded_boxes(gt_bag, node_name)[1]
    if not truth:
        raise BagError(f'no ground truth ({GROUND_TRUTH_TOPIC}) in '
                       f'{gt_bag or recorded}')
    if not predicted:
        raise BagError(f'no recorded boxes ({output_topic("bbox", node_name)}) in {recorded}')
    stamps = sorted(truth)
    missing = [s for s in stamps if s not in predicted]
    if missing and not allow_missing:
        raise BagError(f'{len(missing)} of {len(stamps)} ground-truth frames have no recorded '
                       f'box (first stamps: {missing[:5]}); pass --allow-missing to score them '
                       'as failures')
    gt = np.array([truth[s] for s in stamps], np.float64)
    pred = np.array([predicted.get(s, (math.nan,) * 4) for s in stamps], np.float64)
    scores = dict(evaluate_video(gt, pred, mode='release'))
    scores.update({'frames': len(stamps), 'missing': len(missing)})
    positions = position_errors(gt_bag or recorded, recorded, node_name)
    if positions is not None:
        scores['position'] = positions['summary']
        target = target_errors(gt_bag or recorded, recorded, node_name)
        if target is not None:
            scores['target'] = target['summary']
    return scores


def _points_by_stamp(path: str, topic: str) -> Dict[int, Tuple[float, float, float]]:
    out = {}
    for message in read_bag(path, [topic]):
        msg = deserialize(message)
        out[stamp_to_ns(msg.header.stamp)] = (msg.point.x, msg.point.y, msg.point.z)
    return out


def position_errors(truth_bag: str, recorded: str, node_name: str = DEFAULT_NODE
                    ) -> Optional[dict]:
    """Errors of the node's X / Y / Z and scale against ``/ground_truth/position``.

    Frames are matched by image stamp; frames without a recorded position are left out. The
    true scale is ``Z0 / Z`` (the apparent size of a fronto-parallel object grows as 1 / Z), the
    estimated one the node's ``~/scale`` ``x``. Returns None when the bag has no 3-D truth.
    Errors are absolute, in m, and relative to the true range ``|e| / Z``.
    """
    truth = _points_by_stamp(truth_bag, GROUND_TRUTH_POSITION_TOPIC)
    if not truth:
        return None
    estimate = _points_by_stamp(recorded, output_topic('position', node_name))
    scale = {}
    for message in read_bag(recorded, [output_topic('scale', node_name)]):
        msg = deserialize(message)
        scale[stamp_to_ns(msg.header.stamp)] = msg.vector.x
    stamps = sorted(truth)
    z0 = truth[stamps[0]][2]
    matched = [s for s in stamps if s in estimate]
    true = np.array([truth[s] for s in matched], np.float64).reshape(-1, 3)
    est = np.array([estimate[s] for s in matched], np.float64).reshape(-1, 3)
    series = {'t_s': [(s - stamps[0]) / 1e9 for s in matched],
              'true_m': true.tolist(), 'estimate_m': est.tolist(),
              'true_scale': [z0 / t[2] for t in true],
              'estimate_scale': [scale.get(s, math.nan) for s in matched]}
    summary = {'frames': len(stamps), 'frames_with_position': len(matched)}
    if matched:
        error = np.abs(est - true)
        relative = error / true[:, 2:3]
        for axis, name in enumerate('xyz'):
            summary[f'{name}_median_m'] = float(np.median(error[:, axis]))
            summary[f'{name}_p90_m'] = float(np.percentile(error[:, axis], 90))
            summary[f'{name}_median_fraction_of_range'] = float(np.median(relative[:, axis]))
            summary[f'{name}_p90_fraction_of_range'] = float(np.percentile(relative[:, axis], 90))
        scale_error = np.abs(np.array(series['estimate_scale']) - np.array(series['true_scale']))
        summary['scale_median_error'] = float(np.nanmedian(scale_error))
        summary['scale_p90_error'] = float(np.nanpercentile(scale_error, 90))
    return {'summary': summary, 'series': series}


def target_errors(truth_bag: str, recorded: str, node_name: str = 'siamsa_tracker'
                  ) -> Optional[dict]:
    """Errors and 95 % coverage of the recorded ``~/target``; None without truth or target."""
    truth = _points_by_stamp(truth_bag, GROUND_TRUTH_POSITION_TOPIC)
    targets: Dict[int, Tuple[np.ndarray, np.ndarray]] = {}
    for message in read_bag(recorded, [output_topic('target', node_name)]):
        msg = deserialize(message)
        targets[stamp_to_ns(msg.header.stamp)] = odometry_position(msg)
    matched = [s for s in sorted(truth) if s in targets]
    if not truth or not matched:
        return None
    true = np.array([truth[s] for s in matched], np.float64)
    est = np.array([targets[s][0] for s in matched])
    cov = np.array([targets[s][1] for s in matched])
    error = np.abs(est - true)
    relative = error / true[:, 2:3]
    summary = {'frames_with_target': len(matched),
               'coverage_95': float(coverage_flags(est, cov, true).mean())}
    for axis, name in enumerate('xyz'):
        summary[f'{name}_median_m'] = float(np.median(error[:, axis]))
        summary[f'{name}_p90_m'] = float(np.percentile(error[:, axis], 90))
        summary[f'{name}_median_fraction_of_range'] = float(np.median(relative[:, axis]))
        summary[f'{name}_p90_fraction_of_range'] = float(np.percentile(relative[:, axis], 90))
    return {'summary': summary, 'stamps': matched, 'estimate_m': est, 'true_m': true}
