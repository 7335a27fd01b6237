"""Talk to a running ``siamsa_tracker`` over DDS the way a camera and an operator do.

Standalone on purpose (rclpy and the message packages only, nothing of this project), so it
runs in any environment that has the ROS 2 wheels, such as the torch-free Python 3.12 venv of
``test_jazzy_workspace.py``. It publishes synthetic ``bgr8`` images (a textured card moving
over a noise background) on ``image_raw``, waits for the node's first ``~/status``, sends the
card's box on ``~/init_roi`` and waits for ``--tracked`` frames with status ``tracking`` or
``low_confidence``. It prints one JSON line: ``first_status_wall_s`` (``time.time()`` when the
first status arrived), ``statuses`` (status names in order), ``scores``, ``frames_sent``, ``ok``.
Exit code 0 when the node answered as expected, 1 otherwise.
"""

import argparse
import json
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, RegionOfInterest

WIDTH, HEIGHT = 320, 240
CARD_W, CARD_H = 60, 40


def frame(index, background, card):
    """Frame ``index`` (uint8 HxWx3 BGR) and the card's box ``(x, y, w, h)`` px in it."""
    x, y = 100 + 2 * index, 90 + index
    image = background.copy()
    image[y:y + CARD_H, x:x + CARD_W] = card
    return image, (x, y, CARD_W, CARD_H)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--node', default='siamsa_tracker')
    parser.add_argument('--timeout', type=float, default=120.0, help='seconds for everything')
    parser.add_argument('--tracked', type=int, default=3, help='tracked frames to wait for')
    parser.add_argument('--period', type=float, default=0.2, help='seconds between images')
    args = parser.parse_args(argv)

    rng = np.random.default_rng(17)
    background = rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    card = np.zeros((CARD_H, CARD_W, 3), np.uint8)
    card[:, :, 2] = 220
    card[::8, :, 1] = 255
    card[:, ::8, 0] = 255

    rclpy.init()
    node = rclpy.create_node('siamsa_dds_probe')
    reliable = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, depth=10,
                          durability=DurabilityPolicy.VOLATILE)
    images = node.create_publisher(Image, 'image_raw', reliable)
    roi = node.create_publisher(RegionOfInterest, f'/{args.node}/init_roi', reliable)
    seen = {'statuses': [], 'scores': [], 'first_status_wall_s': None}

    def on_status(msg):
        if seen['first_status_wall_s'] is None:
            seen['first_status_wall_s'] = time.time()
        for entry in msg.status:
            values = {kv.key: kv.value for kv in entry.values}
            seen['statuses'].append(values.get('status', entry.message))
            seen['scores'].append(float(values.get('score', 'nan')))

    node.create_subscription(DiagnosticArray, f'/{args.node}/status', on_status, reliable)
    deadline = time.monotonic() + args.timeout
    index, sent_init, ok = 0, False, False
    next_image = time.monotonic()
    while time.monotonic() < deadline:
        if time.monotonic() >= next_image:
            image, box = frame(index % 40, background, card)
            msg = Image(height=HEIGHT, width=WIDTH, encoding='bgr8', is_bigendian=0,
                        step=WIDTH * 3, data=image.tobytes())
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = 'camera_color_optical_frame'
            images.publish(msg)
            index += 1
            next_image = time.monotonic() + args.period
            if seen['statuses'] and not sent_init:
                roi.publish(RegionOfInterest(x_offset=box[0], y_offset=box[1], width=box[2],
                                             height=box[3]))
                sent_init = True
        rclpy.spin_once(node, timeout_sec=0.02)
        tracked = sum(s in ('tracking', 'low_confidence') for s in seen['statuses'])
        if tracked >= args.tracked:
            ok = True
            break
    print(json.dumps({**seen, 'frames_sent': index, 'ok': ok}))
    node.destroy_node()
    rclpy.shutdown()
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
