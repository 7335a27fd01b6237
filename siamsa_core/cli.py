"""The ``siamsa`` command line: ``siamsa <command> ...`` (``siamsa --help`` lists them)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import List, Optional

from siamsa_core.errors import ConfigError, SiamSAError

DEFAULT_WEIGHTS = os.path.join(os.path.dirname(__file__), 'weights', 'default.pt')


def _parse_box(text: str):
    try:
        values = [float(v) for v in text.replace(' ', '').split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'box must be x,y,w,h numbers, got {text!r}') from None
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f'box must be 4 numbers x,y,w,h, got {text!r}')
    return values


def _add_model_arguments(parser: argparse.ArgumentParser) -> None:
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


def load_cli_model(args: argparse.Namespace):
    """Return the model that the model arguments select, explaining what was chosen."""
    import siamsa_core
    from siamsa_core.runtime import configure_threads, resolve_device

    configure_threads(args.threads)
    if args.checkpoint and args.random_weights:
        raise ConfigError('--checkpoint and --random-weights exclude each other')
    if args.random_weights:
        from siamsa_core.random_model import build_random_model

        variant = args.variant or 'iros22'
        config = siamsa_core.ModelConfig.preset(variant, args.width)
        print(f'WARNING: untrained {variant} model (width {args.width}, seed {args.seed}): '
              'boxes are meaningless; this only checks the pipeline.', file=sys.stderr)
        return build_random_model(config, args.seed).to(resolve_device(args.device))
    path = args.checkpoint
    if path is None:
        if not os.path.isfile(DEFAULT_WEIGHTS):
            raise ConfigError(
                'no default weights are bundled with this version of siamsa yet: pass '
                '--checkpoint PATH (e.g. the authors\' model.pth with --variant iros22|tii22), '
                'or --random-weights for an untrained pipeline check')
        path = DEFAULT_WEIGHTS
    model = siamsa_core.load_model(path, variant=args.variant, device=args.device)
    print(f'model: {model.config.variant} from {path}', file=sys.stderr)
    return model


def _cmd_run_ope(args: argparse.Namespace) -> int:
    import siamsa_core
    from siamsa_core.datasets import UAMTDataset
    from siamsa_core.harness import run_ope

    videos = [v for v in args.videos.split(',') if v] if args.videos else None
    dataset = UAMTDataset(args.dataset, videos)
    model = load_cli_model(args)
    config = siamsa_core.TrackerConfig.preset(model.config.variant)
    print(f'OPE on {dataset.root}: {len(dataset)} videos -> {args.out}', file=sys.stderr)
    run_ope(lambda: siamsa_core.SiamSATracker(model, config), dataset, args.out,
            progress=not args.no_progress)
    return 0


def _open_frames(source: str):
    """Yield BGR frames of an image folder or a video file."""
    import cv2

    from siamsa_core.datasets import list_frames, read_image_bgr

    if os.path.isdir(source):
        for path in list_frames(source):
            yield read_image_bgr(path)
        return
    if not os.path.isfile(source):
        raise ConfigError(f'input not found: {source}')
    capture = cv2.VideoCapture(source)
    if not capture.isOpened():
        raise ConfigError(f'cannot open video file {source}')
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            yield frame
    finally:
        capture.release()


def _cmd_track(args: argparse.Namespace) -> int:
    import cv2

    import siamsa_core
    from siamsa_core.harness import format_box_line

    model = load_cli_model(args)
    tracker = siamsa_core.SiamSATracker(model, siamsa_core.TrackerConfig.preset(
        model.config.variant))
    writer = None
    lines, step_s = [], []
    colors = {'tracking': (0, 255, 0), 'low_confidence': (0, 200, 255), 'lost': (0, 0, 255)}
    for index, frame in enumerate(_open_frames(args.input)):
        if index == 0:
            tracker.init(frame, args.init)
            box, label = list(args.init), 'init'
        else:
            start = time.perf_counter()
            result = tracker.update(frame)
            step_s.append(time.perf_counter() - start)
            box, label = list(result.box_xywh), result.status.value
            label = f'{label} {result.score:.2f}'
        lines.append(format_box_line(box))
        if args.video_out:
            if writer is None:
                height, width = frame.shape[:2]
                writer = cv2.VideoWriter(args.video_out, cv2.VideoWriter_fourcc(*'mp4v'),
                                         args.fps, (width, height))
                if not writer.isOpened():
                    raise ConfigError(f'cannot write video {args.video_out}')
            x, y, w, h = (int(round(v)) for v in box)
            color = colors.get(label.split()[0], (255, 255, 0))
            cv2.rectangle(frame, (x, y), (x + w, y + h), color, 2)
            cv2.putText(frame, f'#{index} {label}', (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                        color, 2)
            writer.write(frame)
    if writer is not None:
        writer.release()
    if not lines:
        raise ConfigError(f'no frames in {args.input}')
    text = '\n'.join(lines) + '\n'
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, 'w', encoding='utf-8') as handle:
            handle.write(text)
    else:
        sys.stdout.write(text)
    if step_s:
        mean_ms = 1e3 * sum(step_s) / len(step_s)
        print(f'{len(lines)} frames, tracker step {mean_ms:.1f} ms mean '
              f'({1e3 / mean_ms:.1f} fps)', file=sys.stderr)
    return 0


def _cmd_convert(args: argparse.Namespace) -> int:
    from siamsa_core.checkpoint import convert_release_checkpoint

    model = convert_release_checkpoint(args.input, args.out, args.variant,
                                       group_norm_groups=args.group_norm_groups,
                                       note=args.note)
    config = model.config
    print(f'converted {args.input} -> {args.out}: {config.variant}, backbone '
          f'{list(config.backbone_channels)}, head {config.head_channels}, '
          f'GroupNorm {config.group_norm_groups} groups')
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from siamsa_core.checkpoint import read_checkpoint

    contents = read_checkpoint(args.checkpoint)
    info = {'layout': contents.layout, 'tensors': len(contents.state_dict),
            'parameters': int(sum(t.numel() for k, t in contents.state_dict.items()
                                  if not k.endswith(('running_mean', 'running_var',
                                                     'num_batches_tracked', 'basis'))))}
    if contents.model_config is not None:
        info['model_config'] = contents.model_config.to_dict()
    info.update(contents.metadata)
    print(json.dumps(info, indent=2, default=str))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of the ``siamsa`` command."""
    from siamsa_core import __version__

    parser = argparse.ArgumentParser(prog='siamsa', description='SiamSA tracker tools.')
    parser.add_argument('--version', action='version', version=f'siamsa {__version__}')
    commands = parser.add_subparsers(dest='command', metavar='COMMAND')

    ope = commands.add_parser('run-ope', help='one-pass evaluation over a UAMT-layout dataset')
    ope.add_argument('--dataset', required=True, help='dataset root (data_seq/ and anno/)')
    ope.add_argument('--out', required=True, help='folder for <video>.txt result files')
    ope.add_argument('--videos', help='comma-separated subset of videos')
    ope.add_argument('--no-progress', action='store_true', help='no progress bars')
    _add_model_arguments(ope)
    ope.set_defaults(func=_cmd_run_ope)

    track = commands.add_parser('track', help='track one image folder or video file')
    track.add_argument('--input', required=True, help='image folder or video file')
    track.add_argument('--init', required=True, type=_parse_box,
                       help='init box x,y,w,h in px of the first frame')
    track.add_argument('--out', help='box file to write (default: stdout)')
    track.add_argument('--video-out', help='annotated video to write (.mp4)')
    track.add_argument('--fps', type=float, default=10.0, help='fps of --video-out')
    _add_model_arguments(track)
    track.set_defaults(func=_cmd_track)

    convert = commands.add_parser('convert', help='release checkpoint -> project format')
    convert.add_argument('--input', required=True, help='the authors\' model.pth')
    convert.add_argument('--variant', required=True, choices=('iros22', 'tii22'))
    convert.add_argument('--out', required=True, help='output checkpoint (.pt)')
    convert.add_argument('--group-norm-groups', type=int, default=None,
                         help='GroupNorm groups of a width-reduced checkpoint (default: '
                         'min(32, channels // 4))')
    convert.add_argument('--note', help='free text stored in the provenance')
    convert.set_defaults(func=_cmd_convert)

    info = commands.add_parser('info', help='print a checkpoint\'s layout, config, provenance')
    info.add_argument('checkpoint')
    info.set_defaults(func=_cmd_info)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of the ``siamsa`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, 'func', None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except SiamSAError as exc:
        print(f'siamsa {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
