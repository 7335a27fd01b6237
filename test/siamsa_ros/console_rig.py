"""A live rig for the console: tracker and console as real processes, a camera publishing
800x600 frames at a fixed rate (stamps = wall clock, so a browser on this machine can time
them), and a recorder of the tracker's ``~/status`` over DDS. Used by the browser test and by
``scripts/console_benchmark.py``."""

import re
import threading
import time

import cv2
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from siamsa_ros.node import OUTPUT_QOS
from test.siamsa_ros.processes import NodeProcess
from test.siamsa_ros.rostest_utils import make_camera_info, make_image

URL_PATTERN = re.compile(r'console: (http://\S+/)')
TARGET_SIZE_PX = 70


def target_xy(t_s, width=800, height=600):
    """Top-left corner of the camera's target at ``t_s`` s: a slow ellipse (about 20 px/s)."""
    return (int(width / 2 - TARGET_SIZE_PX / 2 + 60 * np.cos(t_s / 3)),
            int(height / 2 - TARGET_SIZE_PX / 2 + 40 * np.sin(t_s / 3)))


def camera_frame(t_s, background, width=800, height=600):
    """A frame: the fixed textured ``background`` with a two-colour target at ``target_xy``."""
    image = background.copy()
    x, y = target_xy(t_s, width, height)
    image[y:y + TARGET_SIZE_PX, x:x + TARGET_SIZE_PX] = (40, 200, 240)
    image[y + 20:y + 50, x + 20:x + 50] = (200, 60, 40)
    return image


class Camera(threading.Thread):
    """Publishes ``bgr8`` frames on ``/image_raw`` (and ``/camera_info``, fx = 700 px) at
    ``rate_hz`` until :meth:`stop`; with ``compressed`` also JPEG (quality 80) on
    ``/image_raw/compressed`` while someone subscribes to it, as image_transport's compressed
    plugin does."""

    def __init__(self, node, rate_hz=10.0, width=800, height=600, compressed=False):
        super().__init__(daemon=True, name='camera')
        self.pub = node.create_publisher(Image, '/image_raw', 10)
        self.compressed_pub = (node.create_publisher(CompressedImage, '/image_raw/compressed', 10)
                               if compressed else None)
        self.encode_s, self.encoded = 0.0, 0  # JPEG encoding for the compressed topic
        self.info_pub = node.create_publisher(CameraInfo, '/camera_info', 10)
        self.info = make_camera_info(700.0, 700.0, (width - 1) / 2, (height - 1) / 2, width,
                                     height)
        self.rate_hz, self.width, self.height = rate_hz, width, height
        # A smooth, seeded background (blurred noise): scenery, not a texture that the
        # tracker could prefer to the target.
        rng = np.random.default_rng(0)
        noise = rng.normal(0.0, 1.0, size=(height, width, 3)).astype(np.float32)
        blurred = cv2.GaussianBlur(noise, (0, 0), 12)
        self.background = np.clip(60 + blurred * (25 / blurred.std()), 0, 255).astype(np.uint8)
        self.t0 = time.monotonic()
        self.sent = 0
        self.times_s = {}  # stamp (ns) -> the target's time, for the last frames
        self._halt = threading.Event()

    def current_target_xy(self):
        """The target's corner in the frame being published now."""
        return target_xy(time.monotonic() - self.t0, self.width, self.height)

    def target_at(self, stamp_ns):
        """The target's corner in the frame published with ``stamp_ns``."""
        return target_xy(self.times_s[int(stamp_ns)], self.width, self.height)

    def run(self):
        period = 1.0 / self.rate_hz
        next_s = time.monotonic()
        while not self._halt.is_set():
            t_s = time.monotonic() - self.t0
            frame = camera_frame(t_s, self.background, self.width, self.height)
            stamp_ns = time.time_ns()
            self.info.header.stamp.sec, self.info.header.stamp.nanosec = divmod(
                stamp_ns, 1_000_000_000)
            self.info_pub.publish(self.info)
            self.times_s[stamp_ns] = t_s
            if len(self.times_s) > 200:
                del self.times_s[min(self.times_s)]
            self.pub.publish(make_image(frame, stamp_ns))
            if self.compressed_pub is not None and self.compressed_pub.get_subscription_count():
                start = time.perf_counter()
                message = CompressedImage(format='bgr8; jpeg compressed bgr8', data=cv2.imencode(
                    '.jpg', frame, [cv2.IMWRITE_JPEG_QUALITY, 80])[1].tobytes())
                message.header.stamp.sec, message.header.stamp.nanosec = divmod(
                    stamp_ns, 1_000_000_000)
                self.encode_s += time.perf_counter() - start
                self.encoded += 1
                self.compressed_pub.publish(message)
            self.sent += 1
            next_s += period
            self._halt.wait(max(0.0, next_s - time.monotonic()))

    def stop(self):
        """Stop publishing."""
        self._halt.set()
        self.join(timeout=5)


class StatusRecorder(Node):
    """Keeps ``(status, step_ms)`` of every ``/siamsa_tracker/status`` message."""

    def __init__(self, context):
        super().__init__('status_recorder', context=context)
        self.statuses = []
        self.create_subscription(DiagnosticArray, '/siamsa_tracker/status', self._on_status,
                                 OUTPUT_QOS)

    def _on_status(self, msg):
        values = {kv.key: kv.value for kv in msg.status[0].values}
        self.statuses.append((msg.status[0].message, float(values.get('step_ms', 'nan'))))

    def latest(self):
        """The latest status, or None."""
        return self.statuses[-1][0] if self.statuses else None


class RosSide:
    """A private rclpy context with the camera and the recorder, spun in a thread."""

    def __init__(self, rate_hz=10.0, compressed=False):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('camera', context=self.context)
        self.recorder = StatusRecorder(self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.recorder)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True, name='spin')
        self.spinner.start()
        self.camera = Camera(self.node, rate_hz, compressed=compressed)

    def wait_for(self, condition, timeout_s, poll_s=0.05):
        """Wait until ``condition()`` holds (True) or the deadline passes (False)."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            time.sleep(poll_s)
        return True

    def close(self):
        """Stop the camera, the spinning thread and the context."""
        if self.camera.is_alive():
            self.camera.stop()
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.recorder.destroy_node()
        rclpy.try_shutdown(context=self.context)


def console_url(process, timeout_s=60.0):
    """The URL the console process announced in its log."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        match = URL_PATTERN.search(process.log())
        if match:
            return match.group(1)
        if process.proc.poll() is not None:
            break
        time.sleep(0.1)
    raise AssertionError('the console announced no URL:\n' + process.log())


def start_console(command, log_path, env):
    """Start the console process; returns ``(NodeProcess, url)``."""
    process = NodeProcess(command, log_path, env)
    try:
        return process, console_url(process)
    except BaseException:
        process.__exit__(None, None, None)
        raise
