"""The console's ROS side: a node that watches the tracker's topics and sends it inits / reset.

It subscribes to the camera image (the tracker's own input topic, raw or, with
``image_transport:=compressed``, the camera's compressed stream) and to the tracker's
``~/status``, ``~/bbox`` and ``~/position``; it publishes on the tracker's ``~/init_box`` and
``~/init_point`` and calls its ``~/reset`` service. Nothing else connects the two
(docs/operator.md). Callbacks run in the ROS executor's thread; the web side reads snapshots
under a lock and is woken through :attr:`ConsoleBridge.listeners`.
"""

from __future__ import annotations

import ipaddress
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, Point32, PointStamped, PolygonStamped
from rclpy.node import Node
from sensor_msgs.msg import CompressedImage, Image
from std_srvs.srv import Trigger

from siamsa_core.errors import ConfigError
from siamsa_ros.conversions import (MessageError, compressed_msg_size, compressed_to_bgr,
                                    image_to_bgr, stamp_to_ns)
from siamsa_ros.node import INIT_QOS, OUTPUT_QOS, image_qos
from siamsa_ros.params import (IMAGE_QOS_PROFILES, IMAGE_TRANSPORTS, NODE_NAME, ParamSpec,
                               _descriptor)

CONSOLE_NODE_NAME = 'siamsa_console'
LOOPBACK_HOSTS = ('127.0.0.1', '::1', 'localhost')
MIN_TOKEN_CHARS = 16
TOKEN_ENV = 'SIAMSA_CONSOLE_TOKEN'

CONSOLE_PARAMETERS = (
    ParamSpec('host', '127.0.0.1', 'address the web server listens on; anything but '
              '127.0.0.1 / ::1 / localhost requires a token'),
    ParamSpec('port', 8080, 'TCP port of the web server; 0 = any free port (the URL is '
              'logged)', 'port', minimum=0, maximum=65535),
    ParamSpec('token', '', 'access token (at least 16 characters); every request must carry '
              'it (?token=... on the page URL, then the page sends it); empty: '
              f'${TOKEN_ENV}, else none (loopback only)'),
    ParamSpec('tracker', NODE_NAME, 'the tracker node\'s name, relative to this node\'s '
              'namespace: its topics are <tracker>/status, /bbox, /position, /init_box, '
              '/init_point and its service <tracker>/reset'),
    ParamSpec('image_qos', 'sensor_data', 'QoS of the image subscription (as the tracker\'s '
              'image_qos)', choices=IMAGE_QOS_PROFILES),
    ParamSpec('image_transport', 'raw', 'raw: sensor_msgs/Image on image_raw; compressed: '
              'sensor_msgs/CompressedImage on image_raw/compressed (the camera\'s JPEG stream: '
              'a 30 to 60 kB message over DDS in place of 1.44 MB at 800x600)',
              choices=IMAGE_TRANSPORTS),
    ParamSpec('max_fps', 10.0, 'most images a second sent to the browser (each is JPEG-'
              'encoded once for all browsers)', 'Hz', minimum=0.5, maximum=120.0),
    ParamSpec('max_width_px', 640, 'images wider than this are shrunk by the smallest whole '
              'factor that makes them at most this wide before JPEG encoding (800 -> 400); '
              'display only: the page shows them at the camera\'s size, boxes and clicks stay '
              'in camera image px; 0 = full size', 'px', minimum=0, maximum=8192),
    ParamSpec('jpeg_quality', 80, 'JPEG quality of the images sent to the browser',
              minimum=10, maximum=100),
    ParamSpec('history_s', 20.0, 'seconds of score and X / Y / Z the page plots', 's',
              minimum=1.0, maximum=600.0),
    ParamSpec('nice', 10, 'niceness added to the console process at start (os.nice): on a '
              'saturated CPU the tracker\'s step gets the cores first and the console\'s '
              'images wait; 0 = unchanged', minimum=0, maximum=19),
)


@dataclass(frozen=True)
class ConsoleSettings:
    """The console's parameters, validated (see :data:`CONSOLE_PARAMETERS`)."""

    host: str = '127.0.0.1'
    port: int = 8080
    token: str = ''
    tracker: str = NODE_NAME
    image_qos: str = 'sensor_data'
    image_transport: str = 'raw'
    max_fps: float = 10.0
    max_width_px: int = 640
    jpeg_quality: int = 80
    history_s: float = 20.0
    nice: int = 10

    def __post_init__(self) -> None:
        if self.token and len(self.token) < MIN_TOKEN_CHARS:
            raise ConfigError(f'token must have at least {MIN_TOKEN_CHARS} characters')
        if not is_loopback(self.host) and not self.token:
            raise ConfigError(f'host {self.host!r} is reachable from other machines: set a '
                              f'token (-p token:=... or ${TOKEN_ENV}, at least '
                              f'{MIN_TOKEN_CHARS} characters) or listen on 127.0.0.1')
        if self.image_transport not in IMAGE_TRANSPORTS:
            raise ConfigError(f'image_transport must be one of {IMAGE_TRANSPORTS}, got '
                              f'{self.image_transport!r}')
        if not self.tracker or self.tracker.startswith('~'):
            raise ConfigError(f'tracker must name the tracker node, got {self.tracker!r}')


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (only this machine can connect)."""
    if host in LOOPBACK_HOSTS:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def read_settings(node: Node) -> ConsoleSettings:
    """Declare the console's parameters on ``node`` and return them validated."""
    from rclpy.exceptions import ParameterException

    values = {}
    for spec in CONSOLE_PARAMETERS:
        try:
            parameter = node.declare_parameter(spec.name, spec.default, _descriptor(spec))
        except ParameterException as exc:
            raise ConfigError(f'parameter {spec.name}: {exc}') from None
        values[spec.name] = parameter.value
    if not values['token']:
        values['token'] = os.environ.get(TOKEN_ENV, '')
    if values['image_qos'] not in IMAGE_QOS_PROFILES:
        raise ConfigError(f'image_qos must be one of {IMAGE_QOS_PROFILES}')
    return ConsoleSettings(**values)


@dataclass
class Snapshot:
    """What the page shows: the latest JPEG and the tracker's latest outputs.

    ``image_wh``: the camera image's ``(W, H)`` px (the frame of boxes and clicks);
    ``jpeg_wh``: the JPEG's, smaller when ``max_width_px`` shrank it for display.
    """

    jpeg: Optional[bytes] = None
    jpeg_stamp_ns: int = 0
    image_wh: Optional[Tuple[int, int]] = None
    frames: int = 0
    status: Dict[str, Any] = field(default_factory=dict)
    box: Optional[Dict[str, Any]] = None
    jpeg_wh: Optional[Tuple[int, int]] = None


# Share of a period an image may come early and still be sent (a camera at exactly max_fps
# jitters around the period; a plain "at least one period since the last" drops about a third).
RATE_TOLERANCE = 0.25
# Seconds between two checks whether the camera subscription should follow the viewers.
VIEWER_POLL_S = 0.2


def rate_gate(now_s: float, next_s: float, max_fps: float) -> Tuple[bool, float]:
    """Whether an image arriving at ``now_s`` (s) is sent, and the next due time (s).

    Due from ``next_s - RATE_TOLERANCE / max_fps`` on; each sent image moves the due time one
    period on from the later of ``next_s`` and that early limit, so over any run at most one
    image more than ``max_fps`` a second goes, and a camera at ``max_fps`` with jitter under the
    tolerance has every image sent.
    """
    period = 1.0 / max_fps
    early = now_s + RATE_TOLERANCE * period
    if early < next_s:
        return False, next_s
    return True, max(next_s, now_s - RATE_TOLERANCE * period) + period


def display_image(image_bgr, max_width_px: int):
    """Shrink an image for display by the smallest whole factor that fits ``max_width_px``.

    ``image_bgr`` ``(H, W, 3)`` uint8; returns it shrunk to at most ``max_width_px`` wide
    (area averaging: a whole factor is OpenCV's fast path, 0.2 to 0.5 ms for 800x600 ->
    400x300 where 800 -> 640 takes 4.5 to 15 ms, ``scripts/console_benchmark.py --stages``),
    or itself when it is not wider or ``max_width_px`` is 0. The browser then decodes and
    draws a quarter of the pixels (it shows the image at the camera's size) and the JPEG is
    smaller.
    """
    height, width = image_bgr.shape[:2]
    if max_width_px <= 0 or width <= max_width_px:
        return image_bgr
    import cv2

    factor = -(-width // int(max_width_px))
    size = (max(1, width // factor), max(1, height // factor))
    return cv2.resize(image_bgr, size, interpolation=cv2.INTER_AREA)


class ConsoleBridge(Node):
    """``siamsa_console``: the tracker's topics in, inits and reset out (module docstring).

    ``listeners``: callables ``(kind, payload)`` called from the ROS thread, ``kind`` one of
    ``frame`` (payload None: read :meth:`snapshot`), ``status``, ``box``, ``position``.
    """

    def __init__(self, node_name: str = CONSOLE_NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.settings = read_settings(self)
        tracker = self.settings.tracker
        self.listeners: List[Callable[[str, Any], None]] = []
        self.viewers = 0  # browsers connected; no JPEG is encoded without one
        self._lock = threading.Lock()
        self._snapshot = Snapshot()
        self._next_encode_s = 0.0  # monotonic s: when the next image is due (rate_gate)
        # The camera is subscribed only while a browser is connected: receiving 800x600 images
        # at 10 Hz costs about 0.1 core even when none is encoded (scripts/console_benchmark.py,
        # phase idle). The timer makes the change in the ROS thread.
        self._image_sub = None
        self._viewer_timer = self.create_timer(VIEWER_POLL_S, self.sync_image_subscription)
        self._status_sub = self.create_subscription(
            DiagnosticArray, f'{tracker}/status', self._on_status, OUTPUT_QOS)
        self._bbox_sub = self.create_subscription(
            PolygonStamped, f'{tracker}/bbox', self._on_bbox, OUTPUT_QOS)
        self._position_sub = self.create_subscription(
            PointStamped, f'{tracker}/position', self._on_position, OUTPUT_QOS)
        self._box_pub = self.create_publisher(PolygonStamped, f'{tracker}/init_box', INIT_QOS)
        self._point_pub = self.create_publisher(PointStamped, f'{tracker}/init_point',
                                                INIT_QOS)
        self._reset_client = self.create_client(Trigger, f'{tracker}/reset')

    def sync_image_subscription(self) -> None:
        """Subscribe to the camera while :attr:`viewers` > 0, unsubscribe when it is 0.

        Called by a timer in the ROS thread; the last image's size and stamp stay in the
        snapshot.
        """
        if self.viewers > 0 and self._image_sub is None:
            compressed = self.settings.image_transport == 'compressed'
            self._image_sub = self.create_subscription(
                CompressedImage if compressed else Image, self._image_topic,
                self._on_compressed if compressed else self._on_image,
                image_qos(self.settings.image_qos))
        elif self.viewers <= 0 and self._image_sub is not None:
            self.destroy_subscription(self._image_sub)
            self._image_sub = None

    @property
    def _image_topic(self) -> str:
        return ('image_raw/compressed' if self.settings.image_transport == 'compressed'
                else 'image_raw')

    @property
    def image_topic(self) -> str:
        """The camera topic's resolved name (subscribed only while a browser is connected)."""
        return self.resolve_topic_name(self._image_topic)

    # -- from the tracker ------------------------------------------------------------------
    def _notify(self, kind: str, payload: Any) -> None:
        for listener in list(self.listeners):
            listener(kind, payload)

    def _on_image(self, msg: Image) -> None:
        self._show(msg, (int(msg.width), int(msg.height)), image_to_bgr)

    def _on_compressed(self, msg: CompressedImage) -> None:
        # The size from the JPEG / PNG header, so the camera's size is known (clicks and boxes
        # are checked against it) also for images that are not decoded.
        size = compressed_msg_size(msg)
        self._show(msg, size, compressed_to_bgr)

    def _show(self, msg: Any, size_wh: Optional[Tuple[int, int]],
              decode: Callable[[Any], Any]) -> None:
        """Count a camera image of ``size_wh`` px and show it when it is due.

        It is JPEG-encoded for the browsers when one is connected and the rate gate lets it
        through (``decode``: message -> BGR array).
        """
        now = time.monotonic()
        with self._lock:
            if size_wh is not None:
                self._snapshot.image_wh = size_wh
            self._snapshot.frames += 1
        if self.viewers == 0:
            return
        due, next_s = rate_gate(now, self._next_encode_s, self.settings.max_fps)
        if not due:
            return
        import cv2

        try:
            image = decode(msg)
        except MessageError as exc:
            self.get_logger().warning(f'image not shown: {exc}', throttle_duration_sec=5.0)
            return
        with self._lock:
            self._snapshot.image_wh = (int(image.shape[1]), int(image.shape[0]))
        image = display_image(image, self.settings.max_width_px)
        ok, encoded = cv2.imencode('.jpg', image,
                                   [cv2.IMWRITE_JPEG_QUALITY, self.settings.jpeg_quality])
        if not ok:
            return
        self._next_encode_s = next_s
        with self._lock:
            self._snapshot.jpeg = encoded.tobytes()
            self._snapshot.jpeg_wh = (int(image.shape[1]), int(image.shape[0]))
            self._snapshot.jpeg_stamp_ns = stamp_to_ns(msg.header.stamp)
        self._notify('frame', None)

    def _on_status(self, msg: DiagnosticArray) -> None:
        if not msg.status:
            return
        values = {kv.key: kv.value for kv in msg.status[0].values}
        try:
            score = float(values.get('score', 'nan'))
        except ValueError:
            score = float('nan')
        status = {'stamp_ns': str(stamp_to_ns(msg.header.stamp)),
                  'status': msg.status[0].message, 'score': score if score == score else None,
                  'step_ms': values.get('step_ms'), 'frame_index': values.get('frame_index')}
        with self._lock:
            self._snapshot.status = status
        self._notify('status', status)

    def _on_bbox(self, msg: PolygonStamped) -> None:
        xs = [p.x for p in msg.polygon.points]
        ys = [p.y for p in msg.polygon.points]
        if not xs:
            return
        box = {'stamp_ns': str(stamp_to_ns(msg.header.stamp)),
               'box': [min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys)]}
        with self._lock:
            self._snapshot.box = box
        self._notify('box', box)

    def _on_position(self, msg: PointStamped) -> None:
        position = {'stamp_ns': str(stamp_to_ns(msg.header.stamp)),
                    'xyz': [msg.point.x, msg.point.y, msg.point.z]}
        self._notify('position', position)

    # -- to the tracker --------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """A copy of what the page shows now."""
        with self._lock:
            snap = self._snapshot
            return Snapshot(snap.jpeg, snap.jpeg_stamp_ns, snap.image_wh, snap.frames,
                            dict(snap.status), snap.box, snap.jpeg_wh)

    def image_wh(self) -> Optional[Tuple[int, int]]:
        """``(W, H)`` px of the latest image, or None before the first."""
        with self._lock:
            return self._snapshot.image_wh

    def send_box(self, box_xywh, stamp_ns: int) -> None:
        """Publish an init box (``PolygonStamped``, stamp = the image it was drawn on)."""
        x, y, w, h = box_xywh
        msg = PolygonStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        msg.polygon.points = [Point32(x=float(px), y=float(py), z=0.0)
                              for px, py in ((x, y), (x + w, y), (x + w, y + h), (x, y + h))]
        self._box_pub.publish(msg)
        self.get_logger().info(f'init box {tuple(round(v, 1) for v in box_xywh)} on image '
                               f'{stamp_ns} sent to {self._box_pub.topic_name}')

    def send_point(self, point_uv, stamp_ns: int) -> None:
        """Publish an init point (``PointStamped``, px, stamp = the image it was clicked on)."""
        msg = PointStamped(point=Point(x=float(point_uv[0]), y=float(point_uv[1]), z=0.0))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        self._point_pub.publish(msg)
        self.get_logger().info(f'init point {tuple(point_uv)} on image {stamp_ns} sent to '
                               f'{self._point_pub.topic_name}')

    def request_reset(self, done: Callable[[bool, str], None], timeout_s: float = 5.0) -> None:
        """Call the tracker's reset service.

        ``done(success, message)`` when it answers (from the ROS thread), or
        ``done(False, reason)`` at once when the service is not there.
        """
        if not self._reset_client.service_is_ready():
            done(False, f'the tracker\'s service {self._reset_client.srv_name} is not '
                        'available')
            return
        future = self._reset_client.call_async(Trigger.Request())

        def answered(fut) -> None:
            result = fut.result()
            if result is None:
                done(False, 'the reset call failed')
            else:
                done(bool(result.success), str(result.message))
        future.add_done_callback(answered)
