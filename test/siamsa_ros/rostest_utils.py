"""Helpers for in-process node tests: a private rclpy context and a recording peer node."""

import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PolygonStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, RegionOfInterest

from siamsa_ros.conversions import stamp_to_ns
from siamsa_ros.node import OUTPUT_QOS, TrackerNode

TARGET_TOPICS = {'bbox': PolygonStamped, 'position': PointStamped, 'scale': Vector3Stamped,
                 'status': DiagnosticArray, 'target': Odometry}


def make_image(image_bgr, stamp_ns, encoding='bgr8', frame_id='camera_optical_frame'):
    """A ``sensor_msgs/Image`` of a BGR array (converted to ``encoding``: bgr8/rgb8/mono8)."""
    import cv2

    data = image_bgr
    if encoding == 'rgb8':
        data = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2RGB)
    elif encoding == 'mono8':
        data = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
    msg = Image(height=data.shape[0], width=data.shape[1], encoding=encoding,
                step=data.shape[1] * (1 if data.ndim == 2 else data.shape[2]))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg.header.frame_id = frame_id
    msg.data = np.ascontiguousarray(data).tobytes()
    return msg


def make_camera_info(fx, fy, cx, cy, width=640, height=480, stamp_ns=0,
                     frame_id='camera_optical_frame'):
    """A ``sensor_msgs/CameraInfo`` with ``K`` from the intrinsics and no distortion."""
    msg = CameraInfo(width=width, height=height, distortion_model='plumb_bob')
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg.header.frame_id = frame_id
    msg.k = [float(fx), 0.0, float(cx), 0.0, float(fy), float(cy), 0.0, 0.0, 1.0]
    msg.d = [0.0] * 5
    msg.p = [float(fx), 0.0, float(cx), 0.0, 0.0, float(fy), float(cy), 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def make_roi(x, y, w, h):
    """A ``sensor_msgs/RegionOfInterest``."""
    return RegionOfInterest(x_offset=x, y_offset=y, width=w, height=h)


def textured_frame(height=240, width=320, target_xy=(120, 90), size=40, seed=0):
    """A seeded noise background with a bright square target, ``(H, W, 3)`` uint8 BGR."""
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 80, size=(height, width, 3), dtype=np.uint8)
    x, y = target_xy
    image[y:y + size, x:x + size] = (40, 200, 240)
    return image


class Recorder(Node):
    """Subscribes to the node's outputs and keeps them by topic, in arrival order."""

    def __init__(self, context, node_name='siamsa_tracker'):
        super().__init__('recorder', context=context)
        self.received = {name: [] for name in TARGET_TOPICS}
        for name, msg_type in TARGET_TOPICS.items():
            self.create_subscription(msg_type, f'/{node_name}/{name}',
                                     lambda msg, n=name: self.received[n].append(msg),
                                     OUTPUT_QOS)

    def stamps(self, name):
        """Stamps (ns) of the messages received on one output."""
        return [stamp_to_ns(m.header.stamp) for m in self.received[name]]


class InProcess:
    """A private context holding the tracker node, a recorder and publishers, spun together."""

    def __init__(self, overrides):
        from rclpy.parameter import Parameter

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        params = [Parameter(name, value=value) for name, value in overrides.items()]
        try:
            self.node = TrackerNode(context=self.context, parameter_overrides=params)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise
        self.recorder = Recorder(self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.recorder)

    def publisher(self, msg_type, topic, qos=OUTPUT_QOS):
        """A publisher on the recorder node, waiting until the tracker node subscribes."""
        pub = self.recorder.create_publisher(msg_type, topic, qos)
        self.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
        return pub

    def spin_until(self, condition, timeout_s=10.0):
        """Spin both nodes until ``condition()`` holds or the deadline passes; return it."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def close(self):
        """Destroy both nodes and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.recorder.destroy_node()
        rclpy.try_shutdown(context=self.context)
