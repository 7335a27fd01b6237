"""Cost and accuracy of ``size_source='flow'``'s measurement alone, on the demo clip.

For each pair of consecutive frames of the demo clip (as its bag carries them, JPEG-decoded):
the grey conversion plus :func:`siamsa_core.tracking.flow_scale.measure_scale` with the truth
box of the earlier frame and the truth motion as the seed, timed; and the measured scale
change against the truth box's ``sqrt(w h)`` change. Printed: time per frame (p50 / p90 / max,
ms, one thread), the share of frames measured, and the scale error per frame (median and
p90 of ``|ln(measured / true)|``) and summed over the clip (drift).

    python scripts/flow_scale_bench.py
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main() -> int:
    import cv2

    from approach_range_report import demo_frames
    from siamsa_core.tracking.flow_scale import measure_scale, to_gray

    cv2.setNumThreads(1)
    frames = demo_frames()
    boxes = np.array([f.box_xywh for f in frames], np.float64)
    centres = boxes[:, :2] + boxes[:, 2:] / 2
    previous = to_gray(frames[0].image_bgr)
    times, errors, measured = [], [], 0
    drift = 0.0
    for index in range(1, len(frames)):
        start = time.perf_counter()
        gray = to_gray(frames[index].image_bgr)
        result = measure_scale(previous, gray, boxes[index - 1],
                               centres[index] - centres[index - 1])
        times.append(time.perf_counter() - start)
        previous = gray
        true = 0.5 * np.log(boxes[index, 2:].prod() / boxes[index - 1, 2:].prod())
        if result is not None:
            measured += 1
            errors.append(np.log(result.scale) - true)
            drift += errors[-1]
    times_ms = 1e3 * np.array(times)
    abs_err = np.abs(errors)
    print(f'flow scale on the demo clip ({len(times)} frame pairs): time p50 '
          f'{np.median(times_ms):.2f} ms, p90 {np.percentile(times_ms, 90):.2f} ms, max '
          f'{times_ms.max():.2f} ms; measured {measured}/{len(times)}; |ln error| per frame '
          f'median {np.median(abs_err):.4f}, p90 {np.percentile(abs_err, 90):.4f}; summed '
          f'{drift:+.4f} (against the truth boxes, which a turning card misleads too)')
    return 0


if __name__ == '__main__':
    sys.path.insert(0, __file__.rsplit('/', 1)[0])
    sys.exit(main())
