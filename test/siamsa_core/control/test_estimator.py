"""The target-state filter on synthetic tracks with known noise."""

import math

import numpy as np
import pytest

from siamsa_core.control import estimator as est
from siamsa_core.errors import ConfigError, InvalidInputError

FOCAL = (620.0, 620.0)


def _track(rng, frames=200, dt=0.1):
    """A target closing at 0.3 m/s from 3 m while drifting sideways at constant velocity."""
    t = np.arange(frames) * dt
    return t, np.stack([0.2 - 0.05 * t, -0.1 + 0.03 * t, 3.0 - 0.3 * t * 0.4], axis=1)


def _noisy(config, truth, rng, box_px=80.0):
    """Measurements drawn from exactly the noise model the filter assumes."""
    out = []
    for index, (x, y, z) in enumerate(truth):
        clean = est.measurement((x, y, z), (box_px, box_px), FOCAL, 1.0, index * 100_000_000,
                                config)
        sigma_px = config.center_noise_px + config.center_noise_fraction * box_px
        a = x / z + rng.normal(0, sigma_px / FOCAL[0])
        b = y / z + rng.normal(0, sigma_px / FOCAL[1])
        zn = z * math.exp(rng.normal(0, config.range_noise))
        out.append(est.measurement((a * zn, b * zn, zn), (box_px, box_px), FOCAL, 1.0,
                                   clean.stamp_ns, config))
    return out


def test_filter_is_consistent_and_beats_the_raw_boxes():
    config = est.EstimatorConfig(scale_bias=0.0)
    rng = np.random.default_rng(0)
    _, truth = _track(rng)
    state, inside, raw_err, filt_err = None, [], [], []
    for meas, true in zip(_noisy(config, truth, rng), truth):
        state, accepted = est.step(state, meas, config)
        estimate = est.estimate(state, config)
        inside.append(est.mahalanobis_sq(estimate, true) <= est.CHI2_3DOF_95)
        raw_err.append(abs(math.exp(meas.z[2]) - true[2]))
        filt_err.append(abs(estimate.position_m[2] - true[2]))
    assert 0.88 <= np.mean(inside) <= 1.0
    assert np.median(filt_err[20:]) < 0.8 * np.median(raw_err[20:])
    # the range rate is found: dZ/dt = -0.12 m/s
    assert estimate.velocity_mps[2] == pytest.approx(-0.12, abs=0.05)


def test_outliers_are_gated_and_a_run_of_them_restarts_the_filter():
    config = est.EstimatorConfig(max_rejections=3)
    state = None
    for index in range(10):
        meas = est.measurement((0.1, 0.0, 2.0), (60, 40), FOCAL, 1.2, index * 100_000_000,
                               config)
        state, accepted = est.step(state, meas, config)
        assert accepted
    jump = [est.measurement((0.9, 0.0, 2.0), (60, 40), FOCAL, 1.2, (10 + i) * 100_000_000,
                            config) for i in range(4)]
    for index in range(3):
        state, accepted = est.step(state, jump[index], config)
        assert not accepted and state.rejections == index + 1
        assert est.estimate(state, config).position_m[0] == pytest.approx(0.1, abs=0.01)
    state, accepted = est.step(state, jump[3], config)  # three in a row: restart there
    assert accepted and state.updates == 1 and state.mean[0] == pytest.approx(0.9)


def test_low_scores_inflate_the_noise_and_prediction_goes_to_the_stamp():
    config = est.EstimatorConfig()
    good = est.measurement((0.0, 0.0, 2.0), (60, 40), FOCAL, 1.5, 0, config)
    doubtful = est.measurement((0.0, 0.0, 2.0), (60, 40), FOCAL, 0.25, 0, config)
    assert np.allclose(doubtful.covariance, 16 * good.covariance)
    nan = est.measurement((0.0, 0.0, 2.0), (60, 40), FOCAL, float('nan'), 0, config)
    assert nan.covariance[2, 2] == pytest.approx((config.range_noise / config.min_score) ** 2)
    state = est.start(good, config)
    state = state.__class__(np.array([0.0, 0.0, math.log(2.0), 0.5, 0.0, -0.1]),
                            state.covariance, 0)
    later = est.predict(state, 200_000_000, config)
    assert later.stamp_ns == 200_000_000 and later.mean[0] == pytest.approx(0.1)
    assert later.covariance[0, 0] > state.covariance[0, 0]
    assert est.predict(later, 100_000_000, config).stamp_ns == 200_000_000  # never backwards
    # a gap beyond max_gap_s restarts
    far = est.measurement((1.0, 0.0, 2.0), (60, 40), FOCAL, 1.5, 3_000_000_000, config)
    restarted, _ = est.step(later, far, config)
    assert restarted.updates == 1 and restarted.mean[0] == 1.0


def test_cartesian_covariance_and_scale_bias():
    config = est.EstimatorConfig(scale_bias=0.1)
    meas = est.measurement((0.2, -0.1, 2.0), (60, 40), FOCAL, 1.0, 0, config)
    target = est.estimate(est.start(meas, config), config)
    assert np.allclose(target.position_m, (0.2, -0.1, 2.0))
    unbiased = est.estimate(est.start(meas, config), est.EstimatorConfig(scale_bias=0.0))
    # var Z = Z^2 var(ln Z) (+ the bias term)
    assert unbiased.position_covariance[2, 2] == pytest.approx(4 * config.range_noise ** 2)
    expected = 4 * (config.range_noise ** 2 + 0.1 ** 2)
    assert target.position_covariance[2, 2] == pytest.approx(expected)
    assert np.all(np.linalg.eigvalsh(target.covariance) > 0)


@pytest.mark.parametrize('position,size', [((0, 0, 0), (10, 10)), ((0, 0, -1), (10, 10)),
                                           ((math.nan, 0, 1), (10, 10)), ((0, 0, 1), (0, 10))])
def test_bad_measurements(position, size):
    with pytest.raises(InvalidInputError):
        est.measurement(position, size, FOCAL, 1.0, 0, est.EstimatorConfig())


@pytest.mark.parametrize('changes', [{'range_noise': 0.0}, {'gate_chi2': -1.0},
                                     {'accel_noise_mps2': math.inf}])
def test_bad_configs(changes):
    with pytest.raises(ConfigError):
        est.EstimatorConfig(**changes)
