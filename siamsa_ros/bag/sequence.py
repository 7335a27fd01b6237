"""A UAMT-layout sequence (and a simulated one's 3-D truth) written as a bag."""

from __future__ import annotations

import json
import math
import os
from typing import Optional, Sequence

import numpy as np

from siamsa_ros.bag.io import (CAMERA_INFO_TOPIC, COMPRESSED_TOPIC, DEFAULT_NODE, FRAME_ID,
                               GROUND_TRUTH_POSITION_TOPIC, GROUND_TRUTH_TOPIC, IMAGE_TOPIC,
                               START_STAMP_NS, BagError, BagWriter, box_polygon,
                               camera_info_msg, default_intrinsics, init_topic, set_stamp)


def _simulated_truth(dataset_root: str, video: str, frames: int):
    """``(positions (n, 3) m or None, (fx, fy, cx, cy) or None)`` from a simulated sequence."""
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
    set_stamp(msg.header, stamp_ns, frame_id)
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in position_m)
    return msg


def from_sequence(dataset_root: str, video: str, out: str, raw: bool = False,
                  rate_hz: float = 10.0, intrinsics: Optional[Sequence[float]] = None,
                  frame_id: str = FRAME_ID, node_name: str = DEFAULT_NODE,
                  start_ns: int = START_STAMP_NS) -> dict:
    """Write a UAMT-layout sequence as a bag (:mod:`siamsa_ros.bag` lists its topics).

    Frame ``i`` is stamped ``start_ns + round(i * 1e9 / rate_hz)``. The init box is the released
    protocol's ``(x + 0.5, y + 0.5, w, h)`` of the first ground-truth box, as ``siamsa run-ope``
    uses it. Returns a summary (frames, topics, size).
    """
    import cv2

    from sensor_msgs.msg import CompressedImage, Image

    from siamsa_core.datasets import UAMTDataset
    from siamsa_core.runs.ope import release_init_box
    from siamsa_ros.conversions import bgr_to_image_fields

    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise BagError(f'--rate must be a positive number of frames per second, got {rate_hz}')
    sequence = UAMTDataset(dataset_root, [video]).video(video)
    init_box = release_init_box(sequence.gt_xywh[0])
    positions, sim_intrinsics = _simulated_truth(dataset_root, video, len(sequence))
    intrinsics = intrinsics or sim_intrinsics
    writer = BagWriter(out)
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
                set_stamp(msg.header, stamp_ns, frame_id)
                writer.write(IMAGE_TOPIC, 'sensor_msgs/msg/Image', stamp_ns, msg)
            else:
                fmt = 'png' if path.lower().endswith('.png') else 'jpeg'
                msg = CompressedImage(format=fmt, data=encoded)
                set_stamp(msg.header, stamp_ns, frame_id)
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
