"""Writing what a replay saw: the recorded bag (inputs, outputs, markers) and result files."""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Sequence

from siamsa_ros.bag.io import (IMAGE_TYPES, OUTPUT_TYPES, BagMessage, BagWriter, deserialize,
                               output_topic, polygon_box, shift_stamp)
from siamsa_ros.conversions import box_marker, compressed_to_bgr, image_to_bgr, stamp_to_ns

if TYPE_CHECKING:  # replay imports this module
    from siamsa_ros.bag.replay import ReplayResult


def write_results_file(path: str, result: ReplayResult) -> None:
    """Release-format results: one ``x,y,w,h`` line per tracked frame, in bag order."""
    from siamsa_core.runs.ope import write_results

    boxes = [result.boxes.get(s, (math.nan,) * 4) for s in result.tracked_stamps()]
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    write_results(path, boxes)


def write_record(path: str, messages: Sequence[BagMessage], result: ReplayResult,
                 node_name: str, annotate: bool, loops: int, duration_ns: int) -> None:
    """Write what a replay played and saw to a new bag at ``path``.

    That is the played ``messages`` (``loops`` passes, stamps shifted by ``duration_ns`` per
    pass), the node's outputs seen in ``result``, a ``bbox_marker`` per box and, with
    ``annotate``, every image with its box drawn.
    """
    import cv2
    from sensor_msgs.msg import CompressedImage

    writer = BagWriter(path)
    try:
        for loop in range(loops):
            for message in messages:
                shifted = shift_stamp(message, loop * duration_ns)
                writer.write(shifted.topic, shifted.msgtype, shifted.t_ns, shifted.data)
                if annotate and shifted.msgtype in IMAGE_TYPES:
                    msg = deserialize(shifted)
                    stamp = stamp_to_ns(msg.header.stamp)
                    compressed = shifted.msgtype.endswith('CompressedImage')
                    image = (compressed_to_bgr(msg) if compressed else image_to_bgr(msg)).copy()
                    box = result.boxes.get(stamp)
                    if box is not None and all(math.isfinite(v) for v in box):
                        x, y, w, h = (int(round(v)) for v in box)
                        cv2.rectangle(image, (x, y), (x + w, y + h), (0, 255, 0), 2)
                    out = CompressedImage(format='jpeg',
                                          data=cv2.imencode('.jpg', image)[1].tobytes())
                    out.header = msg.header
                    writer.write(f'/{node_name}/image_annotated/compressed',
                                 'sensor_msgs/msg/CompressedImage', shifted.t_ns, out)
        for name, stamp, data in result.outputs:
            writer.write(output_topic(name, node_name), OUTPUT_TYPES[name], stamp, data)
            if name == 'bbox':
                polygon = deserialize(BagMessage('', OUTPUT_TYPES['bbox'], stamp, data))
                writer.write(f'/{node_name}/bbox_marker', 'visualization_msgs/msg/ImageMarker',
                             stamp, box_marker(polygon.header, polygon_box(polygon)))
    finally:
        writer.close()
