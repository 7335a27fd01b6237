"""A reference approach controller: position-based visual servoing to a standoff range.

Input: the filtered target position ``(X, Y, Z)`` in the camera optical frame (m; REP 103:
x right, y down, z forward) and the tracker's status. Output: the camera's linear velocity
command in the same frame, m/s (no rotation: the camera keeps its orientation). The law is
proportional on the error to the goal ``(0, 0, standoff_m)``:

    v = (k_lat X, k_lat Y, k_range (Z - standoff_m))

(a target to the right, ``X > 0``, moves the camera right; a target beyond the standoff moves
it forward), on the error predicted ``lead_s`` ahead with ``~/target``'s velocity, plus an
integral term on errors within ``integral_zone_m`` of the goal, then limited in speed
(lateral norm and forward / backward speed, scaled down by ``low_confidence_scale`` while the
tracker reports ``low_confidence``) and in acceleration
(the change from the previous command, ``max_accel_mps2`` times the time since it). Zero on
``lost`` / ``idle``, on an estimate older than ``stale_after_s`` and after a reset: a stop is
immediate, never ramped, since the vehicle must not keep flying at a target it no longer sees.

The safety envelope (issue 35), each rule a parameter of :class:`ControllerConfig` (0 turns
it off):

- *No approach on low confidence*: while ``low_confidence``, the forward (``+Z``) speed bound
  is ``low_confidence_forward_scale`` times the normal one (0: centring and backing off only).
- *Speed bounded by the range uncertainty*: the forward bound is multiplied by
  ``min(1, range_sigma_ref / (sigma_Z / Z))`` with ``sigma_Z`` the ``~/target`` range standard
  deviation, so an estimate whose range is doubtful closes in slowly.
- *Time-to-contact guard (looming)*: the box's scale ``s`` (any unit: ``~/scale``'s ``x``)
  gives the expansion rate ``d ln s / dt`` (a running mean, :func:`looming`), and
  ``tau = 1 / (d ln s / dt)`` is the time to contact at the present closing speed without any
  absolute range. Below ``min_ttc_s`` no forward command is given, whatever the range estimate
  says (mode ``ttc_guard``).
- *Back off instead of hovering blind*: on ``lost`` / ``stale`` when the last estimated range
  was below ``backoff_range_m``, the command is ``-backoff_speed_mps`` along the optical axis
  until the vehicle has backed off to ``backoff_range_m`` by dead reckoning from that range
  (mode ``backing_off``), then zero.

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
    BACKING_OFF = 'backing_off'      # lost / stale near the target: backing off along -Z
    TTC_GUARD = 'ttc_guard'          # the box looms too fast: no forward command


STOPPED_MODES = (Mode.IDLE, Mode.LOST, Mode.STALE)
# Statuses with a box the law may act on (the tracker's ``reacquired`` is a re-locked box whose
# ``~/target`` filter has restarted: it is treated as ``low_confidence``).
TRACKED_STATUSES = ('tracking', 'low_confidence', 'reacquired')


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and limits (units in the names; every value finite and non-negative).

    Attributes:
        standoff_m: range to stop at, m.
        lateral_gain: X / Y gain, 1/s.
        range_gain: Z gain, 1/s. A proportional law leaves a steady error of the disturbance
            velocity over the gain (wind of 0.05 m/s: 1 cm at 5/s), so the gains are as high
            as the loop's delays allow once ``lead_s`` advances the phase: measured in the
            closed-loop simulator (vehicle response 0.3 s, actuation latency 0.1 s, 10 Hz
            images, the ``~/target`` filter), 2.4 / 1.2 had raised the success rate from 65 to
            85 % over 20 seeds against 1.2 / 0.6; 5.0 / 2.4 with ``lead_s`` 0.1 and
            ``integral_zone_m`` 0.1 raised the stress profile from 35 to 68 % (selection seeds
            100-139, in process; docs/closing_the_loop.md, *Gusts and the range after a
            loss*). A vehicle with a slower response or more latency needs lower gains.
        max_lateral_speed_mps: bound of the X-Y speed (vector norm), m/s.
        max_approach_speed_mps: bound of the Z speed, forward and backward, m/s.
        max_accel_mps2: bound of the command's change per second (vector norm), m/s^2.
        low_confidence_scale: factor of both speed bounds while ``low_confidence``.
        stale_after_s: an estimate older than this stops the vehicle, s.
        hold_tolerance_m: within this of the goal in range and laterally: ``holding``, m.
        first_step_s: time step assumed for the acceleration bound of the first command after
            a stop, s (there is no previous command time).
        low_confidence_forward_scale: factor of the forward (``+Z``) speed bound while
            ``low_confidence`` or ``reacquired``, on top of ``low_confidence_scale`` (0: no
            approach on a doubtful box; centring and backing off go on).
        range_sigma_ref: relative range uncertainty ``sigma_Z / Z`` up to which the forward
            bound is the full one; above, it shrinks as ``range_sigma_ref / (sigma_Z / Z)``
            (0: off).
        min_ttc_s: time-to-contact threshold of the looming guard, s: no forward command while
            ``tau = s / (ds/dt)`` of the box scale is positive and below it (0: off).
        ttc_gain: weight of each new frame in the running mean of ``d ln s / dt`` (0..1].
        backoff_range_m: on ``lost`` / ``stale`` with the last estimated range below this,
            back off along the optical axis until this range is reached, m (0: off, stop).
        backoff_speed_mps: speed of that back-off, m/s.
        lateral_integral_gain: integral gain on X / Y, 1/s^2 (0: the proportional law; 1.5 with
            ``range_integral_gain`` 0.7 and ``max_integral_speed_mps`` 0.1: 6 of 10 stress
            episodes against 4 of 10 without, seeds 100-109 in process, one candidate). The
            integral of the goal error over ``tracking`` frames cancels a steady wind's error
            (proportional alone: the wind velocity over the gain); frozen on other statuses,
            forgotten on every stop.
        range_integral_gain: the same on Z, 1/s^2.
        max_integral_speed_mps: bound of each axis' integral term, m/s (anti-windup).
        integral_zone_m: an axis' error enters the integral only while it is within this of
            the goal, m (0: always). During the approach the range error is a metre or more:
            integrated, it saturates the range integral, which then carries the vehicle past
            the standoff at ``max_integral_speed_mps`` (conditional integration).
        lead_s: the proportional terms act on the error predicted this far ahead with
            ``~/target``'s velocity, ``error + lead_s * v``, s (0: on the present error; no
            velocity given: the present error). A command acts only after the actuation
            latency and the vehicle's response, so the law without it answers a gust late;
            the lead is the phase advance that lets the gains rise without oscillating.
    """

    standoff_m: float = 0.5
    lateral_gain: float = 5.0
    range_gain: float = 2.4
    max_lateral_speed_mps: float = 0.3
    max_approach_speed_mps: float = 0.3
    max_accel_mps2: float = 1.0
    low_confidence_scale: float = 0.3
    stale_after_s: float = 0.5
    hold_tolerance_m: float = 0.02
    first_step_s: float = 0.1
    low_confidence_forward_scale: float = 0.0
    range_sigma_ref: float = 0.1
    min_ttc_s: float = 2.0
    ttc_gain: float = 0.5
    backoff_range_m: float = 1.0
    backoff_speed_mps: float = 0.1
    lateral_integral_gain: float = 1.5
    range_integral_gain: float = 0.7
    max_integral_speed_mps: float = 0.1
    integral_zone_m: float = 0.1
    lead_s: float = 0.1

    def __post_init__(self) -> None:
        require_finite_non_negative(self)
        if self.standoff_m <= 0 or self.stale_after_s <= 0:
            raise ConfigError('standoff_m and stale_after_s must be positive')
        if self.low_confidence_scale > 1 or self.low_confidence_forward_scale > 1:
            raise ConfigError('low_confidence_scale and low_confidence_forward_scale must be '
                              'in [0, 1]')
        if not 0 < self.ttc_gain <= 1:
            raise ConfigError('ttc_gain must be in (0, 1]')


@dataclass(frozen=True)
class ControllerState:
    """What the law keeps between commands.

    Attributes:
        velocity_mps: the last command ``(3,)``, m/s (zero after a stop).
        stamp_ns: its time, ns (None after a stop or at start).
        last_range_m: the range of the last estimate acted on, m (None: none since start or
            reset); kept through stops for the back-off.
        last_estimate_ns: its time, ns.
        scale: the last box scale seen by :func:`looming` (any unit; None: none).
        scale_stamp_ns: its time, ns.
        expansion_per_s: running mean of ``d ln s / dt``, 1/s (None: not measured yet).
        integral_ms: integral of the goal error ``(3,)`` over ``tracking`` frames, m s
            (zero after a stop).
    """

    velocity_mps: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    stamp_ns: Optional[int] = None
    last_range_m: Optional[float] = None
    last_estimate_ns: Optional[int] = None
    scale: Optional[float] = None
    scale_stamp_ns: Optional[int] = None
    expansion_per_s: Optional[float] = None
    integral_ms: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))

    @property
    def ttc_s(self) -> float:
        """Time to contact from the looming, ``1 / (d ln s / dt)``, s (inf when not closing)."""
        rate = self.expansion_per_s
        return 1.0 / rate if rate is not None and rate > 0 else math.inf


@dataclass(frozen=True)
class Command:
    """One command: the camera's linear velocity ``(3,)`` m/s, its mode, the goal error (m)."""

    velocity_mps: np.ndarray
    mode: Mode
    error_m: np.ndarray


def stop(mode: Mode, state: Optional[ControllerState] = None) -> Tuple[ControllerState, Command]:
    """The zero command of a stop (``lost``, ``stale``, ``idle``) and the state after it.

    The last range and the looming of ``state`` are kept (``idle`` and a reset forget them:
    pass no state).
    """
    kept = {} if state is None else {'last_range_m': state.last_range_m,
                                     'last_estimate_ns': state.last_estimate_ns}
    return ControllerState(**kept), Command(np.zeros(3), mode, np.full(3, math.nan))


def looming(state: ControllerState, config: ControllerConfig, box_scale: Optional[float],
            stamp_ns: int) -> ControllerState:
    """``state`` with the box scale of the frame at ``stamp_ns`` in its expansion rate.

    ``box_scale`` is the box's scale in any fixed unit (``~/scale``'s ``x``, or ``sqrt(w h)``
    in px); None or a non-positive value forgets the looming (a ``lost`` frame's box says
    nothing about the target). The rate is the running mean (``ttc_gain``) of
    ``ln(s / s_prev) / dt``.
    """
    if box_scale is None or not math.isfinite(box_scale) or box_scale <= 0:
        return dataclasses.replace(state, scale=None, scale_stamp_ns=None,
                                   expansion_per_s=None)
    stamp_ns = int(stamp_ns)
    rate = state.expansion_per_s
    if state.scale is not None and state.scale_stamp_ns is not None:
        dt = (stamp_ns - state.scale_stamp_ns) * 1e-9
        if dt <= 0:
            return state
        measured = math.log(box_scale / state.scale) / dt
        rate = measured if rate is None else rate + config.ttc_gain * (measured - rate)
    return dataclasses.replace(state, scale=float(box_scale), scale_stamp_ns=stamp_ns,
                               expansion_per_s=rate)


def _blind(state: ControllerState, config: ControllerConfig, mode: Mode,
           now_ns: int) -> Tuple[ControllerState, Command]:
    """``lost`` / ``stale``: back off along ``-Z`` while near the target, else stop."""
    new_state, cmd = stop(mode, state)
    if (config.backoff_range_m <= 0 or config.backoff_speed_mps <= 0
            or state.last_range_m is None or state.last_estimate_ns is None):
        return new_state, cmd
    backed_m = config.backoff_speed_mps * max(0.0, (now_ns - state.last_estimate_ns) * 1e-9)
    if state.last_range_m + backed_m >= config.backoff_range_m:
        return new_state, cmd
    velocity = np.array([0.0, 0.0, -config.backoff_speed_mps])
    return (dataclasses.replace(new_state, velocity_mps=velocity, stamp_ns=int(now_ns)),
            Command(velocity, Mode.BACKING_OFF, cmd.error_m))


def command(state: ControllerState, config: ControllerConfig,
            position_m: Optional[Sequence[float]], tracker_status: str,
            estimate_stamp_ns: Optional[int], now_ns: int,
            range_sigma_m: Optional[float] = None,
            velocity_mps: Optional[Sequence[float]] = None) -> Tuple[ControllerState, Command]:
    """The command at ``now_ns`` for the estimate ``position_m`` taken at ``estimate_stamp_ns``.

    ``tracker_status`` is the tracker's (``tracking``, ``low_confidence``, ``reacquired``,
    ``lost``, ``idle``); ``range_sigma_m`` the estimate's range standard deviation, m (None:
    the range-uncertainty bound is not applied); ``velocity_mps`` the estimate's relative
    velocity ``(3,)`` m/s, for ``lead_s`` (None or non-finite: no lead). The looming guard uses
    ``state``'s
    expansion rate (:func:`looming`, called by the caller with each frame's box scale).
    Returns the new state and the command; ``state`` is not modified.
    """
    if tracker_status == 'lost':
        return _blind(state, config, Mode.LOST, now_ns)
    if tracker_status not in TRACKED_STATUSES or position_m is None:
        return stop(Mode.IDLE)
    if estimate_stamp_ns is None or (now_ns - estimate_stamp_ns) * 1e-9 > config.stale_after_s:
        return _blind(state, config, Mode.STALE, now_ns)
    x, y, z = (float(v) for v in position_m)
    if not all(math.isfinite(v) for v in (x, y, z)):
        return _blind(state, config, Mode.STALE, now_ns)
    error = np.array([x, y, z - config.standoff_m])
    ahead = error
    if config.lead_s > 0 and velocity_mps is not None:
        velocity = np.asarray(velocity_mps, np.float64).reshape(3)
        if np.all(np.isfinite(velocity)):
            ahead = error + config.lead_s * velocity
    wanted = np.array([config.lateral_gain, config.lateral_gain, config.range_gain]) * ahead
    slowed = tracker_status != 'tracking'
    integral = state.integral_ms
    gains = np.array([config.lateral_integral_gain, config.lateral_integral_gain,
                      config.range_integral_gain])
    if np.any(gains > 0):
        if not slowed and state.stamp_ns is not None:
            zone = config.integral_zone_m
            inside = np.abs(error) <= zone if zone > 0 else np.ones(3, bool)
            integral = integral + np.where(inside, error, 0.0) * max(
                0.0, (now_ns - state.stamp_ns) * 1e-9)
        bound = config.max_integral_speed_mps
        with np.errstate(divide='ignore', invalid='ignore'):
            limit_ms = np.where(gains > 0, bound / np.where(gains > 0, gains, 1.0), 0.0)
        integral = np.clip(integral, -limit_ms, limit_ms)
        wanted = wanted + gains * integral
    scale = config.low_confidence_scale if slowed else 1.0
    lateral_limit = config.max_lateral_speed_mps * scale
    lateral = math.hypot(wanted[0], wanted[1])
    if lateral > lateral_limit:
        wanted[:2] *= lateral_limit / lateral
    limit = config.max_approach_speed_mps * scale
    forward_limit = limit * (config.low_confidence_forward_scale if slowed else 1.0)
    if (config.range_sigma_ref > 0 and range_sigma_m is not None and z > 0
            and math.isfinite(range_sigma_m) and range_sigma_m / z > config.range_sigma_ref):
        forward_limit *= config.range_sigma_ref / (range_sigma_m / z)
    guarded = config.min_ttc_s > 0 and state.ttc_s < config.min_ttc_s
    if guarded:
        forward_limit = 0.0
    wanted[2] = min(max(wanted[2], -limit), forward_limit)
    dt = (config.first_step_s if state.stamp_ns is None
          else max(0.0, (now_ns - state.stamp_ns) * 1e-9))
    change = wanted - state.velocity_mps
    step = float(np.linalg.norm(change))
    if step > config.max_accel_mps2 * dt:
        wanted = state.velocity_mps + change * (config.max_accel_mps2 * dt / step)
    if guarded and error[2] > 0:
        mode = Mode.TTC_GUARD
    elif slowed:
        mode = Mode.SLOWED
    elif (abs(error[2]) <= config.hold_tolerance_m
          and math.hypot(x, y) <= config.hold_tolerance_m):
        mode = Mode.HOLDING
    else:
        mode = Mode.APPROACHING
    new_state = dataclasses.replace(state, velocity_mps=wanted, stamp_ns=int(now_ns),
                                    last_range_m=z, last_estimate_ns=int(estimate_stamp_ns),
                                    integral_ms=integral)
    return new_state, Command(wanted, mode, error)


__all__ = ['Command', 'ControllerConfig', 'ControllerState', 'Mode', 'STOPPED_MODES',
           'TRACKED_STATUSES', 'command', 'looming', 'stop']
