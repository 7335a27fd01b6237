"""The reference approach controller: the law, its limits and every stop."""

import math

import numpy as np
import pytest

from siamsa_core.control.controller import (ControllerConfig, ControllerState, Mode, command,
                                            looming, stop)
from siamsa_core.errors import ConfigError

MS = 1_000_000


def test_proportional_law_centres_and_closes():
    config = ControllerConfig(max_accel_mps2=100.0, lateral_gain=2.4, range_gain=1.2)
    state, cmd = command(ControllerState(), config, (0.05, -0.02, 0.7), 'tracking', 0, 10 * MS)
    assert cmd.mode == Mode.APPROACHING
    assert cmd.velocity_mps == pytest.approx((2.4 * 0.05, -2.4 * 0.02, 1.2 * 0.2))
    assert np.allclose(cmd.error_m, (0.05, -0.02, 0.2))
    # beyond the standoff goes forward, inside it backs off
    _, back = command(ControllerState(), config, (0.0, 0.0, 0.4), 'tracking', 0, 0)
    assert back.velocity_mps[2] == pytest.approx(-0.12)
    _, hold = command(ControllerState(), config, (0.01, 0.0, 0.51), 'tracking', 0, 0)
    assert hold.mode == Mode.HOLDING


def test_speed_and_acceleration_limits():
    config = ControllerConfig(max_accel_mps2=100.0)
    _, fast = command(ControllerState(), config, (1.0, 1.0, 5.0), 'tracking', 0, 0)
    assert math.hypot(*fast.velocity_mps[:2]) == pytest.approx(0.3)
    assert fast.velocity_mps[2] == pytest.approx(0.3)
    _, slow = command(ControllerState(), config, (1.0, 1.0, 5.0), 'low_confidence', 0, 0)
    # no approach on low confidence (low_confidence_forward_scale 0): centring only
    assert slow.mode == Mode.SLOWED and slow.velocity_mps[2] == 0.0
    assert math.hypot(*slow.velocity_mps[:2]) == pytest.approx(0.09)
    forward = ControllerConfig(max_accel_mps2=100.0, low_confidence_forward_scale=1.0)
    _, slow = command(ControllerState(), forward, (1.0, 1.0, 5.0), 'low_confidence', 0, 0)
    assert slow.velocity_mps[2] == pytest.approx(0.09)
    limited = ControllerConfig(max_accel_mps2=1.0)
    state, first = command(ControllerState(), limited, (0.0, 0.0, 5.0), 'tracking', 0, 0)
    assert first.velocity_mps[2] == pytest.approx(0.1)  # 1 m/s^2 over first_step_s 0.1 s
    state, second = command(state, limited, (0.0, 0.0, 5.0), 'tracking', 50 * MS, 50 * MS)
    assert second.velocity_mps[2] == pytest.approx(0.15)


@pytest.mark.parametrize('status,stamp,now,mode', [
    ('lost', 0, 0, Mode.LOST), ('idle', 0, 0, Mode.IDLE),
    ('tracking', 0, 600 * MS, Mode.STALE), ('tracking', None, 0, Mode.STALE)])
def test_stops_are_zero_and_forget_the_previous_command(status, stamp, now, mode):
    moving = ControllerState(np.array([0.1, 0.0, 0.3]), 0)
    state, cmd = command(moving, ControllerConfig(), (0.1, 0.0, 2.0), status, stamp, now)
    assert cmd.mode == mode and np.all(cmd.velocity_mps == 0)
    assert state.stamp_ns is None and np.all(state.velocity_mps == 0)


def test_no_estimate_is_idle_and_bad_configs_fail():
    _, cmd = command(ControllerState(), ControllerConfig(), None, 'tracking', 0, 0)
    assert cmd.mode == Mode.IDLE and np.all(cmd.velocity_mps == 0)
    for changes in ({'standoff_m': 0.0}, {'low_confidence_scale': 2.0},
                    {'lateral_gain': math.nan}):
        with pytest.raises(ConfigError):
            ControllerConfig(**changes)


# -- the safety envelope (issue 35) -------------------------------------------------------------
FAST = dict(max_accel_mps2=100.0)


def test_reacquired_is_slowed_and_does_not_approach():
    _, cmd = command(ControllerState(), ControllerConfig(**FAST), (0.1, 0.0, 2.0), 'reacquired',
                     0, 0)
    assert cmd.mode == Mode.SLOWED and cmd.velocity_mps[2] == 0.0
    assert cmd.velocity_mps[0] == pytest.approx(0.09)  # centring goes on, slowed
    # backing away from a target inside the standoff is allowed on low confidence
    _, back = command(ControllerState(), ControllerConfig(**FAST), (0.0, 0.0, 0.3),
                      'low_confidence', 0, 0)
    assert back.velocity_mps[2] == pytest.approx(-0.3 * 0.3)


def test_the_forward_speed_is_bounded_by_the_range_uncertainty():
    config = ControllerConfig(**FAST)
    _, sure = command(ControllerState(), config, (0.0, 0.0, 2.0), 'tracking', 0, 0,
                      range_sigma_m=0.1)  # 5 % of the range: the full 0.3 m/s
    assert sure.velocity_mps[2] == pytest.approx(0.3)
    _, unsure = command(ControllerState(), config, (0.0, 0.0, 2.0), 'tracking', 0, 0,
                        range_sigma_m=0.8)  # 40 %: a quarter of it (0.1 / 0.4)
    assert unsure.velocity_mps[2] == pytest.approx(0.3 * 0.1 / 0.4)
    _, off = command(ControllerState(), ControllerConfig(range_sigma_ref=0.0, **FAST),
                     (0.0, 0.0, 2.0), 'tracking', 0, 0, range_sigma_m=0.8)
    assert off.velocity_mps[2] == pytest.approx(0.3)
    # backing off is never slowed by it
    _, back = command(ControllerState(), config, (0.0, 0.0, 0.4), 'tracking', 0, 0,
                      range_sigma_m=0.3)
    assert back.velocity_mps[2] == pytest.approx(-config.range_gain * 0.1)


def test_looming_measures_the_time_to_contact():
    config = ControllerConfig(ttc_gain=1.0)
    state = ControllerState()
    assert state.ttc_s == math.inf
    # a target at 1 m closing at 0.5 m/s: s ~ 1 / Z, tau = Z / v = 2 s at the first step
    for step in range(3):
        z = 1.0 - 0.05 * step
        state = looming(state, config, 1.0 / z, step * 100 * MS)
    assert state.ttc_s == pytest.approx(0.9 / 0.5, rel=0.03)
    assert looming(state, config, None, 300 * MS).ttc_s == math.inf  # a lost box forgets
    receding = looming(looming(ControllerState(), config, 1.0, 0), config, 0.9, 100 * MS)
    assert receding.ttc_s == math.inf
    same = looming(receding, config, 0.5, 100 * MS)  # no time passed: unchanged
    assert same.expansion_per_s == receding.expansion_per_s


def test_the_ttc_guard_stops_the_approach_whatever_the_range_says():
    config = ControllerConfig(min_ttc_s=2.0, ttc_gain=1.0, **FAST)
    state = looming(looming(ControllerState(), config, 100.0, 0), config, 110.0, 100 * MS)
    assert state.ttc_s < 2.0  # 10 % growth in 0.1 s: about 1 s to contact
    _, cmd = command(state, config, (0.05, 0.0, 3.0), 'tracking', 100 * MS, 100 * MS)
    assert cmd.mode == Mode.TTC_GUARD and cmd.velocity_mps[2] == 0.0
    assert cmd.velocity_mps[0] == pytest.approx(config.lateral_gain * 0.05)  # still centring
    _, free = command(state, ControllerConfig(min_ttc_s=0.0, **FAST), (0.05, 0.0, 3.0),
                      'tracking', 100 * MS, 100 * MS)
    assert free.mode == Mode.APPROACHING and free.velocity_mps[2] == pytest.approx(0.3)
    slow = looming(looming(ControllerState(), config, 100.0, 0), config, 101.0, 100 * MS)
    _, fine = command(slow, config, (0.0, 0.0, 3.0), 'tracking', 100 * MS, 100 * MS)
    assert fine.mode == Mode.APPROACHING  # tau about 10 s


def test_lost_near_the_target_backs_off_to_the_backoff_range_then_stops():
    config = ControllerConfig(backoff_range_m=1.0, backoff_speed_mps=0.1, **FAST)
    state, _ = command(ControllerState(), config, (0.0, 0.0, 0.6), 'tracking', 0, 0)
    assert state.last_range_m == pytest.approx(0.6)
    state, cmd = command(state, config, None, 'lost', None, 100 * MS)
    assert cmd.mode == Mode.BACKING_OFF
    np.testing.assert_allclose(cmd.velocity_mps, (0.0, 0.0, -0.1))
    # 0.6 m + 0.1 m/s * 3.9 s < 1.0 m: still backing; after 4 s: stop
    state, cmd = command(state, config, None, 'lost', None, 3900 * MS)
    assert cmd.mode == Mode.BACKING_OFF
    state, cmd = command(state, config, None, 'lost', None, 4000 * MS)
    assert cmd.mode == Mode.LOST and np.all(cmd.velocity_mps == 0)
    # stale estimates back off as well; far from the target a loss is a plain stop
    near, _ = command(ControllerState(), config, (0.0, 0.0, 0.5), 'tracking', 0, 0)
    _, stale = command(near, config, (0.0, 0.0, 0.5), 'tracking', 0, 600 * MS)
    assert stale.mode == Mode.BACKING_OFF
    far, _ = command(ControllerState(), config, (0.0, 0.0, 1.5), 'tracking', 0, 0)
    _, lost = command(far, config, None, 'lost', None, 100 * MS)
    assert lost.mode == Mode.LOST and np.all(lost.velocity_mps == 0)
    _, off = command(near, ControllerConfig(backoff_range_m=0.0), None, 'lost', None, 100 * MS)
    assert off.mode == Mode.LOST and np.all(off.velocity_mps == 0)


def test_a_stop_keeps_the_last_range_and_idle_forgets_it():
    state, _ = command(ControllerState(), ControllerConfig(), (0.0, 0.0, 0.6), 'tracking', 0, 0)
    kept, _ = stop(Mode.LOST, state)
    assert kept.last_range_m == pytest.approx(0.6) and kept.stamp_ns is None
    forgotten, _ = command(state, ControllerConfig(), None, 'idle', None, 0)
    assert forgotten.last_range_m is None


def test_bad_envelope_settings_fail():
    for changes in ({'low_confidence_forward_scale': 1.5}, {'ttc_gain': 0.0},
                    {'min_ttc_s': -1.0}, {'backoff_speed_mps': math.inf}):
        with pytest.raises(ConfigError):
            ControllerConfig(**changes)


def test_the_integral_term_builds_on_tracking_frames_is_bounded_and_forgotten_on_a_stop():
    config = ControllerConfig(lateral_gain=2.4, lateral_integral_gain=1.0,
                              range_integral_gain=0.0, max_integral_speed_mps=0.05, **FAST)
    state, first = command(ControllerState(), config, (0.02, 0.0, 0.5), 'tracking', 0, 0)
    assert first.velocity_mps[0] == pytest.approx(2.4 * 0.02)  # nothing integrated yet
    state, second = command(state, config, (0.02, 0.0, 0.5), 'tracking', 500 * MS, 500 * MS)
    assert state.integral_ms[0] == pytest.approx(0.01)  # 0.02 m over 0.5 s
    assert second.velocity_mps[0] == pytest.approx(2.4 * 0.02 + 0.01)
    assert second.velocity_mps[2] == pytest.approx(0.0)  # no range gain, no range error
    for step in range(2, 30):
        state, cmd = command(state, config, (0.02, 0.0, 0.5), 'tracking', step * 500 * MS,
                             step * 500 * MS)
    assert cmd.velocity_mps[0] == pytest.approx(2.4 * 0.02 + 0.05)  # anti-windup bound
    frozen, _ = command(state, config, (0.02, 0.0, 0.5), 'low_confidence', 15500 * MS,
                        15500 * MS)
    np.testing.assert_allclose(frozen.integral_ms, state.integral_ms)
    stopped, _ = command(state, config, None, 'lost', None, 16000 * MS)
    assert np.all(stopped.integral_ms == 0)
    _, off = command(state, ControllerConfig(lateral_gain=2.4, lateral_integral_gain=0.0,
                                             range_integral_gain=0.0, **FAST),
                     (0.02, 0.0, 0.5), 'tracking',
                     15500 * MS, 15500 * MS)
    assert off.velocity_mps[0] == pytest.approx(2.4 * 0.02)


def test_the_integral_zone_leaves_out_errors_far_from_the_goal():
    # integral_zone_m: an approach's range error (a metre) does not wind the range integral
    # up; an error within the zone does, per axis.
    config = ControllerConfig(lateral_integral_gain=1.0, range_integral_gain=1.0,
                              integral_zone_m=0.1, **FAST)
    state, _ = command(ControllerState(), config, (0.02, 0.0, 1.5), 'tracking', 0, 0)
    state, _ = command(state, config, (0.02, 0.0, 1.5), 'tracking', 500 * MS, 500 * MS)
    assert state.integral_ms == pytest.approx((0.01, 0.0, 0.0))
    state, _ = command(state, config, (0.2, 0.0, 0.55), 'tracking', 1000 * MS, 1000 * MS)
    assert state.integral_ms == pytest.approx((0.01, 0.0, 0.025))
    # 0: every error is integrated (the law before the zone)
    always = ControllerConfig(lateral_integral_gain=1.0, range_integral_gain=1.0,
                              integral_zone_m=0.0, **FAST)
    state, _ = command(ControllerState(), always, (0.02, 0.0, 1.5), 'tracking', 0, 0)
    state, _ = command(state, always, (0.02, 0.0, 1.5), 'tracking', 500 * MS, 500 * MS)
    assert state.integral_ms == pytest.approx((0.01, 0.0, 0.1))  # bounded: 0.1 m/s at 1/s^2


def test_the_lead_acts_on_the_error_predicted_with_the_target_velocity():
    config = ControllerConfig(lead_s=0.1, integral_zone_m=0.0, lateral_integral_gain=0.0,
                              range_integral_gain=0.0, **FAST)
    # the target drifts right at 0.1 m/s and the range closes at 0.2 m/s: the law answers
    # the error 0.1 s ahead, (0.02 + 0.01, 0, 0.1 - 0.02)
    _, cmd = command(ControllerState(), config, (0.02, 0.0, 0.6), 'tracking', 0, 0,
                     velocity_mps=(0.1, 0.0, -0.2))
    assert cmd.velocity_mps == pytest.approx((config.lateral_gain * 0.03, 0.0,
                                              config.range_gain * 0.08))
    assert cmd.error_m == pytest.approx((0.02, 0.0, 0.1))  # the reported error is the present
    # no velocity, a non-finite one, or lead_s 0: the present error
    for velocity, lead in ((None, 0.1), ((math.nan, 0.0, 0.0), 0.1), ((0.1, 0.0, -0.2), 0.0)):
        law = ControllerConfig(lead_s=lead, lateral_integral_gain=0.0, range_integral_gain=0.0,
                               **FAST)
        _, cmd = command(ControllerState(), law, (0.02, 0.0, 0.6), 'tracking', 0, 0,
                         velocity_mps=velocity)
        assert cmd.velocity_mps == pytest.approx((law.lateral_gain * 0.02, 0.0,
                                                  law.range_gain * 0.1))
