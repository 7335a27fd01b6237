"""``siamsa sim approach``: render a synthetic UAM approach with exact 3-D truth."""

from __future__ import annotations

import argparse
import dataclasses

from siamsa_core.errors import ConfigError


def _intrinsics(text: str):
    try:
        values = [float(v) for v in text.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected fx,fy,cx,cy, got {text!r}') from None
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f'expected fx,fy,cx,cy, got {text!r}')
    return values


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``sim`` command group."""
    sim = commands.add_parser('sim', help='synthetic UAM approach sequences')
    kinds = sim.add_subparsers(dest='sim_command', metavar='KIND', required=True)
    approach = kinds.add_parser('approach', help='a camera flying up to a planar object')
    approach.add_argument('--out', required=True, help='output dataset root (UAMT layout)')
    approach.add_argument('--name', default=None, help='video name (default approach_<seed>)')
    approach.add_argument('--seed', type=int, default=0)
    approach.add_argument('--frames', type=int, default=100)
    approach.add_argument('--profile', choices=_profiles(), default='default',
                          help='which disturbances are on (default: wobble, wind, blur, '
                          'illumination, viewpoint)')
    approach.add_argument('--size', default='800x600', help='image size WxH (default 800x600)')
    approach.add_argument('--camera-info', type=_intrinsics,
                          help='fx,fy,cx,cy in px (default fx=fy=620, centred)')
    approach.add_argument('--start-range', type=float, default=4.0, help='first distance, m')
    approach.add_argument('--end-range', type=float, default=0.45, help='last distance, m')
    approach.add_argument('--textures', choices=_texture_kinds(), default='photo',
                          help='photo: CC0 / public-domain photographs shipped with '
                          'scikit-image (default); procedural: colour noise, no photographs')
    for field in dataclasses.fields(_disturbances()):
        approach.add_argument(f'--{field.name.replace("_", "-")}', dest=field.name,
                              choices=('on', 'off'), default=None,
                              help=f'switch {field.name} regardless of --profile')
    approach.set_defaults(func=run)


def _profiles():
    from siamsa_core.sim.approach import PROFILES

    return tuple(PROFILES)


def _texture_kinds():
    from siamsa_core.sim.textures import TEXTURE_KINDS

    return TEXTURE_KINDS


def _disturbances():
    from siamsa_core.sim.approach import Disturbances

    return Disturbances


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from tqdm import tqdm

    from siamsa_core.sim.approach import PROFILES, ApproachConfig, CameraIntrinsics, \
        render_approach
    from siamsa_core.sim.uamt_writer import export_uamt

    try:
        width, height = (int(v) for v in args.size.lower().split('x'))
    except ValueError:
        raise ConfigError(f'--size must be WxH, got {args.size!r}') from None
    if args.camera_info:
        fx, fy, cx, cy = args.camera_info
    else:
        fx = fy = 620.0 * width / 800
        cx, cy = (width - 1) / 2, (height - 1) / 2
    overrides = {f.name: getattr(args, f.name) == 'on' for f in
                 dataclasses.fields(_disturbances()) if getattr(args, f.name) is not None}
    disturbances = dataclasses.replace(PROFILES[args.profile], **overrides)
    config = ApproachConfig(camera=CameraIntrinsics(width, height, fx, fy, cx, cy),
                            frames=args.frames, start_range_m=args.start_range,
                            end_range_m=args.end_range, disturbances=disturbances,
                            seed=args.seed, textures=args.textures)
    name = args.name or f'approach_{args.seed:04d}'
    with tqdm(total=config.frames, desc=name, unit='frame') as bar:
        count = export_uamt(render_approach(config), config, args.out, name, progress=bar)
    print(f'wrote {count} frames of {name} to {args.out} (attributes: '
          f'{",".join(disturbances.attributes())})')
    return 0
