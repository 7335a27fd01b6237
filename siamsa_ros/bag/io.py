"""Bag I/O: topics of the bag tools, message builders, an MCAP writer and a reader.

Bags are rosbag2 directories (``metadata.yaml`` + one ``.mcap`` file) written and read with the
pure-Python ``rosbags`` package; messages are built and parsed with rclpy's own types, so the
bytes in a bag are exactly what rclpy publishes (a replayer publishes them unchanged).
"""

from __future__ import annotations

import importlib
import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, List, Optional, Sequence, Tuple

from siamsa_core.errors import SiamSAError
from siamsa_ros.conversions import box_corners_xy, polygon_bounds_xywh, stamp_to_ns
from siamsa_ros.params import NODE_NAME

if TYPE_CHECKING:
    from geometry_msgs.msg import PolygonStamped
    from sensor_msgs.msg import CameraInfo
    from std_msgs.msg import Header

IMAGE_TOPIC = '/image_raw'
COMPRESSED_TOPIC = '/image_raw/compressed'
CAMERA_INFO_TOPIC = '/camera_info'
GROUND_TRUTH_TOPIC = '/ground_truth/bbox'
GROUND_TRUTH_POSITION_TOPIC = '/ground_truth/position'
# The node's default name, so bags need no remapping.
DEFAULT_NODE = NODE_NAME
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


def message_class(msgtype: str) -> type:
    """The rclpy class of ``pkg/msg/Name``."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def set_stamp(header: Header, stamp_ns: int, frame_id: str = FRAME_ID) -> None:
    """Set a ``std_msgs/Header``'s stamp (integer ns) and frame."""
    header.stamp.sec, header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    header.frame_id = frame_id


def box_polygon(box_xywh: Sequence[float], stamp_ns: int, frame_id: str = FRAME_ID
                ) -> PolygonStamped:
    """``geometry_msgs/PolygonStamped`` of a box's 4 corners (clockwise from the top-left)."""
    from geometry_msgs.msg import Point32, PolygonStamped

    msg = PolygonStamped()
    set_stamp(msg.header, stamp_ns, frame_id)
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=0.0)
                          for x, y in box_corners_xy(box_xywh)]
    return msg


def polygon_box(msg: PolygonStamped) -> Tuple[float, float, float, float]:
    """``(x, y, w, h)`` around a polygon's points (NaN points give a NaN box)."""
    return polygon_bounds_xywh(msg.polygon.points)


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
                    frame_id: str = FRAME_ID) -> CameraInfo:
    """``sensor_msgs/CameraInfo`` of an undistorted pinhole camera (``plumb_bob``, D = 0)."""
    from sensor_msgs.msg import CameraInfo

    fx, fy, cx, cy = (float(v) for v in intrinsics)
    msg = CameraInfo(width=int(width), height=int(height), distortion_model='plumb_bob')
    set_stamp(msg.header, stamp_ns, frame_id)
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


class BagWriter:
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

    def write(self, topic: str, msgtype: str, t_ns: int, msg: Any) -> None:
        """Write ``msg`` (an rclpy message or its serialized bytes) at bag time ``t_ns``."""
        from rclpy.serialization import serialize_message

        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(topic, msgtype,
                                                                 typestore=self.typestore)
        data = msg if isinstance(msg, (bytes, bytearray, memoryview)) else serialize_message(msg)
        self.writer.write(self.connections[topic], int(t_ns), bytes(data))

    def set_custom_data(self, key: str, value: str) -> None:
        """Store a ``key: value`` string in the bag's metadata."""
        self.writer.set_custom_data(key, value)

    def close(self) -> None:
        """Finish the bag (writes its metadata)."""
        self.writer.close()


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


def deserialize(message: BagMessage) -> Any:
    """The rclpy message of a :class:`BagMessage` (raises :class:`BagError` when corrupt)."""
    from rclpy.serialization import deserialize_message

    try:
        return deserialize_message(message.data, message_class(message.msgtype))
    except Exception as exc:  # rclpy's deserializer raises binding errors of several types
        raise BagError(f'corrupt {message.msgtype} message on {message.topic} at '
                       f'{message.t_ns}: {exc}') from None


def shift_stamp(message: BagMessage, offset_ns: int) -> BagMessage:
    """A copy of a message with its header stamp (and bag time) moved by ``offset_ns``."""
    from rclpy.serialization import serialize_message

    if offset_ns == 0:
        return message
    msg = deserialize(message)
    if hasattr(msg, 'header'):
        stamp = stamp_to_ns(msg.header.stamp) + offset_ns
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    return BagMessage(message.topic, message.msgtype, message.t_ns + offset_ns,
                      serialize_message(msg))
