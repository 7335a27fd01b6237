#!/usr/bin/env python3
"""What one camera image costs the console process, stage by stage (ms, median of ``--repeat``).

The benchmark's camera frame (800x600 bgr8, the rig's scenery) through what the console does
with it: DDS deserialisation into ``sensor_msgs/Image`` (rclpy), the numpy view, the display
shrink (``display_image``) and JPEG encoding, at full size and shrunk; OpenCV on 1 thread.

    .venv/bin/python scripts/console_profile.py [--repeat 50]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from scripts.click_proposal_report import cpu_name  # noqa: E402


def median_ms(function, repeat: int) -> float:
    """Median wall time of ``function()`` over ``repeat`` calls, ms."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append((time.perf_counter() - start) * 1e3)
    return float(np.median(times))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=50)
    args = parser.parse_args()
    import cv2
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Image

    from siamsa_ros.console.bridge import display_image
    from siamsa_ros.conversions import image_to_bgr
    from test.siamsa_ros.console_rig import camera_frame
    from test.siamsa_ros.rostest_utils import make_image

    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 1.0, size=(600, 800, 3)).astype(np.float32)
    blurred = cv2.GaussianBlur(noise, (0, 0), 12)
    background = np.clip(60 + blurred * (25 / blurred.std()), 0, 255).astype(np.uint8)
    image = camera_frame(1.0, background)
    serialized = serialize_message(make_image(image, 1))
    message = deserialize_message(serialized, Image)
    small = display_image(image, 640)
    quality = [cv2.IMWRITE_JPEG_QUALITY, 80]
    rows = [
        ('deserialise sensor_msgs/Image (rclpy)',
         lambda: deserialize_message(serialized, Image)),
        ('image_to_bgr (numpy view)', lambda: image_to_bgr(message)),
        ('display_image 800 -> 400 (whole factor, INTER_AREA)',
         lambda: display_image(image, 640)),
        ('cv2.resize 800 -> 640 (INTER_AREA, not used)',
         lambda: cv2.resize(image, (640, 480), interpolation=cv2.INTER_AREA)),
        ('JPEG q80 800x600', lambda: cv2.imencode('.jpg', image, quality)),
        (f'JPEG q80 {small.shape[1]}x{small.shape[0]}', lambda: cv2.imencode('.jpg', small,
                                                                             quality)),
    ]
    print(f'CPU: {cpu_name()} ({os.cpu_count()} cores visible; load average '
          f'{os.getloadavg()[0]:.1f}); median of {args.repeat}')
    for name, function in rows:
        print(f'{median_ms(function, args.repeat):7.2f} ms  {name}')
    print(f'JPEG bytes: {len(cv2.imencode(".jpg", image, quality)[1])} at 800x600, '
          f'{len(cv2.imencode(".jpg", small, quality)[1])} at {small.shape[1]}x{small.shape[0]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
