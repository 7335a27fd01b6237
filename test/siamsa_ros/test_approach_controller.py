"""The approach controller node in-process: one command per tracker frame, and every stop."""

import math
import os
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from siamsa_core.control.controller import ControllerConfig
from siamsa_ros.approach_controller import PARAMETERS, ApproachControllerNode
from siamsa_ros.node import OUTPUT_QOS
from test.conftest import REPO_ROOT


class Harness:
    """The controller node and a peer publishing the tracker's outputs, in one context."""

    def __init__(self, **overrides):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = ApproachControllerNode(
            context=self.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.peer = rclpy.create_node('peer', context=self.context)
        self.commands, self.modes = [], []
        self.peer.create_subscription(TwistStamped, '/siamsa_approach_controller/cmd_vel',
                                      self.commands.append, OUTPUT_QOS)
        self.peer.create_subscription(
            DiagnosticArray, '/siamsa_approach_controller/status',
            lambda msg: self.modes.append(msg.status[0].message), OUTPUT_QOS)
        self.target = self.peer.create_publisher(Odometry, '/siamsa_tracker/target', OUTPUT_QOS)
        self.status = self.peer.create_publisher(DiagnosticArray, '/siamsa_tracker/status',
                                                 OUTPUT_QOS)
        self.scale = self.peer.create_publisher(Vector3Stamped, '/siamsa_tracker/scale',
                                                OUTPUT_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.spin_until(lambda: self.target.get_subscription_count() > 0
                        and self.status.get_subscription_count() > 0
                        and self.scale.get_subscription_count() > 0)

    def spin_until(self, condition, timeout_s=10.0):
        deadline = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def frame(self, stamp_ns, status, position=None, scale=None, range_sigma_m=0.0,
              velocity=(0.0, 0.0, 0.0)):
        """Publish one tracker frame: its ~/scale and ~/target (when given, with the relative
        ``velocity`` m/s in its twist), then its ~/status."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        if scale is not None:
            box = Vector3Stamped()
            box.header.stamp.sec, box.header.stamp.nanosec = sec, nanosec
            box.vector.x = float(scale)
            self.scale.publish(box)
        if position is not None:
            msg = Odometry()
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            msg.header.frame_id = 'camera_optical_frame'
            p = msg.pose.pose.position
            p.x, p.y, p.z = position
            covariance = [0.0] * 36
            covariance[14] = range_sigma_m ** 2
            msg.pose.covariance = covariance
            v = msg.twist.twist.linear
            v.x, v.y, v.z = velocity
            self.target.publish(msg)
        diag = DiagnosticArray(status=[DiagnosticStatus(
            message=status, values=[KeyValue(key='status', value=status)])])
        diag.header.stamp.sec, diag.header.stamp.nanosec = sec, nanosec
        diag.header.frame_id = 'camera_optical_frame'
        self.status.publish(diag)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def harness():
    created = []

    def make(**overrides):
        created.append(Harness(**overrides))
        return created[-1]

    yield make
    for h in created:
        h.close()


def _now_ns(h):
    return h.node.get_clock().now().nanoseconds


def test_one_command_per_frame_with_the_frame_header(harness):
    h = harness(max_accel_mps2=100.0)
    stamp = _now_ns(h)
    h.frame(stamp, 'tracking', (0.04, -0.02, 1.5))
    assert h.spin_until(lambda: len(h.commands) == 1)
    cmd = h.commands[0]
    assert (cmd.header.stamp.sec * 10**9 + cmd.header.stamp.nanosec) == stamp
    assert cmd.header.frame_id == 'camera_optical_frame'
    v = cmd.twist.linear
    gain = ControllerConfig().lateral_gain
    assert (v.x, v.y, v.z) == pytest.approx((gain * 0.04, -gain * 0.02, 0.3))  # z: 0.3 m/s limit
    assert h.spin_until(lambda: h.modes == ['approaching'])
    h.spin_until(lambda: False, 0.2)  # 100 m/s^2 over 0.2 s: the change is not limited
    h.frame(stamp + 100_000_000, 'low_confidence', (0.0, 0.0, 1.5))
    assert h.spin_until(lambda: len(h.commands) == 2)
    assert h.commands[1].twist.linear.z == 0.0  # no approach on low confidence
    h.frame(stamp + 200_000_000, 'lost')
    assert h.spin_until(lambda: len(h.commands) == 3)
    v = h.commands[2].twist.linear
    assert (v.x, v.y, v.z) == (0.0, 0.0, 0.0)
    assert h.spin_until(lambda: h.modes[-1] == 'lost')


def test_the_lead_uses_the_targets_twist(harness):
    h = harness(max_accel_mps2=100.0, lateral_gain=2.0, range_gain=1.0, lead_s=0.5,
                lateral_integral_gain=0.0, range_integral_gain=0.0, min_ttc_s=0.0)
    stamp = _now_ns(h)
    # the target drifts left at 0.04 m/s and closes at 0.1 m/s: the error 0.5 s ahead
    h.frame(stamp, 'tracking', (0.05, 0.0, 0.7), velocity=(-0.04, 0.0, -0.1))
    assert h.spin_until(lambda: len(h.commands) == 1)
    v = h.commands[0].twist.linear
    assert (v.x, v.y, v.z) == pytest.approx((2.0 * 0.03, 0.0, 1.0 * 0.15))


def test_the_envelope_on_the_node_looming_range_sigma_and_backing_off(harness):
    h = harness(max_accel_mps2=100.0, ttc_gain=1.0, backoff_speed_mps=0.1)
    stamp = _now_ns(h)
    h.frame(stamp, 'tracking', (0.0, 0.0, 2.0), scale=1.0, range_sigma_m=0.8)
    assert h.spin_until(lambda: len(h.commands) == 1)
    assert h.commands[0].twist.linear.z == pytest.approx(0.3 * 0.1 / 0.4)  # sigma_Z/Z 0.4
    # the box grows 10 % in 0.1 s (tau about 1 s): no forward command, whatever Z says
    h.frame(stamp + 100_000_000, 'tracking', (0.0, 0.0, 2.0), scale=1.1)
    assert h.spin_until(lambda: len(h.commands) == 2)
    assert h.commands[1].twist.linear.z == 0.0
    assert h.spin_until(lambda: h.modes[-1] == 'ttc_guard')
    # lost at 0.6 m (below backoff_range_m 1.0): back off along -Z
    h.frame(stamp + 200_000_000, 'tracking', (0.0, 0.0, 0.6), scale=1.1)
    assert h.spin_until(lambda: len(h.commands) == 3)
    h.frame(stamp + 300_000_000, 'lost')
    assert h.spin_until(lambda: len(h.commands) >= 4)
    assert h.commands[3].twist.linear.z == pytest.approx(-0.1)
    assert h.spin_until(lambda: 'backing_off' in h.modes)


def test_stale_estimates_stop_the_vehicle(harness):
    h = harness(stale_after_s=0.2, watchdog_hz=20.0)
    h.frame(_now_ns(h), 'tracking', (0.0, 0.0, 2.0))
    assert h.spin_until(lambda: len(h.commands) == 1)
    assert h.commands[0].twist.linear.z > 0
    # no new frame: the watchdog publishes a zero command once, mode stale
    assert h.spin_until(lambda: len(h.commands) == 2, 3.0)
    assert h.commands[1].twist.linear.z == 0.0
    assert h.spin_until(lambda: h.modes[-1] == 'stale')
    h.spin_until(lambda: False, 0.3)
    assert len(h.commands) == 2
    # an estimate that is already old when it arrives is stale too
    h.frame(_now_ns(h) - 1_000_000_000, 'tracking', (0.0, 0.0, 2.0))
    assert h.spin_until(lambda: len(h.commands) == 3)
    assert h.commands[2].twist.linear.z == 0.0
    assert h.spin_until(lambda: len(h.modes) == 3 and h.modes[-1] == 'stale')


def test_reset_stops_and_the_next_frame_starts_again(harness):
    h = harness()
    h.frame(_now_ns(h), 'tracking', (0.0, 0.0, 2.0))
    assert h.spin_until(lambda: len(h.commands) == 1)
    response = h.node._on_reset(Trigger.Request(), Trigger.Response())
    assert response.success
    assert h.spin_until(lambda: len(h.commands) == 2)
    assert h.commands[1].twist.linear.z == 0.0
    assert h.spin_until(lambda: h.modes[-1] == 'idle')
    h.frame(_now_ns(h), 'tracking', (0.0, 0.0, 2.0))
    assert h.spin_until(lambda: len(h.commands) == 3)
    assert h.commands[2].twist.linear.z == pytest.approx(0.1)  # ramped from zero again


def test_a_status_waits_for_its_target_and_bad_parameters_fail():
    h = Harness()
    try:
        stamp = _now_ns(h)
        h.frame(stamp, 'tracking')  # status first, no target yet
        h.spin_until(lambda: False, 0.3)
        assert h.commands == []
        h.frame(stamp, 'tracking', (0.0, 0.0, 2.0))
        assert h.spin_until(lambda: len(h.commands) == 1)
    finally:
        h.close()
    from siamsa_core.errors import ConfigError

    with pytest.raises(ConfigError):
        Harness(low_confidence_scale=0.0, standoff_m=0.01, stale_after_s=0.01,
                hold_tolerance_m=math.inf)


def test_msg_conventions_documents_the_controller():
    with open(os.path.join(REPO_ROOT, 'msg_conventions.md'), encoding='utf-8') as handle:
        text = handle.read()
    for spec in PARAMETERS:
        assert f'| `{spec.name}` | `{spec.default!r}` |' in text, spec.name
    for topic in ('~/cmd_vel', 'siamsa_tracker/target', 'siamsa_tracker/status'):
        assert f'`{topic}`' in text, topic
