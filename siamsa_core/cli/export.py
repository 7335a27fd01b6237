"""``siamsa export``: two ONNX graphs plus a torch-vs-ONNX-Runtime parity check."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from siamsa_core.cli.common import add_model_arguments, load_cli_model
from siamsa_core.errors import ExportError


def register(commands) -> None:
    """Add the ``export`` subcommand."""
    export = commands.add_parser('export', help='export template and track ONNX graphs')
    export.add_argument('--out', required=True, help='output folder')
    export.add_argument('--parity-dataset', help='UAMT-layout dataset for real-crop parity')
    export.add_argument('--parity-video', help='video of --parity-dataset (default: first)')
    export.add_argument('--tolerance', type=float, default=None,
                        help='largest allowed |torch - onnxruntime| (default 1e-4)')
    add_model_arguments(export)
    export.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from siamsa_core.backends import OnnxBackend
    from siamsa_core.export import PARITY_TOLERANCE, compare_outputs, export_onnx, real_crop_pairs

    model = load_cli_model(args)
    exported = export_onnx(model.cpu(), args.out,
                           provenance=model.checkpoint_metadata.get('provenance'))
    print(f'wrote {exported.template_path} and {exported.track_path}')
    rng = np.random.default_rng(0)
    pairs = [(rng.uniform(0, 255, (1, 3, 127, 127)).astype(np.float32),
              rng.uniform(0, 255, (1, 3, 287, 287)).astype(np.float32))]
    if args.parity_dataset:
        from siamsa_core.datasets import UAMTDataset

        video = args.parity_video or UAMTDataset(args.parity_dataset).video_names[0]
        pairs += real_crop_pairs(args.parity_dataset, video)
    diffs = compare_outputs(model.cpu(), OnnxBackend(args.out), pairs)
    tolerance = PARITY_TOLERANCE if args.tolerance is None else args.tolerance
    print(f'parity over {len(pairs)} crop pairs (max |torch - onnxruntime|):')
    for name, value in diffs.items():
        print(f'  {name:<12} {value:.3g}')
    worst = max(diffs.values())
    if worst > tolerance:
        raise ExportError(f'parity check failed: {worst:.3g} > {tolerance:g}')
    print(f'parity ok (<= {tolerance:g})', file=sys.stderr)
    return 0
