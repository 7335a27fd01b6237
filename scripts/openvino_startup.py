#!/usr/bin/env python3
"""Cold and warm start-up of the OpenVINO backend (graph read + compile), with and without its
compiled-model cache: what a node restart costs.

    .venv/bin/python scripts/openvino_startup.py [--onnx-dir DIR] [--precision fp32|bf16|int8]

Without ``--onnx-dir`` the bundled default model is exported to a temporary folder first.
Prints seconds per start: no cache, cache cold (first start fills it), cache warm.
"""

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from siamsa_core.deploy.onnx_export import export_onnx  # noqa: E402
from siamsa_core.deploy.runtimes import OpenVinoBackend  # noqa: E402
from siamsa_core.network.checkpoint import BUNDLED_WEIGHTS, load_model  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--onnx-dir',
                        help='graphs from siamsa export (default: the bundled model)')
    parser.add_argument('--precision', default='fp32', choices=('fp32', 'bf16', 'int8'))
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix='siamsa_ov_start_') as work:
        onnx_dir = args.onnx_dir
        if not onnx_dir:
            onnx_dir = os.path.join(work, 'onnx')
            export_onnx(load_model(BUNDLED_WEIGHTS), onnx_dir)

        def start(cache_dir=None) -> float:
            begin = time.perf_counter()
            OpenVinoBackend(onnx_dir, precision=args.precision, num_threads=args.threads,
                            cache_dir=cache_dir)
            return time.perf_counter() - begin

        none = [start() for _ in range(args.repeats)]
        cold, warm = [], []
        for i in range(args.repeats):
            cache = os.path.join(work, f'cache{i}')
            cold.append(start(cache))
            warm.append(start(cache))
        for name, values in (('no cache', none), ('cache cold', cold), ('cache warm', warm)):
            values = sorted(values)
            print(f'{args.precision} {name:10s} median {values[len(values) // 2]:.3f} s  '
                  f'(min {values[0]:.3f}, max {values[-1]:.3f}, {len(values)} starts)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
