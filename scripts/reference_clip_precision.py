#!/usr/bin/env python3
"""Largest box deviation of each inference precision from the release on the reference clip.

The reference clip (``../shared/reference/iros_small_tracker.npz``: the authors' tracker run with
``iros_small.pth``) is tracked by every backend / precision in two ways: *per step* (each step
starts from the release's own state, as the reference tests do, so errors do not add up) and
*free running* (the backend's own boxes feed the next step). Prints the largest deviation of the
box ``x, y, w, h`` from the release's, px, and of the score. int8 uses a graph calibrated on
``../shared/datasets/train`` crops.

    .venv/bin/python scripts/reference_clip_precision.py [--threads 2]
"""

import argparse
import dataclasses
import os
import sys
import tempfile

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
SHARED = os.path.join(os.path.dirname(REPO), 'shared')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    import siamsa_core
    from siamsa_core import SiamSATracker
    from siamsa_core.deploy.builder import build_backend
    from siamsa_core.deploy.onnx_export import export_onnx
    from siamsa_core.deploy.quantize import calibration_pairs, quantize_track_graph

    reference = os.path.join(SHARED, 'reference')
    model = siamsa_core.load_model(os.path.join(reference, 'iros_small.pth'), variant='iros22')
    clip = np.load(os.path.join(reference, 'iros_small_tracker.npz'))
    frames, release = clip['frames'], clip['bbox']
    with tempfile.TemporaryDirectory(prefix='siamsa_refclip_') as out:
        export_onnx(model, out)
        quantize_track_graph(out, calibration_pairs(
            os.path.join(SHARED, 'datasets', 'train'),
            ['UAV123_10fps_bike1', 'UAVDT_S1606', 'other_Biker', 'OTB_MotorRolling'], 4),
            'four train videos')
        paths = [('torch', 'fp32'), ('torch', 'bf16'), ('onnx', 'fp32'), ('onnx', 'int8'),
                 ('openvino', 'fp32'), ('openvino', 'bf16'), ('openvino', 'int8')]
        print(f'reference clip: {len(frames) - 1} steps, release boxes from iros_small.pth')
        print(f'{"path":16s} {"per step: box px":>17s} {"score":>9s} '
              f'{"free running: box px":>21s}')
        for backend_name, precision in paths:
            backend = build_backend(model, backend_name, precision,
                                    onnx_dir=None if backend_name == 'torch' else out,
                                    num_threads=args.threads)
            tracker = SiamSATracker(backend)
            start = tracker.start(frames[0], clip['init_box'])
            box_step, score_step = 0.0, 0.0
            for t in range(1, len(frames)):
                before = clip['state_before'][t - 1]
                state = dataclasses.replace(start, center_xy=before[:2].copy(),
                                            size_wh=before[2:].copy())
                _, result = tracker.step(state, frames[t])
                box_step = max(box_step, float(np.abs(np.subtract(result.box_xywh,
                                                                  release[t - 1])).max()))
                score_step = max(score_step, abs(result.score - float(clip['best_score'][t - 1])))
            state, box_free = tracker.start(frames[0], clip['init_box']), 0.0
            for t in range(1, len(frames)):
                state, result = tracker.step(state, frames[t])
                box_free = max(box_free, float(np.abs(np.subtract(result.box_xywh,
                                                                  release[t - 1])).max()))
            print(f'{backend_name + " " + precision:16s} {box_step:17.4f} {score_step:9.5f} '
                  f'{box_free:21.4f}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
