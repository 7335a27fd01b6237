"""A reference approach controller: position-based visual servoing to a standoff range.

Input: the filtered target position ``(X, Y, Z)`` in the camera optical frame (m; REP 103:
x right, y down, z forward) and the tracker's status. Output: the camera's linear velocity
command in the same frame, m/s (no rotation: the camera keeps its orientation). The law is
proportional on the error to the goal ``(0, 0, standoff_m)``:

    v = (k_lat X, k_lat Y, k_range (Z - standoff_m))

(a target to the right, ``X > 0``, moves the camera right; a target beyond the standoff moves
it forward), then limited in speed (lateral norm and forward / backward speed, scaled down by
``low_confidence_scale`` while the tracker reports ``low_confidence``) and in acceleration
(the change from the previous command, ``max_accel_mps2`` times the time since it). Zero on
``lost`` / ``idle``, on an estimate older than ``stale_after_s`` and after a reset: a stop is
immediate, never ramped, since the vehicle must not keep flying at a target it no longer sees.

It is a reference for users to adapt (a real vehicle adds its own attitude control, a
frame transform to the body and its own safety layer): a frozen :class:`ControllerConfig`, a
:class:`ControllerState` value and one pure :func:`command` step.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import Enum
from typing import Optional, Sequence, Tuple

import numpy as np

from siamsa_core.config import require_finite_non_negative
from siamsa_core.errors import ConfigError


class Mode(str, Enum):
    """What the controller is doing (published with every command)."""

    IDLE = 'idle'                    # no target (tracker idle, or after a reset)
    APPROACHING = 'approaching'      # closing in / centring
    HOLDING = 'holding'              # within tolerance of the standoff goal
    SLOWED = 'low_confidence'        # tracking, limits scaled down
    LOST = 'lost'                    # tracker lost the target: zero
    STALE = 'stale'                  # estimate too old: zero


STOPPED_MODES = (Mode.IDLE, Mode.LOST, Mode.STALE)


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and limits (units in the names; every value finite and non-negative).

    Attributes:
        standoff_m: range to stop at, m.
        lateral_gain: X / Y gain, 1/s.
        range_gain: Z gain, 1/s. A proportional law leaves a steady error of the disturbance
            velocity over the gain (wind of 0.02 m/s: 1.7 cm at 1.2/s, 0.8 cm at 2.4/s), so
            the gains are as high as the loop's delays allow: measured in the closed-loop
            simulator (vehicle response 0.3 s, actuation latency 0.1 s, 10 Hz images, the
            ``~/target`` filter), 2.4 / 1.2 raised the success rate from 65 to 85 % over 20
            seeds against 1.2 / 0.6, with no oscillation; a vehicle with a slower response
            or more latency needs lower gains.
        max_lateral_speed_mps: bound of the X-Y speed (vector norm), m/s.
        max_approach_speed_mps: bound of the Z speed, forward and backward, m/s.
        max_accel_mps2: bound of the command's change per second (vector norm), m/s^2.
        low_confidence_scale: factor of both speed bounds while ``low_confidence``.
        stale_after_s: an estimate older than this stops the vehicle, s.
        hold_tolerance_m: within this of the goal in range and laterally: ``holding``, m.
        first_step_s: time step assumed for the acceleration bound of the first command after
            a stop, s (there is no previous command time).
    """

    standoff_m: float = 0.5
    lateral_gain: float = 2.4
    range_gain: float = 1.2
    max_lateral_speed_mps: float = 0.3
    max_approach_speed_mps: float = 0.3
    max_accel_mps2: float = 1.0
    low_confidence_scale: float = 0.3
    stale_after_s: float = 0.5
    hold_tolerance_m: float = 0.02
    first_step_s: float = 0.1

    def __post_init__(self) -> None:
        require_finite_non_negative(self)
        if self.standoff_m <= 0 or self.stale_after_s <= 0:
            raise ConfigError('standoff_m and stale_after_s must be positive')
        if self.low_confidence_scale > 1:
            raise ConfigError('low_confidence_scale must be in [0, 1]')


@dataclass(frozen=True)
class ControllerState:
    """The last command ``(3,)`` m/s and its time (ns; None after a stop or at start)."""

    velocity_mps: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    stamp_ns: Optional[int] = None


@dataclass(frozen=True)
class Command:
    """One command: the camera's linear velocity ``(3,)`` m/s, its mode, the goal error (m)."""

    velocity_mps: np.ndarray
    mode: Mode
    error_m: np.ndarray


def stop(mode: Mode) -> Tuple[ControllerState, Command]:
    """The zero command of a stop (``lost``, ``stale``, ``idle``) and the state after it."""
    return ControllerState(), Command(np.zeros(3), mode, np.full(3, math.nan))


def command(state: ControllerState, config: ControllerConfig,
            position_m: Optional[Sequence[float]], tracker_status: str,
            estimate_stamp_ns: Optional[int], now_ns: int) -> Tuple[ControllerState, Command]:
    """The command at ``now_ns`` for the estimate ``position_m`` taken at ``estimate_stamp_ns``.

    ``tracker_status`` is the tracker's (``tracking``, ``low_confidence``, ``lost``, ``idle``).
    Returns the new state and the command; ``state`` is not modified.
    """
    if tracker_status == 'lost':
        return stop(Mode.LOST)
    if tracker_status not in ('tracking', 'low_confidence') or position_m is None:
        return stop(Mode.IDLE)
    if estimate_stamp_ns is None or (now_ns - estimate_stamp_ns) * 1e-9 > config.stale_after_s:
        return stop(Mode.STALE)
    x, y, z = (float(v) for v in position_m)
    if not all(math.isfinite(v) for v in (x, y, z)):
        return stop(Mode.STALE)
    error = np.array([x, y, z - config.standoff_m])
    wanted = np.array([config.lateral_gain * x, config.lateral_gain * y,
                       config.range_gain * error[2]])
    slowed = tracker_status == 'low_confidence'
    scale = config.low_confidence_scale if slowed else 1.0
    lateral_limit = config.max_lateral_speed_mps * scale
    lateral = math.hypot(wanted[0], wanted[1])
    if lateral > lateral_limit:
        wanted[:2] *= lateral_limit / lateral
    limit = config.max_approach_speed_mps * scale
    wanted[2] = min(max(wanted[2], -limit), limit)
    dt = (config.first_step_s if state.stamp_ns is None
          else max(0.0, (now_ns - state.stamp_ns) * 1e-9))
    change = wanted - state.velocity_mps
    step = float(np.linalg.norm(change))
    if step > config.max_accel_mps2 * dt:
        wanted = state.velocity_mps + change * (config.max_accel_mps2 * dt / step)
    if slowed:
        mode = Mode.SLOWED
    elif (abs(error[2]) <= config.hold_tolerance_m
          and math.hypot(x, y) <= config.hold_tolerance_m):
        mode = Mode.HOLDING
    else:
        mode = Mode.APPROACHING
    return ControllerState(wanted, int(now_ns)), Command(wanted, mode, error)


__all__ = ['Command', 'ControllerConfig', 'ControllerState', 'Mode', 'STOPPED_MODES',
           'command', 'stop']
