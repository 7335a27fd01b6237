"""Scoring ``~/target`` (the filtered target state) against a bag's 3-D truth.

Per frame matched by image stamp: the absolute X / Y / Z errors of the filtered position, and
whether the true position lies inside the estimate's 95 % ellipsoid (squared Mahalanobis
distance of the truth under the pose covariance below the chi-square 3-dof quantile 7.81). A
consistent covariance puts about 95 % of the frames inside.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import numpy as np

from siamsa_core.control.estimator import CHI2_3DOF_95


def odometry_position(msg: Any) -> Tuple[np.ndarray, np.ndarray]:
    """``(position (3,), position covariance (3, 3))`` of a ``nav_msgs/Odometry``."""
    p = msg.pose.pose.position
    covariance = np.asarray(msg.pose.covariance, np.float64).reshape(6, 6)[:3, :3]
    return np.array([p.x, p.y, p.z]), covariance


def coverage_flags(estimates: np.ndarray, covariances: np.ndarray,
                   truth: np.ndarray) -> np.ndarray:
    """Per frame, whether ``truth (n, 3)`` lies in the 95 % ellipsoid of the estimates."""
    flags = []
    for mean, covariance, true in zip(estimates, covariances, truth):
        error = true - mean
        flags.append(float(error @ np.linalg.solve(covariance, error)) <= CHI2_3DOF_95)
    return np.array(flags, bool)


def target_errors(truth_bag: str, recorded: str, node_name: str = 'siamsa_tracker'
                  ) -> Optional[dict]:
    """Errors and 95 % coverage of the recorded ``~/target``; None without truth or target."""
    from siamsa_ros.bag import GROUND_TRUTH_POSITION_TOPIC, deserialize, output_topic, read_bag
    from siamsa_ros.bag.score import _points_by_stamp
    from siamsa_ros.conversions import stamp_to_ns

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
