"""The reference approach controller node: ``~/target`` and ``~/status`` in, a velocity out.

A thin ROS wrapper of :mod:`siamsa_core.control.controller` (``msg_conventions.md``, *The node
siamsa_approach_controller*). One command per tracker frame, computed when both the frame's
``target`` (``nav_msgs/Odometry``) and its ``status`` have arrived (a ``lost`` / ``idle``
status alone gives the zero command at once), stamped with that frame's stamp and frame; a
watchdog timer publishes the zero command (``stale``) when no estimate newer than
``stale_after_s`` is left, by the node's clock (ROS time: ``use_sim_time`` follows ``/clock``).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from siamsa_core.control import controller as law
from siamsa_core.errors import ConfigError
from siamsa_ros.conversions import stamp_to_ns
from siamsa_ros.node import OUTPUT_QOS
from siamsa_ros.params import ParamSpec, _descriptor
from siamsa_ros.spin import spin_node

NODE_NAME = 'siamsa_approach_controller'
MODE_LEVELS = {law.Mode.APPROACHING: DiagnosticStatus.OK, law.Mode.HOLDING: DiagnosticStatus.OK,
               law.Mode.SLOWED: DiagnosticStatus.WARN, law.Mode.IDLE: DiagnosticStatus.STALE,
               law.Mode.LOST: DiagnosticStatus.ERROR, law.Mode.STALE: DiagnosticStatus.ERROR,
               law.Mode.BACKING_OFF: DiagnosticStatus.ERROR,
               law.Mode.TTC_GUARD: DiagnosticStatus.WARN}
_DEFAULTS = law.ControllerConfig()
# The controller's parameters (msg_conventions.md lists the same rows); the ranges are checked
# again by ControllerConfig.
PARAMETERS = (
    ParamSpec('standoff_m', _DEFAULTS.standoff_m, 'range to stop at', 'm', minimum=0.01,
              maximum=100.0),
    ParamSpec('lateral_gain', _DEFAULTS.lateral_gain, 'X / Y gain: lateral speed per metre of '
              'lateral error', '1/s', minimum=0.0, maximum=20.0),
    ParamSpec('range_gain', _DEFAULTS.range_gain, 'Z gain: forward speed per metre beyond the '
              'standoff', '1/s', minimum=0.0, maximum=20.0),
    ParamSpec('max_lateral_speed_mps', _DEFAULTS.max_lateral_speed_mps, 'bound of the X-Y speed '
              '(vector norm)', 'm/s', minimum=0.0, maximum=20.0),
    ParamSpec('max_approach_speed_mps', _DEFAULTS.max_approach_speed_mps, 'bound of the Z '
              'speed, forward and backward', 'm/s', minimum=0.0, maximum=20.0),
    ParamSpec('max_accel_mps2', _DEFAULTS.max_accel_mps2, 'bound of the change of the command '
              'per second (vector norm)', 'm/s^2', minimum=0.0, maximum=100.0),
    ParamSpec('low_confidence_scale', _DEFAULTS.low_confidence_scale, 'factor of both speed '
              'bounds while the tracker reports low_confidence', minimum=0.0, maximum=1.0),
    ParamSpec('stale_after_s', _DEFAULTS.stale_after_s, 'an estimate older than this (by the '
              'node clock) stops the vehicle', 's', minimum=0.01, maximum=60.0),
    ParamSpec('hold_tolerance_m', _DEFAULTS.hold_tolerance_m, 'within this of the goal in '
              'range and laterally the mode is holding', 'm', minimum=0.0, maximum=10.0),
    ParamSpec('low_confidence_forward_scale', _DEFAULTS.low_confidence_forward_scale, 'factor '
              'of the forward (+Z) speed bound while the tracker reports low_confidence or '
              'reacquired (0: no approach on a doubtful box; centring and backing off go on)',
              minimum=0.0, maximum=1.0),
    ParamSpec('range_sigma_ref', _DEFAULTS.range_sigma_ref, 'relative range standard deviation '
              'sigma_Z / Z of ~/target up to which the forward bound is the full one; above, it '
              'shrinks as range_sigma_ref / (sigma_Z / Z); 0 = off', minimum=0.0, maximum=10.0),
    ParamSpec('min_ttc_s', _DEFAULTS.min_ttc_s, 'time-to-contact guard: no forward command '
              'while tau = s / (ds/dt) of the tracker\'s ~/scale is positive and below this, '
              'whatever the range estimate says; 0 = off', 's', minimum=0.0, maximum=100.0),
    ParamSpec('ttc_gain', _DEFAULTS.ttc_gain, 'weight of each frame in the running mean of '
              'd ln s / dt', minimum=0.01, maximum=1.0),
    ParamSpec('backoff_range_m', _DEFAULTS.backoff_range_m, 'on lost / stale with the last '
              'estimated range below this, back off along the optical axis until this range '
              '(dead reckoning) instead of hovering blind; 0 = off (stop)', 'm', minimum=0.0,
              maximum=100.0),
    ParamSpec('backoff_speed_mps', _DEFAULTS.backoff_speed_mps, 'speed of that back-off', 'm/s',
              minimum=0.0, maximum=5.0),
    ParamSpec('lateral_integral_gain', _DEFAULTS.lateral_integral_gain, 'integral gain on X / '
              'Y (the integral of the goal error over tracking frames cancels a steady wind\'s '
              'error; frozen on other statuses, forgotten on every stop); 0 = the proportional '
              'law', '1/s^2', minimum=0.0, maximum=20.0),
    ParamSpec('range_integral_gain', _DEFAULTS.range_integral_gain, 'the same on Z', '1/s^2',
              minimum=0.0, maximum=20.0),
    ParamSpec('max_integral_speed_mps', _DEFAULTS.max_integral_speed_mps, 'bound of each '
              'axis\' integral term (anti-windup)', 'm/s', minimum=0.0, maximum=5.0),
    ParamSpec('integral_zone_m', _DEFAULTS.integral_zone_m, 'an axis\' error enters the '
              'integral only while within this of the goal (the approach does not wind it '
              'up); 0 = always', 'm', minimum=0.0, maximum=100.0),
    ParamSpec('lead_s', _DEFAULTS.lead_s, 'the proportional terms act on the error predicted '
              'this far ahead with ~/target\'s velocity (latency compensation); 0 = the present '
              'error', 's', minimum=0.0, maximum=5.0),
    ParamSpec('watchdog_hz', 10.0, 'rate of the staleness check', 'Hz', minimum=0.1,
              maximum=1000.0),
)
PARAMETER_NAMES = tuple(p.name for p in PARAMETERS)


@dataclass
class _Frame:
    """What arrived for one tracker frame (by image stamp)."""

    status: Optional[str] = None
    position_m: Optional[Tuple[float, float, float]] = None
    range_sigma_m: Optional[float] = None
    velocity_mps: Optional[Tuple[float, float, float]] = None
    scale: Optional[float] = None
    header: object = None
    done: bool = False


class ApproachControllerNode(Node):
    """``siamsa_approach_controller``: servo to a standoff range on the tracker's ``~/target``."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        from rclpy.exceptions import ParameterException

        values = {}
        for spec in PARAMETERS:
            try:
                values[spec.name] = self.declare_parameter(spec.name, spec.default,
                                                           _descriptor(spec)).value
            except ParameterException as exc:
                raise ConfigError(f'parameter {spec.name}: {exc}') from None
        watchdog_hz = values.pop('watchdog_hz')
        self.config = law.ControllerConfig(**values)
        self._state = law.ControllerState()
        self._frames: Dict[int, _Frame] = {}
        self._latest_ns: Optional[int] = None
        self._latest_header = None
        self.mode = law.Mode.IDLE
        self._cmd_pub = self.create_publisher(TwistStamped, '~/cmd_vel', OUTPUT_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, '~/status', OUTPUT_QOS)
        self.create_subscription(Odometry, 'siamsa_tracker/target', self._on_target, OUTPUT_QOS)
        self.create_subscription(Vector3Stamped, 'siamsa_tracker/scale', self._on_scale,
                                 OUTPUT_QOS)
        self.create_subscription(DiagnosticArray, 'siamsa_tracker/status', self._on_status,
                                 OUTPUT_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(1.0 / watchdog_hz, self._on_watchdog)
        self.get_logger().info(f'approach controller: standoff {self.config.standoff_m} m')

    # -- inputs ---------------------------------------------------------------------------
    def _frame(self, stamp_ns: int) -> _Frame:
        frame = self._frames.setdefault(stamp_ns, _Frame())
        while len(self._frames) > 20:  # frames whose other half never came
            self._frames.pop(min(self._frames))
        return frame

    def _on_target(self, msg: Odometry) -> None:
        p = msg.pose.pose.position
        frame = self._frame(stamp_to_ns(msg.header.stamp))
        frame.position_m, frame.header = (p.x, p.y, p.z), msg.header
        variance = float(msg.pose.covariance[14])  # row-major 6x6: (z, z)
        frame.range_sigma_m = math.sqrt(variance) if variance >= 0 else None
        v = msg.twist.twist.linear
        frame.velocity_mps = (v.x, v.y, v.z)
        self._try(stamp_to_ns(msg.header.stamp))

    def _on_scale(self, msg: Vector3Stamped) -> None:
        # The tracker publishes ~/scale before that frame's ~/status (its answer, always last).
        self._frame(stamp_to_ns(msg.header.stamp)).scale = float(msg.vector.x)

    def _on_status(self, msg: DiagnosticArray) -> None:
        if not msg.status:
            return
        values = {kv.key: kv.value for kv in msg.status[0].values}
        stamp = stamp_to_ns(msg.header.stamp)
        frame = self._frame(stamp)
        frame.status = values.get('status', '')
        if frame.header is None:
            frame.header = msg.header
        self._try(stamp)

    def _try(self, stamp_ns: int) -> None:
        frame = self._frames[stamp_ns]
        if frame.done or frame.status is None:
            return
        tracking = frame.status in law.TRACKED_STATUSES
        if tracking and frame.position_m is None:
            return  # its ~/target is on the way
        frame.done = True
        if tracking:
            self._latest_ns, self._latest_header = stamp_ns, frame.header
        # Looming from the box scale of tracked frames only (a lost or re-locked box is not a
        # continuation of the one before).
        self._state = law.looming(self._state, self.config,
                                  frame.scale if frame.status in ('tracking', 'low_confidence')
                                  else None, stamp_ns)
        self._state, cmd = law.command(self._state, self.config, frame.position_m,
                                       frame.status, stamp_ns if tracking else None,
                                       self._now_ns(), range_sigma_m=frame.range_sigma_m,
                                       velocity_mps=frame.velocity_mps)
        self._publish(frame.header, cmd)

    def _on_watchdog(self) -> None:
        if self.mode in law.STOPPED_MODES:
            return
        if (self._latest_ns is None
                or (self._now_ns() - self._latest_ns) * 1e-9 > self.config.stale_after_s):
            # a stale estimate near the target backs off (published at every tick until the
            # back-off range is reached), else one zero command
            self._state, cmd = law.command(self._state, self.config, None, 'lost', None,
                                           self._now_ns())
            if cmd.mode == law.Mode.LOST:
                cmd = law.Command(cmd.velocity_mps, law.Mode.STALE, cmd.error_m)
            self._publish(self._now_header(), cmd)

    def _on_reset(self, request, response):
        self._state, cmd = law.stop(law.Mode.IDLE)  # forgets the last range and the looming
        self._frames.clear()
        self._latest_ns = None
        self._publish(self._now_header(), cmd)
        self.mode = law.Mode.IDLE
        response.success, response.message = True, 'stopped'
        return response

    def _now_header(self) -> Header:
        frame_id = self._latest_header.frame_id if self._latest_header is not None else ''
        return Header(stamp=self.get_clock().now().to_msg(), frame_id=frame_id)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # -- outputs --------------------------------------------------------------------------
    def _publish(self, header, cmd: law.Command) -> None:
        self.mode = cmd.mode
        twist = TwistStamped(header=header)
        twist.twist.linear.x, twist.twist.linear.y, twist.twist.linear.z = (
            float(v) for v in cmd.velocity_mps)
        self._cmd_pub.publish(twist)
        error = [f'{v:.4f}' if math.isfinite(v) else 'nan' for v in cmd.error_m]
        values = [('mode', cmd.mode.value), ('error_x_m', error[0]), ('error_y_m', error[1]),
                  ('error_range_m', error[2]),
                  ('speed_mps', f'{float(np.linalg.norm(cmd.velocity_mps)):.4f}')]
        entry = DiagnosticStatus(level=MODE_LEVELS[cmd.mode], name=self.get_fully_qualified_name(),
                                 message=cmd.mode.value, hardware_id=str(header.frame_id),
                                 values=[KeyValue(key=k, value=v) for k, v in values])
        self._status_pub.publish(DiagnosticArray(header=header, status=[entry]))


def main(args: Optional[List[str]] = None) -> int:
    """Run the controller until Ctrl-C (exit 0); a bad parameter exits 2 with a message."""
    return spin_node(NODE_NAME, ApproachControllerNode, args=args)


def console_main() -> None:
    """Console-script entry point ``approach_controller``."""
    sys.exit(main())


if __name__ == '__main__':
    console_main()
