"""Arguments and helpers shared by the ``siamsa`` subcommands."""

from __future__ import annotations

import argparse
import sys

from siamsa_core.config import BACKEND_PRECISIONS, PRECISION_CHOICES
from siamsa_core.errors import ConfigError


def parse_box(text: str):
    """Parse ``x,y,w,h`` into four floats (an argparse type)."""
    try:
        values = [float(v) for v in text.replace(' ', '').split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'box must be x,y,w,h numbers, got {text!r}') from None
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f'box must be 4 numbers x,y,w,h, got {text!r}')
    return values


def video_list(text):
    """``--videos a,b`` as a list of names, or None (every video) when the option is unset."""
    return [v for v in text.split(',') if v] if text else None


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options that choose the model (checkpoint, variant, device, threads)."""
    group = parser.add_argument_group('model')
    group.add_argument('--checkpoint', help='checkpoint: the authors\' release layout (needs '
                       '--variant) or this project\'s format; default: the bundled weights')
    group.add_argument('--variant', choices=('iros22', 'tii22'),
                       help='SiamSA variant (required for release-layout checkpoints)')
    group.add_argument('--device', default='cpu', help='cpu (default), cuda, cuda:N or auto')
    group.add_argument('--threads', type=int, default=None,
                       help='torch CPU threads (default: all cores)')
    group.add_argument('--random-weights', action='store_true',
                       help='use a seeded UNTRAINED model (pipeline check only: its boxes '
                       'mean nothing)')
    group.add_argument('--width', type=float, default=1.0,
                       help='width multiplier of the --random-weights model (default 1.0)')
    group.add_argument('--seed', type=int, default=0, help='seed of the --random-weights model')
    group.add_argument('--backend', choices=tuple(BACKEND_PRECISIONS), default='torch',
                       help='inference backend (default torch; onnx = ONNX Runtime; openvino '
                       '= OpenVINO on the CPU, needs the openvino package)')
    group.add_argument('--precision', choices=PRECISION_CHOICES, default='fp32',
                       help='fp32 (default, the release\'s numbers); bf16 (torch / openvino '
                       'backends, AMX/AVX-512); int8 (onnx backend, graphs from `siamsa export '
                       '--int8`)')
    group.add_argument('--onnx-dir', help='graphs from `siamsa export` for --backend onnx / '
                       'openvino '
                       '(default: export the selected model to a temporary folder)')


def load_cli_model(args: argparse.Namespace):
    """Return the model that the model arguments select, explaining what was chosen."""
    import siamsa_core
    from siamsa_core.runtime import configure_threads, resolve_device

    configure_threads(args.threads)
    if args.checkpoint and args.random_weights:
        raise ConfigError('--checkpoint and --random-weights exclude each other')
    if args.random_weights:
        from siamsa_core.network.random_model import build_random_model

        variant = args.variant or 'iros22'
        config = siamsa_core.ModelConfig.preset(variant, args.width)
        print(f'WARNING: untrained {variant} model (width {args.width}, seed {args.seed}): '
              'boxes are meaningless; this only checks the pipeline.', file=sys.stderr)
        return build_random_model(config, args.seed).to(resolve_device(args.device))
    path = args.checkpoint
    if path is None:
        from siamsa_core.network.checkpoint import default_checkpoint

        path = default_checkpoint(
            'pass --checkpoint PATH (e.g. the authors\' model.pth with --variant iros22|tii22), '
            'or --random-weights for an untrained pipeline check')
    model = siamsa_core.load_model(path, variant=args.variant, device=args.device)
    print(f'model: {model.config.variant} from {path}', file=sys.stderr)
    return model


def load_cli_backend(args: argparse.Namespace):
    """Return ``(model, backend)`` for the model and backend options.

    ``model`` is None when ``--backend onnx --onnx-dir`` runs exported graphs alone.
    """
    from siamsa_core.deploy.builder import build_backend

    if args.backend == 'onnx' and args.onnx_dir and not (args.checkpoint or args.random_weights):
        from siamsa_core.runtime import configure_threads

        configure_threads(args.threads)
        model = None
    else:
        model = load_cli_model(args)
    return model, build_backend(model, args.backend, args.precision, args.onnx_dir,
                                args.threads)
