"""The ROS 2 tracking node: a thin adapter from topics to :class:`siamsa_core.SiamSATracker`.

Topics, QoS and parameters are documented in ``msg_conventions.md``. The node keeps only the
latest image (depth-1 subscription; a step slower than the camera drops stale frames in the
middleware instead of queueing them) plus a short buffer for stamped init boxes, bounded in
frames and in bytes. Every output copies ``header.stamp`` and ``header.frame_id`` of the image
it was computed from. Bad messages are logged (throttled per kind) and skipped; the node never
dies on input, and every image it decodes is answered on ``~/status``.
"""

from __future__ import annotations

import collections
import functools
import logging
import sys
import time
import traceback
from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Point32, PointStamped, PolygonStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, RegionOfInterest
from std_srvs.srv import Trigger
from visualization_msgs.msg import ImageMarker

from siamsa_core.control import estimator
from siamsa_core.errors import SiamSAError
from siamsa_core.tracking.proposal import propose_box
from siamsa_ros.conversions import (ImageTooLargeError, MessageError, box_corners_xy,
                                    box_marker, check_image_size, compressed_to_bgr,
                                    image_to_bgr, polygon_to_box_xywh, roi_to_box_xywh,
                                    stamp_to_ns)
from siamsa_ros.geometry import PinholeCamera, position_m, relative_scale
from siamsa_ros.params import (NODE_NAME, NodeSettings, build_tracker, declare_and_read,
                               estimator_config)
from siamsa_ros.spin import spin_node

# Variance given to what ~/target does not estimate (orientation, angular velocity).
UNKNOWN_VARIANCE = 1e9
# Where a message about a message goes when the node's own logger fails (never on purpose).
_FALLBACK_LOG = logging.getLogger(__name__)
STATUS_IDLE = 'idle'
STATUS_LEVELS = {'tracking': DiagnosticStatus.OK, 'low_confidence': DiagnosticStatus.WARN,
                 'reacquired': DiagnosticStatus.WARN, 'lost': DiagnosticStatus.ERROR,
                 STATUS_IDLE: DiagnosticStatus.STALE}
OUTPUT_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                        depth=10, durability=DurabilityPolicy.VOLATILE)
INIT_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=1, durability=DurabilityPolicy.VOLATILE)


def image_qos(name: str) -> QoSProfile:
    """Return the QoS of the image and camera_info subscriptions (keep the latest only)."""
    reliability = (ReliabilityPolicy.RELIABLE if name == 'reliable'
                   else ReliabilityPolicy.BEST_EFFORT)
    return QoSProfile(reliability=reliability, history=HistoryPolicy.KEEP_LAST, depth=1,
                      durability=DurabilityPolicy.VOLATILE)


@dataclass
class Frame:
    """A received image: stamp (ns), the message header and the ``(H, W, 3)`` uint8 BGR array."""

    stamp_ns: int
    header: object
    image: np.ndarray

    @property
    def nbytes(self) -> int:
        """Bytes the frame keeps alive (its pixels; the converters never return a larger view)."""
        return int(self.image.nbytes)


class FrameBuffer:
    """The last ``max_frames`` frames, dropping the oldest beyond ``max_bytes`` (newest kept)."""

    def __init__(self, max_frames: int, max_bytes: int) -> None:
        self._frames = collections.deque(maxlen=max_frames)
        self.max_bytes = max_bytes
        self.nbytes = 0

    def append(self, frame: Frame) -> None:
        """Add the newest frame, then drop old ones until the buffer is within its bounds."""
        if len(self._frames) == self._frames.maxlen:
            self.nbytes -= self._frames[0].nbytes
        self._frames.append(frame)
        self.nbytes += frame.nbytes
        while len(self._frames) > 1 and self.nbytes > self.max_bytes:
            self.nbytes -= self._frames.popleft().nbytes

    def __len__(self) -> int:
        return len(self._frames)

    def __iter__(self):
        return iter(self._frames)

    def __getitem__(self, index: int) -> Frame:
        return self._frames[index]


@dataclass(frozen=True)
class ClickInit:
    """An init given as a clicked pixel ``(u, v)`` (px): its box is proposed on its image."""

    u: float
    v: float


class TrackerNode(Node):
    """``siamsa_tracker``: images + an init box in; box, position, scale and status out.

    Keyword arguments go to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``,
    ...). Raises :class:`~siamsa_core.SiamSAError` when the parameters or the model are invalid.
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.settings: NodeSettings = declare_and_read(self)
        self.tracker, description = build_tracker(self.settings)
        # INFO: the model, backend and precision; DEBUG: how `auto` resolved, recorded settings.
        summary, *details = description.split('\n')
        self.get_logger().info(f'tracker: {summary}')
        for line in details:
            self.get_logger().debug(f'tracker: {line}')
        if self.settings.random_weights:
            self.get_logger().warning('random_weights is set: the model is UNTRAINED')
        self._frames = FrameBuffer(self.settings.frame_buffer_size,
                                   self.settings.frame_buffer_mb * 1024 * 1024)
        self._state = None
        self._init_box: Optional[Tuple[float, float, float, float]] = None
        self._pending: Optional[Tuple[Tuple[float, ...], Optional[int], str]] = None
        self._camera: Optional[PinholeCamera] = None
        self._estimator = estimator_config(self.settings)
        self._filter: Optional[estimator.FilterState] = None
        self._last_warning_s = {}
        self.rejected = collections.Counter()
        self.last_warning = {}

        qos = image_qos(self.settings.image_qos)
        max_pixels = self.settings.max_image_pixels
        if self.settings.image_transport == 'compressed':
            decode = functools.partial(compressed_to_bgr, max_pixels=max_pixels)
            self._image_sub = self.create_subscription(
                CompressedImage, 'image_raw/compressed',
                self._guarded(lambda msg: self._on_image(msg, decode)), qos)
        else:
            decode = functools.partial(image_to_bgr, max_pixels=max_pixels)
            self._image_sub = self.create_subscription(
                Image, 'image_raw', self._guarded(lambda msg: self._on_image(msg, decode)), qos)
        self._info_sub = self.create_subscription(
            CameraInfo, 'camera_info', self._guarded(self._on_camera_info), qos)
        self._roi_sub = self.create_subscription(
            RegionOfInterest, '~/init_roi', self._guarded(self._on_init_roi), INIT_QOS)
        self._box_sub = self.create_subscription(
            PolygonStamped, '~/init_box', self._guarded(self._on_init_box), INIT_QOS)
        self._point_sub = self.create_subscription(
            PointStamped, '~/init_point', self._guarded(self._on_init_point), INIT_QOS)
        self._click_sub = self.create_subscription(
            Point, '~/init_click', self._guarded(self._on_init_click), INIT_QOS)
        self._reset_srv = self.create_service(Trigger, '~/reset', self._on_reset)
        self._bbox_pub = self.create_publisher(PolygonStamped, '~/bbox', OUTPUT_QOS)
        self._position_pub = self.create_publisher(PointStamped, '~/position', OUTPUT_QOS)
        self._target_pub = self.create_publisher(Odometry, '~/target', OUTPUT_QOS)
        self._scale_pub = self.create_publisher(Vector3Stamped, '~/scale', OUTPUT_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, '~/status', OUTPUT_QOS)
        self._marker_pub = (self.create_publisher(ImageMarker, '~/marker', OUTPUT_QOS)
                            if self.settings.publish_marker else None)
        if self.settings.depth_source is None:
            self.get_logger().warning('neither object_width_m nor initial_range_m is set: '
                                      '~/position is not published')
        self.get_logger().info(f'listening on {self._image_sub.topic_name}; init with '
                               f'{self._roi_sub.topic_name}, {self._box_sub.topic_name}, '
                               f'{self._point_sub.topic_name} or {self._click_sub.topic_name}')

    # -- state seen by tests and tools ---------------------------------------------------
    @property
    def tracking(self) -> bool:
        """Whether a target is being tracked."""
        return self._state is not None

    # -- callbacks -----------------------------------------------------------------------
    def _on_image(self, msg, decode) -> None:
        received_s = time.perf_counter()
        try:
            image = decode(msg)
        except ImageTooLargeError as exc:
            self._reject('image_too_large', f'image skipped (stamp '
                         f'{stamp_to_ns(msg.header.stamp)}): {exc}')
            return
        except MessageError as exc:
            self._reject('image', f'image skipped (stamp {stamp_to_ns(msg.header.stamp)}): '
                                  f'{exc}')
            return
        frame = Frame(stamp_to_ns(msg.header.stamp), msg.header, image)
        try:
            self._process(frame, received_s)
        except Exception:  # a bug: logged, and the image is still answered
            if self._shut_down():
                return
            self._reject('internal', 'error while processing an image:\n'
                         + traceback.format_exc(), error=True)
            status = 'lost' if self._state is not None else STATUS_IDLE
            self._publish_status(frame.header, status, float('nan'), -1, received_s)

    def _process(self, frame: Frame, received_s: float) -> None:
        """Buffer a decoded frame, apply a pending init, track; always answers on ~/status."""
        self._frames.append(frame)
        if self._pending is not None:
            box, stamp_ns, source = self._pending
            if stamp_ns is None or stamp_ns == frame.stamp_ns:
                self._pending = None
                if self._start(frame, box, source, received_s):
                    return
            elif stamp_ns < frame.stamp_ns:
                self._pending = None
                self._reject('init', f'{source} dropped: no image with stamp {stamp_ns} '
                                     f'arrived (next image has {frame.stamp_ns})')
        if self._state is None:
            self._publish_status(frame.header, STATUS_IDLE, float('nan'), -1, received_s)
            return
        self._step(frame, received_s)

    def _on_camera_info(self, msg) -> None:
        try:
            self._camera = PinholeCamera.from_camera_info(msg)
        except MessageError as exc:
            self._reject('camera_info', f'camera_info skipped: {exc}')

    def _on_init_roi(self, msg) -> None:
        try:
            box = roi_to_box_xywh(msg)
        except MessageError as exc:
            self._reject('init', f'init ROI rejected: {exc}')
            return
        self._init_on_latest(box, 'init ROI')

    def _on_init_box(self, msg) -> None:
        try:
            box = polygon_to_box_xywh(msg.polygon.points)
        except MessageError as exc:
            self._reject('init', f'init box rejected: {exc}')
            return
        self._init_stamped(box, stamp_to_ns(msg.header.stamp), 'init box')

    def _on_init_point(self, msg) -> None:
        click = click_of(msg.point)
        if click is None:
            self._reject('init', f'init point rejected: ({msg.point.x}, {msg.point.y}) is not '
                                 'a finite pixel position')
            return
        self._init_stamped(click, stamp_to_ns(msg.header.stamp), 'init point',
                           nearest=True)

    def _on_init_click(self, msg) -> None:
        click = click_of(msg)
        if click is None:
            self._reject('init', f'init click rejected: ({msg.x}, {msg.y}) is not a finite '
                                 'pixel position')
            return
        self._init_on_latest(click, 'init click')

    def _init_stamped(self, box, stamp_ns: int, what: str, nearest: bool = False) -> None:
        """Start on the buffered image with ``stamp_ns`` (0: the latest), then catch up.

        A stamp newer than every buffered image waits for that image. With ``nearest`` a stamp
        between the oldest and the newest buffered image that matches none takes the image
        nearest in time.
        """
        if stamp_ns == 0:
            self._init_on_latest(box, f'{what} (zero stamp)')
            return
        source = f'{what} (stamp {stamp_ns})'
        chosen = None
        if nearest and self._frames and (self._frames[0].stamp_ns <= stamp_ns
                                         <= self._frames[-1].stamp_ns):
            chosen = min(self._frames, key=lambda f: abs(f.stamp_ns - stamp_ns))
            if chosen.stamp_ns != stamp_ns:
                self.get_logger().info(f'{source}: no image with that stamp; using the '
                                       f'nearest buffered one ({chosen.stamp_ns})')
        for index, frame in enumerate(self._frames):
            if frame.stamp_ns == stamp_ns or frame is chosen:
                if self._start(frame, box, source, time.perf_counter()):
                    for later in list(self._frames)[index + 1:]:
                        self._step(later, time.perf_counter())
                return
        if not self._frames or stamp_ns > self._frames[-1].stamp_ns:
            self._pending = (box, stamp_ns, source)
            self.get_logger().info(f'{source}: waiting for the image with that stamp')
            return
        self._reject('init', f'{source} rejected: no image with that stamp among the '
                             f'{len(self._frames)} buffered images (stamps '
                             f'{self._frames[0].stamp_ns} .. {self._frames[-1].stamp_ns})')

    def _on_reset(self, request, response):
        was_tracking = self._state is not None
        self._state, self._init_box, self._pending = None, None, None
        self._filter = None
        response.success = True
        response.message = 'tracking stopped' if was_tracking else 'was not tracking'
        self.get_logger().info(f'reset: {response.message}')
        return response

    # -- tracking ------------------------------------------------------------------------
    def _init_on_latest(self, box: Sequence[float], source: str) -> None:
        if not self._frames:
            self._pending = (box if isinstance(box, ClickInit) else tuple(box), None, source)
            self._reject('init_before_image', f'{source} received before any image on '
                         f'{self._image_sub.topic_name}: it will start on the next image')
            return
        self._start(self._frames[-1], box, source, time.perf_counter())

    def _start(self, frame: Frame, box, source: str, received_s: float) -> bool:
        if isinstance(box, ClickInit):
            if self.settings.tracker_kind != 'siamsa':
                self._reject('init', f'{source} ({box.u}, {box.v}) rejected: a click needs '
                             'tracker_kind siamsa (the proposal uses the network); send a box')
                return False
            try:
                proposed = propose_box(frame.image, (box.u, box.v), self.tracker)
            except SiamSAError as exc:
                self._reject('init', f'{source} ({box.u}, {box.v}) rejected: {exc}')
                return False
            self.get_logger().info(f'{source}: box {tuple(round(v, 1) for v in proposed)} '
                                   f'proposed around the click ({box.u}, {box.v})')
            box = proposed
        try:
            check_image_size(frame.image, box)
            state = self.tracker.start(frame.image, box)
        except SiamSAError as exc:
            self._reject('init', f'{source} {tuple(box)} rejected: {exc}')
            return False
        self._state, self._init_box = state, tuple(float(v) for v in box)
        self._filter = None  # a new target: the filter restarts on its first box
        self.get_logger().info(f'tracking from {source} {self._init_box} on image '
                               f'{frame.stamp_ns}')
        self._publish(frame, self._init_box, state.score, 'tracking', 0, 0.0, received_s)
        return True

    def _step(self, frame: Frame, received_s: float) -> None:
        start_s = time.perf_counter()
        try:
            self._state, result = self.tracker.step(self._state, frame.image)
        except SiamSAError as exc:
            self._reject('image', f'tracker step failed on image {frame.stamp_ns}: {exc}')
            self._publish_status(frame.header, 'lost', float('nan'), -1, received_s)
            return
        step_ms = (time.perf_counter() - start_s) * 1e3
        self._publish(frame, result.box_xywh, result.score, result.status.value,
                      result.frame_index, step_ms, received_s)

    # -- outputs -------------------------------------------------------------------------
    def _publish(self, frame: Frame, box: Sequence[float], score: float, status: str,
                 frame_index: int, step_ms: float, received_s: float) -> None:
        header = frame.header
        bbox = PolygonStamped(header=header)
        bbox.polygon.points = [Point32(x=float(x), y=float(y), z=0.0)
                               for x, y in box_corners_xy(box)]
        self._bbox_pub.publish(bbox)
        w0, h0 = self._init_box[2], self._init_box[3]
        scale = Vector3Stamped(header=header)
        scale.vector.x = relative_scale(box, self._init_box)
        scale.vector.y, scale.vector.z = box[2] / w0, box[3] / h0
        self._scale_pub.publish(scale)
        source = self.settings.depth_source
        if source is not None:
            if self._camera is None:
                self._reject('camera_info', 'no valid camera_info received on '
                             f'{self._info_sub.topic_name}: ~/position not published')
            else:
                try:
                    x, y, z = position_m(
                        box, self._init_box, self._camera,
                        object_width_m=self.settings.object_width_m if source == 'object_width'
                        else None,
                        initial_range_m=self.settings.initial_range_m
                        if source == 'initial_range' else None,
                        object_height_m=self.settings.object_height_m or None)
                except MessageError as exc:
                    self._reject('position', f'~/position not published: {exc}')
                else:
                    self._position_pub.publish(PointStamped(header=header,
                                                            point=Point(x=x, y=y, z=z)))
                    self._publish_target(frame, (x, y, z), box, score, status)
        if self._marker_pub is not None:
            self._marker_pub.publish(box_marker(header, box))
        self._publish_status(header, status, score, frame_index, received_s, step_ms)

    def _publish_target(self, frame: Frame, position_m, box, score: float, status: str) -> None:
        """Filter the frame's position and publish ``~/target``.

        ``lost`` resets the filter, and ``reacquired`` restarts it on its box (a new box, not a
        continuation: its covariance starts afresh, the estimate never jumps silently).
        """
        if status in ('lost', 'reacquired'):
            self._filter = None
        if status == 'lost':
            return
        meas = estimator.measurement(position_m, box[2:], (self._camera.fx, self._camera.fy),
                                     score, frame.stamp_ns, self._estimator)
        self._filter, _ = estimator.step(self._filter, meas, self._estimator)
        self._target_pub.publish(target_odometry(
            estimator.estimate(self._filter, self._estimator), frame.header,
            self.settings.target_child_frame_id))

    def _publish_status(self, header, status: str, score: float, frame_index: int,
                        received_s: float, step_ms: float = 0.0) -> None:
        processing_ms = (time.perf_counter() - received_s) * 1e3
        values = [('status', status), ('score', repr(float(score))),
                  ('frame_index', str(frame_index)), ('step_ms', f'{step_ms:.3f}'),
                  ('processing_ms', f'{processing_ms:.3f}')]
        if self.settings.size_source == 'flow':
            # Steps since init whose scale came from the optical flow (the rest: the network's).
            flow_frames = self._state.flow_frames if self._state is not None else 0
            values.append(('flow_frames', str(flow_frames)))
        entry = DiagnosticStatus(level=STATUS_LEVELS[status], name=self.get_fully_qualified_name(),
                                 message=status, hardware_id=str(header.frame_id),
                                 values=[KeyValue(key=k, value=v) for k, v in values])
        self._status_pub.publish(DiagnosticArray(header=header, status=[entry]))

    # -- logging -------------------------------------------------------------------------
    def _guarded(self, callback):
        """Wrap a subscription callback so that no exception ever leaves it (logged instead)."""
        def guarded(msg):
            try:
                callback(msg)
            except Exception:  # the node never dies on input; a bug is logged, not raised
                if self._shut_down():
                    return
                self._reject('internal', 'error while handling a message:\n'
                             + traceback.format_exc(), error=True)
        return guarded

    def _shut_down(self) -> bool:
        """Tell whether rclpy has shut the context down (Ctrl-C).

        A callback in flight then fails to publish, which is no error, and nobody is left to
        answer.
        """
        return not self.context.ok()

    def _reject(self, kind: str, text: str, error: bool = False) -> None:
        """Count a skipped input of ``kind`` and log it, at most once per ``log_throttle_s``.

        rclpy fixes a logger call's severity per call site (a second severity at one site
        raises ``ValueError``), so warnings and errors have a call site each. Should the ROS
        logger itself fail, the message goes to Python's ``logging`` instead of raising.
        """
        self.rejected[kind] += 1
        self.last_warning[kind] = text
        now = time.monotonic()
        last = self._last_warning_s.get(kind)
        if last is not None and now - last < self.settings.log_throttle_s:
            return
        self._last_warning_s[kind] = now
        count = self.rejected[kind]
        line = text + (f' ({count} {kind} problems so far)' if count > 1 else '')
        try:
            if error:
                self.get_logger().error(line)
            else:
                self.get_logger().warning(line)
        except Exception:  # logging must never take the node down
            _FALLBACK_LOG.exception('ROS logger failed; the message was: %s', line)

    def rejected_summary(self) -> str:
        """``skipped inputs: kind=count, ...``: how many inputs of each kind were skipped."""
        counts = ', '.join(f'{kind}={count}' for kind, count in sorted(self.rejected.items()))
        return f'skipped inputs: {counts or "none"}'


def click_of(point) -> Optional[ClickInit]:
    """Return the :class:`ClickInit` of a ``geometry_msgs/Point``, or None.

    ``x, y`` px; ``z`` ignored. None when ``x`` or ``y`` is not finite (the image bounds are
    checked on the image).
    """
    u, v = float(point.x), float(point.y)
    if not (np.isfinite(u) and np.isfinite(v)):
        return None
    return ClickInit(u, v)


def target_odometry(target: estimator.TargetEstimate, header: Any, child_frame_id: str
                    ) -> Odometry:
    """``nav_msgs/Odometry`` of a filtered target (``msg_conventions.md``, ``~/target``).

    Pose: the target's position in the image's frame, identity orientation (not estimated:
    variance :data:`UNKNOWN_VARIANCE`); twist: its velocity relative to the camera, no angular
    velocity (same). Covariances are row-major 6x6 over ``(x, y, z, rot x, rot y, rot z)``.
    """
    msg = Odometry(header=header, child_frame_id=child_frame_id)
    x, y, z = (float(v) for v in target.position_m)
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = x, y, z
    msg.pose.pose.orientation.w = 1.0
    vx, vy, vz = (float(v) for v in target.velocity_mps)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.linear.z = vx, vy, vz
    for block, field in ((target.position_covariance, msg.pose),
                         (target.velocity_covariance, msg.twist)):
        covariance = np.diag([0.0, 0.0, 0.0] + [UNKNOWN_VARIANCE] * 3)
        covariance[:3, :3] = block
        field.covariance = covariance.reshape(-1).tolist()
    return msg


def main(args: Optional[List[str]] = None) -> int:
    """Run the node until Ctrl-C (exit 0); a bad parameter or model exits 2 with a message."""
    # OpenCV logs its own line for every undecodable image; the node reports each rejection
    # itself (throttled), so a flood of bad images must not flood the log through OpenCV.
    import cv2

    cv2.setLogLevel(0)  # LOG_LEVEL_SILENT
    return spin_node(NODE_NAME, TrackerNode, args=args,
                     on_exit=lambda node: print(f'{NODE_NAME}: {node.rejected_summary()}',
                                                file=sys.stderr))


def console_main() -> None:
    """Console-script entry point ``tracker`` (``ros2 run siamsa_ros tracker``)."""
    sys.exit(main())


if __name__ == '__main__':
    console_main()
