"""``siamsa export``: two ONNX graphs plus a torch-vs-ONNX-Runtime parity check."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

import numpy as np

from siamsa_core.cli.common import add_model_arguments, load_cli_model
from siamsa_core.errors import ExportError

if TYPE_CHECKING:  # annotations only
    from siamsa_core.network.model import SiamSA


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``export`` subcommand."""
    export = commands.add_parser('export', help='export template and track ONNX graphs')
    export.add_argument('--out', required=True, help='output folder')
    export.add_argument('--parity-dataset', help='UAMT-layout dataset for real-crop parity')
    export.add_argument('--parity-video', help='video of --parity-dataset (default: first)')
    export.add_argument('--tolerance', type=float, default=None,
                        help='largest allowed |torch - onnxruntime| (default 1e-4)')
    export.add_argument('--int8', action='store_true',
                        help='also write track_int8.onnx, calibrated on real crops')
    export.add_argument('--calibration-dataset',
                        help='UAMT-layout dataset the int8 calibration crops come from '
                        '(use training data, not your evaluation set)')
    export.add_argument('--calibration-videos', nargs='*', default=(),
                        help='videos of --calibration-dataset (default: all)')
    export.add_argument('--calibration-pairs', type=int, default=8,
                        help='search crops per calibration video (default 8)')
    add_model_arguments(export)
    export.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from siamsa_core.deploy.onnx_export import (PARITY_TOLERANCE, compare_outputs, export_onnx,
                                                real_crop_pairs)
    from siamsa_core.deploy.runtimes import OnnxBackend

    if args.int8 and not args.calibration_dataset:
        raise ExportError('--int8 needs --calibration-dataset (real crops set the ranges)')
    model = load_cli_model(args)
    exported = export_onnx(model.cpu(), args.out, provenance=_provenance(args, model))
    print(f'wrote {exported.template_path} and {exported.track_path}')
    rng = np.random.default_rng(0)
    z_side, x_side = model.template_size, model.search_size
    pairs = [(rng.uniform(0, 255, (1, 3, z_side, z_side)).astype(np.float32),
              rng.uniform(0, 255, (1, 3, x_side, x_side)).astype(np.float32))]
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
    if args.int8:
        _quantize(args, model, pairs)
    return 0


def _provenance(args: argparse.Namespace, model: 'SiamSA') -> dict:
    """The checkpoint's provenance plus its file name and SHA-256 (the graphs' link to it)."""
    import os

    from siamsa_core.bundled import default_checkpoint
    from siamsa_core.network.checkpoint import file_sha256

    provenance = dict(model.checkpoint_metadata.get('provenance') or {})
    if not args.random_weights:
        path = args.checkpoint or default_checkpoint()
        provenance['checkpoint_file'] = os.path.basename(path)
        provenance['checkpoint_sha256'] = file_sha256(path)
    return provenance


def _quantize(args: argparse.Namespace, model, parity_pairs) -> None:
    from siamsa_core.deploy.runtimes import OnnxBackend
    from siamsa_core.deploy.onnx_export import compare_outputs
    from siamsa_core.deploy.quantize import calibration_pairs, quantize_track_graph

    pairs = calibration_pairs(args.calibration_dataset, args.calibration_videos,
                              args.calibration_pairs)
    description = (f'{args.calibration_dataset} ({len(pairs)} pairs'
                   + (f'; videos {" ".join(args.calibration_videos)}' if args.calibration_videos
                      else '') + ')')
    path = quantize_track_graph(args.out, pairs, description)
    print(f'wrote {path}, calibrated on {len(pairs)} crop pairs')
    diffs = compare_outputs(model.cpu(), OnnxBackend(args.out, precision='int8'), parity_pairs)
    print('int8 deviation (max |torch fp32 - int8|; measure tracking accuracy with siamsa eval):')
    for name, value in diffs.items():
        print(f'  {name:<12} {value:.3g}')
