"""The closed-loop simulator's vehicle, camera and scoring (no ROS)."""

import math

import numpy as np
import pytest

from siamsa_core.errors import ConfigError
from siamsa_core.sim.closed_loop import (ClosedLoopCamera, ClosedLoopConfig, Vehicle,
                                         score_episode, summarise)


def test_vehicle_first_order_response_with_latency_and_no_wind():
    config = ClosedLoopConfig(profile='calm', latency_s=0.1, velocity_tau_s=0.3,
                              start_lateral_m=0.0)
    vehicle = Vehicle(config, np.random.default_rng(0))
    assert np.allclose(vehicle.position_m, (0, 0, 2.5))
    vehicle.command(0.0, (0.0, 0.0, 0.2))
    vehicle.advance(0.1, substeps=100)
    assert vehicle.velocity_mps[2] == pytest.approx(0.0, abs=1e-9)  # still in the latency
    vehicle.advance(0.3, substeps=300)
    assert vehicle.velocity_mps[2] == pytest.approx(0.2 * (1 - math.exp(-1)), rel=1e-3)
    # the target comes closer by the integral of the camera's speed
    travelled = 0.2 * (0.3 - 0.3 * (1 - math.exp(-1)))
    assert vehicle.position_m[2] == pytest.approx(2.5 - travelled, rel=1e-3)


def test_wind_moves_a_vehicle_that_is_told_to_hover():
    vehicle = Vehicle(ClosedLoopConfig(profile='stress', seed=3), np.random.default_rng(1))
    start = vehicle.position_m.copy()
    for _ in range(50):
        vehicle.advance(0.1)
    assert np.linalg.norm(vehicle.position_m - start) > 0.01
    assert np.all(vehicle.velocity_mps == 0)


def test_camera_truth_box_follows_the_position():
    camera = ClosedLoopCamera(ClosedLoopConfig(profile='calm', seed=2))
    image, box = camera.render(0, np.array([0.0, 0.0, 2.0]))
    assert image.shape == (600, 800, 3) and image.dtype == np.uint8
    assert box[2] == pytest.approx(620 * 0.3 / 2.0, abs=0.05)
    _, moved = camera.render(1, np.array([0.1, 0.0, 2.0]))
    assert moved[0] - box[0] == pytest.approx(620 * 0.1 / 2.0, abs=0.05)
    _, gone = camera.render(2, np.array([5.0, 0.0, 2.0]))
    assert np.all(np.isnan(gone))


def test_scoring_by_hand():
    config = ClosedLoopConfig(standoff_m=0.5, contact_m=0.2)
    times = [0.0, 0.1, 0.2, 0.3]
    ok = score_episode(config, times, np.array([[0.1, 0, 2.0], [0.02, 0, 0.53], [0.01, 0.01, 0.5],
                                                [0.0, 0.02, 0.47]]),
                       ['tracking', 'lost', 'tracking', 'lost'])
    assert ok['success'] and ok['time_to_standoff_s'] == 0.1 and ok['tracking_losses'] == 2
    assert ok['final_range_error_m'] == pytest.approx(-0.03)
    assert ok['min_range_m'] == 0.47 and not ok['contact']
    wide = score_episode(config, times, np.array([[0, 0, 2.0]] * 3 + [[0.04, 0, 0.5]]),
                         ['tracking'] * 4)
    assert not wide['success'] and wide['time_to_standoff_s'] is None
    crash = score_episode(config, times, np.array([[0, 0, 2.0], [0, 0, 0.1], [0, 0, 0.5],
                                                   [0, 0, 0.5]]), ['tracking'] * 4)
    assert crash['contact'] and not crash['success']
    summary = summarise([ok, wide, crash])
    assert summary['success_rate'] == pytest.approx(1 / 3) and summary['contacts'] == 1
    assert summary['reached_standoff'] == 2 and summary['min_range_m'] == 0.1


def test_the_report_counts_blind_time_reacquisitions_and_the_guards():
    config = ClosedLoopConfig(rate_hz=10.0)
    times = [0.1 * i for i in range(6)]
    true = np.array([[0, 0, 2.0]] * 5 + [[0, 0, 0.5]])
    statuses = ['idle', 'tracking', 'lost', 'lost', 'reacquired', 'tracking']
    modes = ['idle', 'approaching', 'backing_off', 'backing_off', 'ttc_guard', 'ttc_guard']
    figures = score_episode(config, times, true, statuses, modes)
    assert figures['tracking_losses'] == 1 and figures['reacquisitions'] == 1
    # the first frame (idle: the init) does not count; two lost frames at 10 Hz
    assert figures['time_without_estimate_s'] == pytest.approx(0.2)
    assert figures['ttc_guard_triggers'] == 1 and figures['backoffs'] == 1
    unseen = score_episode(config, times, true, ['idle', 'none'] + ['tracking'] * 4)
    assert unseen['time_without_estimate_s'] == 0.0
    plain = score_episode(config, times, true, ['tracking'] * 6)
    assert plain['ttc_guard_triggers'] is None and plain['time_without_estimate_s'] == 0.0
    summary = summarise([figures, plain])
    assert summary['reacquisitions'] == 1 and summary['ttc_guard_triggers'] == 1
    assert summary['time_without_estimate_s'] == pytest.approx(0.2)
    assert summary['time_without_estimate_max_s'] == pytest.approx(0.2)
    assert summarise([plain])['backoffs'] is None


def test_bad_configs():
    for changes in ({'profile': 'windy'}, {'standoff_m': 3.0}, {'duration_s': 0.0}):
        with pytest.raises(ConfigError):
            ClosedLoopConfig(**changes)
