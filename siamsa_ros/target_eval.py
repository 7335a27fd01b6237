"""Scoring ``~/target`` (the filtered target state) against a bag's 3-D truth.

Per frame matched by image stamp: the absolute X / Y / Z errors of the filtered position, and
whether the true position lies inside the estimate's 95 % ellipsoid (squared Mahalanobis
distance of the truth under the pose covariance below the chi-square 3-dof quantile 7.81). A
consistent covariance puts about 95 % of the frames inside. Pure numpy on messages already read:
``siamsa_ros.bag.score.target_errors`` reads the bags.
"""

from __future__ import annotations

from typing import Any, Tuple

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
