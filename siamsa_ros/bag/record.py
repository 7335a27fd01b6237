"""What a replay saw (``ReplayResult``) and writing it: the recorded bag and result files."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from siamsa_ros.bag.io import (IMAGE_TYPES, OUTPUT_TYPES, BagMessage, BagWriter, deserialize,
                               output_topic, polygon_box, shift_stamp)
from siamsa_ros.conversions import box_marker, compressed_to_bgr, image_to_bgr, stamp_to_ns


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
