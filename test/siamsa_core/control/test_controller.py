"""The reference approach controller: the law, its limits and every stop."""

import math

import numpy as np
import pytest

from siamsa_core.control.controller import (ControllerConfig, ControllerState, Mode, command)
from siamsa_core.errors import ConfigError

MS = 1_000_000


def test_proportional_law_centres_and_closes():
    config = ControllerConfig(max_accel_mps2=100.0)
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
