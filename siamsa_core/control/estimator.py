"""Target-state estimator: a constant-velocity Kalman filter on X, Y and log range (numpy).

State ``x = (X, Y, rho, vX, vY, vrho)`` in the camera optical frame (REP 103: x right, y down,
z forward): ``X, Y`` in m, ``rho = ln Z`` with ``Z`` the range along the optical axis in m,
velocities in m/s and 1/s. Log range makes the range noise relative (a box of ``w`` px gives
``Z`` to a fixed fraction, not a fixed number of metres) and keeps ``Z`` positive; a steady
approach at constant speed is nearly linear in it over a few frames.

A measurement is the pinhole position of one tracker box, ``(X, Y, ln Z)``, with noise from
the box: the centre to ``center_noise_px + center_noise_fraction * sqrt(w h)`` px, the log range
to ``range_noise``, both multiplied by ``score_ref / score`` when the tracker's score is below
``score_ref`` (a doubtful box is a noisier box). ``X = a Z`` with ``a`` the normalised image
coordinate, so the noise of ``(a, b, ln Z)`` is mapped to ``(X, Y, ln Z)`` by the Jacobian of
that map. Innovations beyond the ``gate_chi2`` Mahalanobis gate are rejected (the filter then
only predicts); ``max_rejections`` in a row restart it on the measurement, since then the
filter, not the tracker, has lost the target.

Like the tracker: a frozen :class:`EstimatorConfig`, a :class:`FilterState` value and pure
functions (:func:`start`, :func:`predict`, :func:`update`, :func:`step`); :func:`estimate`
gives the Cartesian position, velocity and their covariance.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from siamsa_core.config import require_finite_non_negative
from siamsa_core.errors import ConfigError, InvalidInputError

# chi-square quantiles for 3 degrees of freedom: the 95 % ellipsoid and the default gate.
CHI2_3DOF_95 = 7.814727903251178
CHI2_3DOF_999 = 16.26623619623813


@dataclass(frozen=True)
class EstimatorConfig:
    """Noise model and gating of the target-state filter.

    Attributes:
        accel_noise_mps2: standard deviation of the relative acceleration in X and Y
            (white-noise acceleration model), m/s^2.
        range_accel_noise: the same for ``ln Z``, 1/s^2 (0.5: a range rate that may change by
            half the range per second each second).
        center_noise_px: standard deviation of the box centre at a full score, px.
        center_noise_fraction: added to it, as a fraction of the box side ``sqrt(w h)``
            (0.035: the X error of the bundled model's boxes over 100 simulated closed-loop
            approaches, seeds 100-199, normalised by the filter's own standard deviation, has
            an RMS of 1.0; 0.04 gave 0.89).
        range_noise: standard deviation of ``ln Z`` of one box at a full score (0.08: 8 %).
        score_ref: scores at or above give the nominal noise; below, the noise grows by
            ``score_ref / score`` (the release's score is not a probability: 1.0 is a good box).
        min_score: scores below are taken as this (bounds the noise growth).
        gate_chi2: Mahalanobis gate on the innovation (3 degrees of freedom; 16.27 = 99.9 %).
        max_rejections: consecutive gated measurements after which the filter restarts on the
            next one.
        init_speed_mps: standard deviation of the unknown initial X / Y velocity, m/s.
        init_range_rate: the same for the initial ``ln Z`` rate, 1/s.
        max_gap_s: a measurement more than this after the last one restarts the filter, s.
        scale_bias: systematic relative error of the range (a box that stays too small or too
            large: a model's size bias, not noise), reported in :func:`estimate`'s covariance
            as a common scale error of position and velocity. Averaging frames does not remove
            it, so the filter's own covariance leaves it out.
    """

    accel_noise_mps2: float = 1.0
    range_accel_noise: float = 0.5
    center_noise_px: float = 1.0
    center_noise_fraction: float = 0.035
    range_noise: float = 0.08
    score_ref: float = 1.0
    min_score: float = 0.05
    gate_chi2: float = CHI2_3DOF_999
    max_rejections: int = 5
    init_speed_mps: float = 0.5
    init_range_rate: float = 0.5
    max_gap_s: float = 1.0
    scale_bias: float = 0.1

    def __post_init__(self) -> None:
        require_finite_non_negative(self)
        if min(self.range_noise, self.score_ref, self.min_score, self.gate_chi2,
               self.max_gap_s) <= 0:
            raise ConfigError('range_noise, score_ref, min_score, gate_chi2 and max_gap_s '
                              'must be positive')
        if self.center_noise_px <= 0 and self.center_noise_fraction <= 0:
            raise ConfigError('center_noise_px or center_noise_fraction must be positive')


@dataclass(frozen=True)
class Measurement:
    """One box as a measurement: ``z = (X, Y, ln Z)`` (m, m, ln m) and its covariance ``(3, 3)``.
    """

    z: np.ndarray
    covariance: np.ndarray
    stamp_ns: int


@dataclass(frozen=True)
class FilterState:
    """The filter between frames.

    Attributes:
        mean: ``(6,)`` float64 ``(X, Y, ln Z, vX, vY, d ln Z / dt)``.
        covariance: ``(6, 6)`` float64.
        stamp_ns: time of ``mean``, ns.
        updates: measurements accepted since the (re)start.
        rejections: consecutive measurements rejected by the gate.
    """

    mean: np.ndarray
    covariance: np.ndarray
    stamp_ns: int
    updates: int = 1
    rejections: int = 0


@dataclass(frozen=True)
class TargetEstimate:
    """The filtered target in Cartesian form (camera optical frame).

    Attributes:
        stamp_ns: time of the estimate, ns.
        position_m: ``(3,)`` ``X, Y, Z``, m.
        velocity_mps: ``(3,)`` relative velocity of the target, m/s.
        covariance: ``(6, 6)`` of ``(X, Y, Z, vX, vY, vZ)`` (first-order from the filter's).
    """

    stamp_ns: int
    position_m: np.ndarray
    velocity_mps: np.ndarray
    covariance: np.ndarray

    @property
    def position_covariance(self) -> np.ndarray:
        """``(3, 3)`` covariance of the position, m^2."""
        return self.covariance[:3, :3]

    @property
    def velocity_covariance(self) -> np.ndarray:
        """``(3, 3)`` covariance of the velocity, (m/s)^2."""
        return self.covariance[3:, 3:]


def measurement(position_m: Sequence[float], box_wh_px: Sequence[float], focal_px: Sequence[float],
                score: float, stamp_ns: int, config: EstimatorConfig) -> Measurement:
    """The measurement of one box: its pinhole ``position_m`` (X, Y, Z, m) with its noise.

    ``box_wh_px`` is the box size and ``focal_px`` ``(fx, fy)`` the focal lengths, px; ``score``
    the tracker's score of the box (NaN counts as ``min_score``).

    Raises:
        InvalidInputError: a non-finite position, ``Z <= 0``, or a non-positive size / focal.
    """
    x, y, z = (float(v) for v in position_m)
    w, h = (float(v) for v in box_wh_px)
    fx, fy = (float(v) for v in focal_px)
    if not all(math.isfinite(v) for v in (x, y, z, w, h, fx, fy)) or min(z, w, h, fx, fy) <= 0:
        raise InvalidInputError(f'bad measurement: position {position_m} m, box size '
                                f'{box_wh_px} px, focal {focal_px} px')
    score = float(score) if math.isfinite(score) else config.min_score
    inflation = config.score_ref / min(max(score, config.min_score), config.score_ref)
    sigma_px = inflation * (config.center_noise_px + config.center_noise_fraction
                            * math.sqrt(w * h))
    sigma_rho = inflation * config.range_noise
    # (a, b, rho) -> (X, Y, rho) with X = a e^rho, Y = b e^rho.
    jacobian = np.array([[z, 0.0, x], [0.0, z, y], [0.0, 0.0, 1.0]])
    normalised = np.diag([(sigma_px / fx) ** 2, (sigma_px / fy) ** 2, sigma_rho ** 2])
    return Measurement(np.array([x, y, math.log(z)]), jacobian @ normalised @ jacobian.T,
                       int(stamp_ns))


_H = np.hstack([np.eye(3), np.zeros((3, 3))])


def start(meas: Measurement, config: EstimatorConfig) -> FilterState:
    """A filter started on one measurement, with the configured initial velocity spread."""
    covariance = np.zeros((6, 6))
    covariance[:3, :3] = meas.covariance
    covariance[3:, 3:] = np.diag([config.init_speed_mps ** 2, config.init_speed_mps ** 2,
                                  config.init_range_rate ** 2])
    mean = np.concatenate([meas.z, np.zeros(3)])
    return FilterState(mean, covariance, meas.stamp_ns)


def predict(state: FilterState, stamp_ns: int, config: EstimatorConfig) -> FilterState:
    """The state at ``stamp_ns`` (constant velocity; earlier stamps are not predicted back)."""
    dt = max(0.0, (int(stamp_ns) - state.stamp_ns) * 1e-9)
    if dt == 0.0:
        return dataclasses.replace(state, stamp_ns=max(state.stamp_ns, int(stamp_ns)))
    transition = np.eye(6)
    transition[:3, 3:] = dt * np.eye(3)
    # Discrete white-noise acceleration: q [[dt^3/3, dt^2/2], [dt^2/2, dt]] per axis.
    q = np.array([config.accel_noise_mps2, config.accel_noise_mps2,
                  config.range_accel_noise]) ** 2
    noise = np.zeros((6, 6))
    noise[:3, :3] = np.diag(q * dt ** 3 / 3)
    noise[:3, 3:] = noise[3:, :3] = np.diag(q * dt ** 2 / 2)
    noise[3:, 3:] = np.diag(q * dt)
    covariance = transition @ state.covariance @ transition.T + noise
    return dataclasses.replace(state, mean=transition @ state.mean,
                               covariance=0.5 * (covariance + covariance.T),
                               stamp_ns=int(stamp_ns))


def innovation(state: FilterState, meas: Measurement) -> Tuple[np.ndarray, np.ndarray, float]:
    """``(innovation (3,), its covariance (3, 3), squared Mahalanobis distance)``."""
    residual = meas.z - _H @ state.mean
    covariance = _H @ state.covariance @ _H.T + meas.covariance
    distance = float(residual @ np.linalg.solve(covariance, residual))
    return residual, covariance, distance


def update(state: FilterState, meas: Measurement,
           config: EstimatorConfig) -> Tuple[FilterState, bool]:
    """Correct a state already predicted to ``meas.stamp_ns``; ``(state, accepted)``.

    A measurement outside the gate leaves the state as it is (its rejection counted).
    """
    residual, covariance, distance = innovation(state, meas)
    if not distance <= config.gate_chi2:
        return dataclasses.replace(state, rejections=state.rejections + 1), False
    gain = np.linalg.solve(covariance, _H @ state.covariance).T
    # Joseph form: stays symmetric positive definite with any gain.
    factor = np.eye(6) - gain @ _H
    new_cov = factor @ state.covariance @ factor.T + gain @ meas.covariance @ gain.T
    return dataclasses.replace(state, mean=state.mean + gain @ residual,
                               covariance=0.5 * (new_cov + new_cov.T),
                               updates=state.updates + 1, rejections=0), True


def step(state: Optional[FilterState], meas: Measurement,
         config: EstimatorConfig) -> Tuple[FilterState, bool]:
    """One frame: start, or predict to the measurement's stamp and update; ``(state, accepted)``.

    Starts afresh when there is no state, the measurement is more than ``max_gap_s`` after the
    state or before it, or the gate has rejected ``max_rejections`` measurements in a row.
    """
    if (state is None or meas.stamp_ns < state.stamp_ns
            or (meas.stamp_ns - state.stamp_ns) * 1e-9 > config.max_gap_s
            or state.rejections >= config.max_rejections):
        return start(meas, config), True
    return update(predict(state, meas.stamp_ns, config), meas, config)


def estimate(state: FilterState, config: EstimatorConfig) -> TargetEstimate:
    """Cartesian position, velocity and covariance of ``(X, Y, Z, vX, vY, vZ)``.

    ``Z = exp(rho)``, ``vZ = Z vrho``; the covariance is mapped by the Jacobian of that change
    of variables (first order), plus ``scale_bias^2 g g^T`` with ``g`` the estimate itself (a
    relative range error ``e`` scales position and velocity by ``1 + e``).
    """
    x, y, rho, vx, vy, vrho = state.mean
    z = math.exp(rho)
    jacobian = np.eye(6)
    jacobian[2, 2] = z
    jacobian[5, 2] = z * vrho
    jacobian[5, 5] = z
    cartesian = np.array([x, y, z, vx, vy, z * vrho])
    covariance = (jacobian @ state.covariance @ jacobian.T
                  + config.scale_bias ** 2 * np.outer(cartesian, cartesian))
    return TargetEstimate(state.stamp_ns, cartesian[:3], cartesian[3:],
                          0.5 * (covariance + covariance.T))


def mahalanobis_sq(estimate_: TargetEstimate, true_position_m: Sequence[float]) -> float:
    """Squared Mahalanobis distance of a true position from the estimate (position block).

    Below :data:`CHI2_3DOF_95` the truth lies inside the estimate's 95 % ellipsoid.
    """
    error = np.asarray(true_position_m, np.float64) - estimate_.position_m
    return float(error @ np.linalg.solve(estimate_.position_covariance, error))


__all__ = ['CHI2_3DOF_95', 'CHI2_3DOF_999', 'EstimatorConfig', 'FilterState', 'Measurement',
           'TargetEstimate', 'estimate', 'innovation', 'mahalanobis_sq', 'measurement',
           'predict', 'start', 'step', 'update']
