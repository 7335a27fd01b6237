"""rosbag2 (MCAP) tools: a UAMT-layout sequence to a bag, replay into a live node, scoring.

Bags are rosbag2 directories (``metadata.yaml`` + one ``.mcap`` file) written and read with the
pure-Python ``rosbags`` package; messages are built and parsed with rclpy's own types, so the
bytes in a bag are exactly what rclpy publishes (a replayer publishes them unchanged).

Topics of a bag made by :func:`from_sequence` (the node's default names, so no remapping):

=============================  ===============================  =================================
``/image_raw/compressed``      ``sensor_msgs/CompressedImage``  the sequence's JPEG bytes, as is
``/image_raw`` (``--raw``)     ``sensor_msgs/Image``            ``bgr8`` pixels of ``cv2.imread``
``/camera_info``               ``sensor_msgs/CameraInfo``       one per frame, same stamp
``/siamsa_tracker/init_box``   ``geometry_msgs/PolygonStamped`` once, stamped with frame 0
``/ground_truth/bbox``         ``geometry_msgs/PolygonStamped`` one per frame (NaN: no target)
``/ground_truth/position``     ``geometry_msgs/PointStamped``   per frame, when the dataset has
                                                                 3-D truth (simulated sequences)
=============================  ===============================  =================================

Simulated sequences (``siamsa sim approach``) carry ``truth/<video>.csv`` (the object centre in
the camera optical frame, m) and ``truth/<video>.json`` (intrinsics); their position becomes
``/ground_truth/position`` and, without ``--camera-info``, their intrinsics the CameraInfo.
"""

from __future__ import annotations

import importlib
import math
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from siamsa_core.errors import SiamSAError

IMAGE_TOPIC = '/image_raw'
COMPRESSED_TOPIC = '/image_raw/compressed'
CAMERA_INFO_TOPIC = '/camera_info'
GROUND_TRUTH_TOPIC = '/ground_truth/bbox'
GROUND_TRUTH_POSITION_TOPIC = '/ground_truth/position'
DEFAULT_NODE = 'siamsa_tracker'
FRAME_ID = 'camera_optical_frame'
# Stamp of frame 0 in bags made from sequences: a fixed, non-zero time so bags are reproducible.
START_STAMP_NS = 1_000_000_000 * 1_000_000_000
OUTPUTS = ('bbox', 'position', 'target', 'scale', 'status')
OUTPUT_TYPES = {'bbox': 'geometry_msgs/msg/PolygonStamped',
                'position': 'geometry_msgs/msg/PointStamped',
                'target': 'nav_msgs/msg/Odometry',
                'scale': 'geometry_msgs/msg/Vector3Stamped',
                'status': 'diagnostic_msgs/msg/DiagnosticArray'}
IMAGE_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')


class BagError(SiamSAError):
    """A bag cannot be read or written, or a replay did not get the answers it needs."""


def init_topic(node_name: str = DEFAULT_NODE) -> str:
    """Topic of the stamped init box of a node."""
    return f'/{node_name}/init_box'


def output_topic(name: str, node_name: str = DEFAULT_NODE) -> str:
    """Topic of one of the node's outputs (``bbox``, ``position``, ``scale``, ``status``)."""
    return f'/{node_name}/{name}'


def message_class(msgtype: str):
    """The rclpy class of ``pkg/msg/Name``."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _set_stamp(header, stamp_ns: int, frame_id: str = FRAME_ID) -> None:
    header.stamp.sec, header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    header.frame_id = frame_id


def box_polygon(box_xywh: Sequence[float], stamp_ns: int, frame_id: str = FRAME_ID):
    """``geometry_msgs/PolygonStamped`` of a box's 4 corners (clockwise from the top-left)."""
    from geometry_msgs.msg import Point32, PolygonStamped

    from siamsa_ros.conversions import box_corners_xy

    msg = PolygonStamped()
    _set_stamp(msg.header, stamp_ns, frame_id)
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=0.0)
                          for x, y in box_corners_xy(box_xywh)]
    return msg


def polygon_box(msg) -> Tuple[float, float, float, float]:
    """``(x, y, w, h)`` around a polygon's points (NaN points give a NaN box)."""
    xs = np.array([p.x for p in msg.polygon.points], np.float64)
    ys = np.array([p.y for p in msg.polygon.points], np.float64)
    if xs.size == 0 or not (np.isfinite(xs).all() and np.isfinite(ys).all()):
        return (math.nan,) * 4
    return (float(xs.min()), float(ys.min()), float(xs.max() - xs.min()),
            float(ys.max() - ys.min()))


def parse_camera_info(text: str) -> Tuple[float, float, float, float]:
    """Parse ``fx,fy,cx,cy`` (px)."""
    try:
        values = tuple(float(v) for v in text.split(','))
    except ValueError:
        raise BagError(f'--camera-info must be fx,fy,cx,cy numbers, got {text!r}') from None
    if len(values) != 4 or not all(math.isfinite(v) for v in values) or min(values[:2]) <= 0:
        raise BagError(f'--camera-info must be 4 finite numbers fx,fy,cx,cy with fx, fy > 0, '
                       f'got {text!r}')
    return values


def camera_info_msg(width: int, height: int, intrinsics: Sequence[float], stamp_ns: int,
                    frame_id: str = FRAME_ID):
    """``sensor_msgs/CameraInfo`` of an undistorted pinhole camera (``plumb_bob``, D = 0)."""
    from sensor_msgs.msg import CameraInfo

    fx, fy, cx, cy = (float(v) for v in intrinsics)
    msg = CameraInfo(width=int(width), height=int(height), distortion_model='plumb_bob')
    _set_stamp(msg.header, stamp_ns, frame_id)
    msg.d = [0.0] * 5
    msg.k = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def default_intrinsics(width: int, height: int) -> Tuple[float, float, float, float]:
    """Nominal intrinsics ``(fx, fy, cx, cy)`` px for when none are known.

    ``fx = fy = W`` (about 53 deg horizontal field of view), principal point at the image centre
    ``((W - 1) / 2, (H - 1) / 2)``.
    """
    return float(width), float(width), (width - 1) / 2, (height - 1) / 2


class _BagWriter:
    """A rosbag2 MCAP writer keyed by topic, taking rclpy messages or serialized bytes."""

    def __init__(self, path: str) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        if os.path.exists(path):
            raise BagError(f'{path} exists already; bags are never overwritten')
        self.typestore = _typestore()
        try:
            self.writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
            self.writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f'cannot create bag {path}: {exc}') from None
        self.connections = {}

    def write(self, topic: str, msgtype: str, t_ns: int, msg) -> None:
        from rclpy.serialization import serialize_message

        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(topic, msgtype,
                                                                 typestore=self.typestore)
        data = msg if isinstance(msg, (bytes, bytearray, memoryview)) else serialize_message(msg)
        self.writer.write(self.connections[topic], int(t_ns), bytes(data))

    def set_custom_data(self, key: str, value: str) -> None:
        self.writer.set_custom_data(key, value)

    def close(self) -> None:
        self.writer.close()


def _simulated_truth(dataset_root: str, video: str, frames: int):
    """``(positions (n, 3) m or None, (fx, fy, cx, cy) or None)`` from a simulated sequence."""
    import json

    truth_dir = os.path.join(dataset_root, 'truth')
    csv_path = os.path.join(truth_dir, video + '.csv')
    json_path = os.path.join(truth_dir, video + '.json')
    positions = intrinsics = None
    if os.path.isfile(csv_path):
        try:
            table = np.loadtxt(csv_path, delimiter=',', skiprows=1, ndmin=2)
        except ValueError as exc:
            raise BagError(f'cannot parse {csv_path}: {exc}') from None
        if table.shape != (frames, 6):
            raise BagError(f'{csv_path}: expected {frames} rows of frame,stamp_s,x_m,y_m,z_m,'
                           f'visible_fraction, got shape {table.shape}')
        positions = table[:, 2:5]
    if os.path.isfile(json_path):
        with open(json_path, encoding='utf-8') as handle:
            camera = json.load(handle).get('camera', {})
        try:
            intrinsics = tuple(float(camera[k]) for k in ('fx', 'fy', 'cx', 'cy'))
        except (KeyError, TypeError, ValueError):
            raise BagError(f'{json_path}: no valid camera fx, fy, cx, cy') from None
    return positions, intrinsics


def _point(position_m, stamp_ns: int, frame_id: str):
    from geometry_msgs.msg import PointStamped

    msg = PointStamped()
    _set_stamp(msg.header, stamp_ns, frame_id)
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in position_m)
    return msg


def from_sequence(dataset_root: str, video: str, out: str, raw: bool = False,
                  rate_hz: float = 10.0, intrinsics: Optional[Sequence[float]] = None,
                  frame_id: str = FRAME_ID, node_name: str = DEFAULT_NODE,
                  start_ns: int = START_STAMP_NS) -> dict:
    """Write a UAMT-layout sequence as a bag (see the module docstring for its topics).

    Frame ``i`` is stamped ``start_ns + round(i * 1e9 / rate_hz)``. The init box is the released
    protocol's ``(x + 0.5, y + 0.5, w, h)`` of the first ground-truth box, as ``siamsa run-ope``
    uses it. Returns a summary (frames, topics, size).
    """
    import cv2

    from sensor_msgs.msg import CompressedImage, Image

    from siamsa_core.datasets import UAMTDataset
    from siamsa_core.harness import release_init_box
    from siamsa_ros.conversions import bgr_to_image_fields

    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise BagError(f'--rate must be a positive number of frames per second, got {rate_hz}')
    sequence = UAMTDataset(dataset_root, [video]).video(video)
    init_box = release_init_box(sequence.gt_xywh[0])
    positions, sim_intrinsics = _simulated_truth(dataset_root, video, len(sequence))
    intrinsics = intrinsics or sim_intrinsics
    writer = _BagWriter(out)
    try:
        for index, path in enumerate(sequence.frame_paths):
            stamp_ns = start_ns + round(index * 1e9 / rate_hz)
            with open(path, 'rb') as handle:
                encoded = handle.read()
            image = cv2.imdecode(np.frombuffer(encoded, np.uint8), cv2.IMREAD_COLOR)
            if image is None:
                raise BagError(f'cannot decode {path}')
            height, width = image.shape[:2]
            if raw:
                msg = Image(**bgr_to_image_fields(image))
                _set_stamp(msg.header, stamp_ns, frame_id)
                writer.write(IMAGE_TOPIC, 'sensor_msgs/msg/Image', stamp_ns, msg)
            else:
                fmt = 'png' if path.lower().endswith('.png') else 'jpeg'
                msg = CompressedImage(format=fmt, data=encoded)
                _set_stamp(msg.header, stamp_ns, frame_id)
                writer.write(COMPRESSED_TOPIC, 'sensor_msgs/msg/CompressedImage', stamp_ns, msg)
            writer.write(CAMERA_INFO_TOPIC, 'sensor_msgs/msg/CameraInfo', stamp_ns,
                         camera_info_msg(width, height, intrinsics or default_intrinsics(
                             width, height), stamp_ns, frame_id))
            if index == 0:
                writer.write(init_topic(node_name), 'geometry_msgs/msg/PolygonStamped',
                             stamp_ns, box_polygon(init_box, stamp_ns, frame_id))
            writer.write(GROUND_TRUTH_TOPIC, 'geometry_msgs/msg/PolygonStamped', stamp_ns,
                         box_polygon(sequence.gt_xywh[index], stamp_ns, frame_id))
            if positions is not None:
                writer.write(GROUND_TRUTH_POSITION_TOPIC, 'geometry_msgs/msg/PointStamped',
                             stamp_ns, _point(positions[index], stamp_ns, frame_id))
        writer.set_custom_data('siamsa.video', video)
        writer.set_custom_data('siamsa.init_box_xywh', ','.join(repr(v) for v in init_box))
    except BaseException:
        writer.close()
        raise
    writer.close()
    return {'frames': len(sequence), 'video': video, 'init_box_xywh': init_box,
            'image_topic': IMAGE_TOPIC if raw else COMPRESSED_TOPIC, 'bag': out}


@dataclass
class BagMessage:
    """One message of a bag: topic, type, bag time (ns) and its serialized bytes."""

    topic: str
    msgtype: str
    t_ns: int
    data: bytes


def read_bag(path: str, topics: Optional[Sequence[str]] = None) -> List[BagMessage]:
    """Read a bag's messages in time order (all topics, or only ``topics``).

    Raises:
        BagError: missing, corrupt or truncated bag.
    """
    from rosbags.rosbag2 import Reader

    if not os.path.exists(path):
        raise BagError(f'bag not found: {path}')
    try:
        with Reader(path) as reader:
            connections = [c for c in reader.connections
                           if topics is None or c.topic in topics]
            if not connections:
                # rosbags reads every connection when given none: asked-for topics are absent.
                return []
            return [BagMessage(c.topic, c.msgtype, t_ns, bytes(data))
                    for c, t_ns, data in reader.messages(connections=connections)]
    except BagError:
        raise
    except Exception as exc:  # rosbags and the MCAP parser raise many types for bad files
        raise BagError(f'cannot read bag {path}: {type(exc).__name__}: {exc}') from None


def deserialize(message: BagMessage):
    """The rclpy message of a :class:`BagMessage` (raises :class:`BagError` when corrupt)."""
    from rclpy.serialization import deserialize_message

    try:
        return deserialize_message(message.data, message_class(message.msgtype))
    except Exception as exc:
        raise BagError(f'corrupt {message.msgtype} message on {message.topic} at '
                       f'{message.t_ns}: {exc}') from None


def _stamp_ns(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


@dataclass
class ReplayResult:
    """What a replay observed: per image stamp, send time, answers and node-reported timings."""

    image_stamps: List[int] = field(default_factory=list)
    init_stamp: Optional[int] = None
    sent_s: Dict[int, float] = field(default_factory=dict)
    answered_s: Dict[int, float] = field(default_factory=dict)
    boxes: Dict[int, Tuple[float, float, float, float]] = field(default_factory=dict)
    step_ms: Dict[int, float] = field(default_factory=dict)
    processing_ms: Dict[int, float] = field(default_factory=dict)
    statuses: Dict[int, str] = field(default_factory=dict)
    outputs: List[Tuple[str, int, bytes]] = field(default_factory=list)

    def tracked_stamps(self) -> List[int]:
        """Image stamps at or after the first init (those that must get a box)."""
        if self.init_stamp is None:
            return []
        return [s for s in self.image_stamps if s >= self.init_stamp]

    def latency_ms(self) -> np.ndarray:
        """End-to-end latency per answered tracked frame after the init frame, ms.

        From publishing the image to receiving the node's ``~/status`` for it.
        """
        return np.array([(self.answered_s[s] - self.sent_s[s]) * 1e3
                         for s in self.tracked_stamps() if s in self.answered_s
                         and s in self.sent_s and s != self.init_stamp], np.float64)

    def summary(self) -> dict:
        """Counts and latency / step / overhead distributions (ms: p50, p90, p99, max)."""
        tracked = self.tracked_stamps()
        latency = self.latency_ms()
        step = np.array([self.step_ms[s] for s in tracked if s in self.step_ms
                         and s in self.answered_s and s != self.init_stamp])
        overhead = np.array([(self.answered_s[s] - self.sent_s[s]) * 1e3 - self.step_ms[s]
                             for s in tracked if s in self.step_ms and s in self.answered_s
                             and s in self.sent_s and s != self.init_stamp])
        processing = np.array([self.processing_ms[s] - self.step_ms[s] for s in tracked
                               if s in self.processing_ms and s in self.step_ms
                               and s != self.init_stamp])

        def dist(values):
            if values.size == 0:
                return None
            return {'p50': float(np.percentile(values, 50)),
                    'p90': float(np.percentile(values, 90)),
                    'p99': float(np.percentile(values, 99)), 'max': float(values.max()),
                    'mean': float(values.mean())}

        return {'images': len(self.image_stamps), 'tracked_frames': len(tracked),
                'answered': sum(1 for s in tracked if s in self.boxes),
                'missing': [s for s in tracked if s not in self.boxes],
                'latency_ms': dist(latency), 'step_ms': dist(step),
                'node_overhead_ms': dist(overhead), 'node_callback_overhead_ms': dist(processing)}


def _shift_stamp(message: BagMessage, offset_ns: int) -> BagMessage:
    """A copy of a message with its header stamp (and bag time) moved by ``offset_ns``."""
    from rclpy.serialization import serialize_message

    if offset_ns == 0:
        return message
    msg = deserialize(message)
    if hasattr(msg, 'header'):
        stamp = _stamp_ns(msg) + offset_ns
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    return BagMessage(message.topic, message.msgtype, message.t_ns + offset_ns,
                      serialize_message(msg))


def replay(bag: str, rate: Optional[float] = None, lockstep: bool = False,
           record: Optional[str] = None, results_out: Optional[str] = None,
           node_name: str = DEFAULT_NODE, answer_timeout_s: float = 30.0,
           discovery_timeout_s: float = 60.0, allow_missing: bool = False,
           loops: int = 1, grace_s: float = 3.0, annotate: bool = False,
           log=print) -> ReplayResult:
    """Play a bag into live topics for a node running as its own process.

    ``lockstep`` publishes the next image only after the node answered the previous one
    (its ``~/status`` for that stamp; after an init box, its ``~/bbox`` for the init stamp):
    deterministic, for CI. Otherwise messages go out at their bag times divided by ``rate``.
    Ground truth and recorded outputs in the bag are not played. ``loops`` > 1 replays the
    bag again with stamps shifted past the previous pass (soak tests).

    Raises:
        BagError: unreadable bag, no node listening, or (unless ``allow_missing``) a tracked
            frame without an answer.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if not lockstep and not (rate is not None and rate > 0):
        raise BagError('give --lockstep or a positive --rate')
    skip = {GROUND_TRUTH_TOPIC, GROUND_TRUTH_POSITION_TOPIC} | {
        output_topic(n, node_name) for n in OUTPUTS}
    everything = read_bag(bag)
    truth = [m for m in everything
             if m.topic in (GROUND_TRUTH_TOPIC, GROUND_TRUTH_POSITION_TOPIC)]
    messages = [m for m in everything if m.topic not in skip
                and not m.topic.endswith(('/bbox_marker', '/image_annotated/compressed'))]
    if not any(m.msgtype in IMAGE_TYPES for m in messages):
        raise BagError(f'bag {bag} holds no sensor_msgs/Image or CompressedImage messages')
    duration_ns = messages[-1].t_ns - messages[0].t_ns + 100_000_000
    result = ReplayResult()
    lock = threading.Condition()

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('siamsa_replay', context=context)
    reliable = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, depth=10,
                          durability=DurabilityPolicy.VOLATILE)
    publishers = {}
    for message in messages:
        if message.topic not in publishers:
            publishers[message.topic] = node.create_publisher(
                message_class(message.msgtype), message.topic, reliable)

    def on_output(name, data):
        from rclpy.serialization import deserialize_message

        now = time.perf_counter()
        msg = deserialize_message(data, message_class(OUTPUT_TYPES[name]))
        stamp = _stamp_ns(msg)
        with lock:
            result.outputs.append((name, stamp, bytes(data)))
            if name == 'bbox':
                result.boxes[stamp] = polygon_box(msg)
            elif name == 'status' and msg.status:
                values = {kv.key: kv.value for kv in msg.status[0].values}
                result.statuses[stamp] = values.get('status', '')
                if values.get('status') != 'idle':
                    result.answered_s[stamp] = now
                    result.step_ms[stamp] = float(values.get('step_ms', 'nan'))
                    result.processing_ms[stamp] = float(values.get('processing_ms', 'nan'))
                else:
                    result.answered_s.setdefault(stamp, now)
            lock.notify_all()

    for name in OUTPUTS:
        node.create_subscription(message_class(OUTPUT_TYPES[name]),
                                 output_topic(name, node_name),
                                 lambda data, n=name: on_output(n, data), reliable, raw=True)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        _wait_for_node(node, publishers, node_name, discovery_timeout_s, log)
        start_s = time.perf_counter()
        first_t = messages[0].t_ns
        for loop in range(loops):
            offset = loop * duration_ns
            for raw_message in messages:
                message = _shift_stamp(raw_message, offset)
                is_image = message.msgtype in IMAGE_TYPES
                stamp = None
                if is_image or message.topic == init_topic(node_name):
                    stamp = _stamp_ns(deserialize(message))
                if not lockstep:
                    due = start_s + (message.t_ns - first_t) / 1e9 / rate
                    delay = due - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                with lock:
                    if is_image:
                        result.image_stamps.append(stamp)
                        result.sent_s[stamp] = time.perf_counter()
                    elif stamp is not None and result.init_stamp is None:
                        result.init_stamp = stamp
                publishers[message.topic].publish(message.data)
                if lockstep and stamp is not None:
                    wanted = result.answered_s if is_image else result.boxes
                    with lock:
                        answered = lock.wait_for(lambda: stamp in wanted, answer_timeout_s)
                    if not answered and not allow_missing:
                        what = 'image' if is_image else 'init box'
                        raise BagError(f'no answer from /{node_name} within '
                                       f'{answer_timeout_s:g} s for the {what} stamped {stamp}')
        if not lockstep:
            deadline = time.perf_counter() + grace_s
            with lock:
                lock.wait_for(lambda: all(s in result.boxes for s in result.tracked_stamps()),
                              max(0.0, deadline - time.perf_counter()))
        else:  # let the last frame's remaining outputs (position, scale) arrive
            time.sleep(0.2)
    finally:
        executor.shutdown()
        spinner.join(timeout=5)
        node.destroy_node()
        rclpy.try_shutdown(context=context)

    summary = result.summary()
    log(_format_summary(summary))
    if record:
        _write_record(record, messages + truth, result, node_name, annotate, loops,
                      duration_ns)
        log(f'recorded inputs and outputs to {record}')
    if summary['missing'] and not allow_missing:
        raise BagError(f'{len(summary["missing"])} of {summary["tracked_frames"]} tracked '
                       f'frames got no box (first stamps: {summary["missing"][:5]}); pass '
                       '--allow-missing to accept that')
    if results_out:
        write_results_file(results_out, result)
        log(f'results: {results_out}')
    return result


def _wait_for_node(node, publishers, node_name, timeout_s, log) -> None:
    deadline = time.monotonic() + timeout_s
    image_topics = [t for t, p in publishers.items() if p.msg_type.__name__ in
                    ('Image', 'CompressedImage')]
    needed = list(image_topics)
    if init_topic(node_name) in publishers:
        needed.append(init_topic(node_name))
    while True:
        missing = [t for t in needed if publishers[t].get_subscription_count() == 0]
        missing += [output_topic(n, node_name) for n in ('bbox', 'status')
                    if node.count_publishers(output_topic(n, node_name)) == 0]
        if not missing:
            time.sleep(0.3)  # let both sides finish matching
            return
        if time.monotonic() > deadline:
            hint = ''
            if any(t.endswith('/compressed') for t in missing):
                hint = ' (start the node with -p image_transport:=compressed)'
            raise BagError(f'no tracker node answered within {timeout_s:g} s: nobody on '
                           f'{missing}{hint}; is `siamsa node` / `ros2 run siamsa_ros tracker` '
                           f'running with the same ROS_DOMAIN_ID?')
        time.sleep(0.05)


def _format_summary(summary: dict) -> str:
    def fmt(dist):
        if not dist:
            return 'n/a'
        return (f'p50 {dist["p50"]:.2f} ms, p90 {dist["p90"]:.2f} ms, p99 {dist["p99"]:.2f} ms, '
                f'max {dist["max"]:.2f} ms')

    return (f'answered {summary["answered"]}/{summary["tracked_frames"]} tracked frames '
            f'({summary["images"]} images played)\n'
            f'  end-to-end latency (image sent -> status received): {fmt(summary["latency_ms"])}\n'
            f'  tracker step (node-reported):                       {fmt(summary["step_ms"])}\n'
            f'  node overhead (end-to-end minus step):              '
            f'{fmt(summary["node_overhead_ms"])}')


def write_results_file(path: str, result: ReplayResult) -> None:
    """Release-format results: one ``x,y,w,h`` line per tracked frame, in bag order."""
    from siamsa_core.harness import write_results

    boxes = [result.boxes.get(s, (math.nan,) * 4) for s in result.tracked_stamps()]
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    write_results(path, boxes)


def _write_record(path, messages, result, node_name, annotate, loops, duration_ns) -> None:
    import cv2
    from visualization_msgs.msg import ImageMarker

    from siamsa_ros.conversions import box_corners_xy, compressed_to_bgr, image_to_bgr

    writer = _BagWriter(path)
    try:
        for loop in range(loops):
            for message in messages:
                shifted = _shift_stamp(message, loop * duration_ns)
                writer.write(shifted.topic, shifted.msgtype, shifted.t_ns, shifted.data)
                if annotate and shifted.msgtype in IMAGE_TYPES:
                    msg = deserialize(shifted)
                    stamp = _stamp_ns(msg)
                    compressed = shifted.msgtype.endswith('CompressedImage')
                    image = (compressed_to_bgr(msg) if compressed else image_to_bgr(msg)).copy()
                    box = result.boxes.get(stamp)
                    if box is not None and all(math.isfinite(v) for v in box):
                        x, y, w, h = (int(round(v)) for v in box)
                        cv2.rectangle(image, (x, y), (x + w, y + h), (0, 255, 0), 2)
                    from sensor_msgs.msg import CompressedImage

                    out = CompressedImage(format='jpeg',
                                          data=cv2.imencode('.jpg', image)[1].tobytes())
                    out.header = msg.header
                    writer.write(f'/{node_name}/image_annotated/compressed',
                                 'sensor_msgs/msg/CompressedImage', shifted.t_ns, out)
        for name, stamp, data in result.outputs:
            writer.write(output_topic(name, node_name), OUTPUT_TYPES[name], stamp, data)
            if name == 'bbox':
                from rclpy.serialization import deserialize_message

                polygon = deserialize_message(data, message_class(OUTPUT_TYPES['bbox']))
                marker = ImageMarker(header=polygon.header, ns='siamsa', id=0,
                                     type=ImageMarker.POLYGON, action=ImageMarker.ADD,
                                     scale=2.0)
                marker.outline_color.g, marker.outline_color.a = 1.0, 1.0
                from geometry_msgs.msg import Point

                marker.points = [Point(x=float(x), y=float(y)) for x, y in
                                 box_corners_xy(polygon_box(polygon))]
                writer.write(f'/{node_name}/bbox_marker', 'visualization_msgs/msg/ImageMarker',
                             stamp, marker)
    finally:
        writer.close()


def recorded_boxes(path: str, node_name: str = DEFAULT_NODE
                   ) -> Tuple[Dict[int, Tuple[float, ...]], Dict[int, Tuple[float, ...]]]:
    """``(predicted, ground_truth)`` boxes ``(x, y, w, h)`` by image stamp from a bag."""
    messages = read_bag(path, [output_topic('bbox', node_name), GROUND_TRUTH_TOPIC])
    predicted, truth = {}, {}
    for message in messages:
        msg = deserialize(message)
        target = predicted if message.topic == output_topic('bbox', node_name) else truth
        target[_stamp_ns(msg)] = polygon_box(msg)
    return predicted, truth


def evaluate(recorded: str, gt_bag: Optional[str] = None, node_name: str = DEFAULT_NODE,
             allow_missing: bool = False) -> dict:
    """Score a recorded replay against the ground truth with the project's OPE metrics.

    The ground truth comes from ``gt_bag`` or else from the recorded bag itself (a replay
    ``--record`` copies it). Boxes are matched by image stamp; every ground-truth frame needs a
    box unless ``allow_missing`` (a missing box then counts as NaN, no overlap).
    """
    predicted, truth = recorded_boxes(recorded, node_name)
    if gt_bag:
        truth = recorded_boxes(gt_bag, node_name)[1]
    if not truth:
        raise BagError(f'no ground truth ({GROUND_TRUTH_TOPIC}) in '
                       f'{gt_bag or recorded}')
    if not predicted:
        raise BagError(f'no recorded boxes ({output_topic("bbox", node_name)}) in {recorded}')
    stamps = sorted(truth)
    missing = [s for s in stamps if s not in predicted]
    if missing and not allow_missing:
        raise BagError(f'{len(missing)} of {len(stamps)} ground-truth frames have no recorded '
                       f'box (first stamps: {missing[:5]}); pass --allow-missing to score them '
                       'as failures')
    try:
        from siamsa_core.evaluation import evaluate_video
    except ImportError:
        raise BagError('the OPE metrics (siamsa_core.evaluation) are not available in this '
                       'version of siamsa') from None
    gt = np.array([truth[s] for s in stamps], np.float64)
    pred = np.array([predicted.get(s, (math.nan,) * 4) for s in stamps], np.float64)
    scores = dict(evaluate_video(gt, pred, mode='release'))
    scores.update({'frames': len(stamps), 'missing': len(missing)})
    positions = position_errors(gt_bag or recorded, recorded, node_name)
    if positions is not None:
        scores['position'] = positions['summary']
        from siamsa_ros.target_eval import target_errors

        target = target_errors(gt_bag or recorded, recorded, node_name)
        if target is not None:
            scores['target'] = target['summary']
    return scores


def _points_by_stamp(path: str, topic: str) -> Dict[int, Tuple[float, float, float]]:
    out = {}
    for message in read_bag(path, [topic]):
        msg = deserialize(message)
        out[_stamp_ns(msg)] = (msg.point.x, msg.point.y, msg.point.z)
    return out


def position_errors(truth_bag: str, recorded: str, node_name: str = DEFAULT_NODE
                    ) -> Optional[dict]:
    """Errors of the node's X / Y / Z and scale against ``/ground_truth/position``.

    Frames are matched by image stamp; frames without a recorded position are left out. The
    true scale is ``Z0 / Z`` (the apparent size of a fronto-parallel object grows as 1 / Z), the
    estimated one the node's ``~/scale`` ``x``. Returns None when the bag has no 3-D truth.
    Errors are absolute, in m, and relative to the true range ``|e| / Z``.
    """
    truth = _points_by_stamp(truth_bag, GROUND_TRUTH_POSITION_TOPIC)
    if not truth:
        return None
    estimate = _points_by_stamp(recorded, output_topic('position', node_name))
    scale = {}
    for message in read_bag(recorded, [output_topic('scale', node_name)]):
        msg = deserialize(message)
        scale[_stamp_ns(msg)] = msg.vector.x
    stamps = sorted(truth)
    z0 = truth[stamps[0]][2]
    matched = [s for s in stamps if s in estimate]
    true = np.array([truth[s] for s in matched], np.float64).reshape(-1, 3)
    est = np.array([estimate[s] for s in matched], np.float64).reshape(-1, 3)
    series = {'t_s': [(s - stamps[0]) / 1e9 for s in matched],
              'true_m': true.tolist(), 'estimate_m': est.tolist(),
              'true_scale': [z0 / t[2] for t in true],
              'estimate_scale': [scale.get(s, math.nan) for s in matched]}
    summary = {'frames': len(stamps), 'frames_with_position': len(matched)}
    if matched:
        error = np.abs(est - true)
        relative = error / true[:, 2:3]
        for axis, name in enumerate('xyz'):
            summary[f'{name}_median_m'] = float(np.median(error[:, axis]))
            summary[f'{name}_p90_m'] = float(np.percentile(error[:, axis], 90))
            summary[f'{name}_median_fraction_of_range'] = float(np.median(relative[:, axis]))
            summary[f'{name}_p90_fraction_of_range'] = float(np.percentile(relative[:, axis], 90))
        scale_error = np.abs(np.array(series['estimate_scale']) - np.array(series['true_scale']))
        summary['scale_median_error'] = float(np.nanmedian(scale_error))
        summary['scale_p90_error'] = float(np.nanpercentile(scale_error, 90))
    return {'summary': summary, 'series': series}


def plot_position_errors(series: dict, out_png: str, title: str = '') -> None:
    """Estimated versus true X, Y, Z and scale over time (the seed paper's real-world figure)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = series['t_s']
    true, est = np.array(series['true_m']).reshape(-1, 3), np.array(series['estimate_m'])
    est = est.reshape(-1, 3)
    figure, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    rows = [('X (m)', true[:, 0], est[:, 0]), ('Y (m)', true[:, 1], est[:, 1]),
            ('Z (m)', true[:, 2], est[:, 2]),
            ('scale', series['true_scale'], series['estimate_scale'])]
    for axis, (label, truth_values, estimate_values) in zip(axes, rows):
        axis.plot(t, truth_values, 'k-', label='truth')
        axis.plot(t, estimate_values, 'r--', label='SiamSA (pinhole)')
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
    axes[0].legend(loc='best')
    axes[-1].set_xlabel('time (s)')
    if title:
        axes[0].set_title(title)
    figure.tight_layout()
    figure.savefig(out_png, dpi=110)
    plt.close(figure)
