"""The ``siamsa`` command line: ``siamsa <command> ...`` (``siamsa --help`` lists them).

Each subcommand lives in its own module with a ``register(subparsers)`` function; add new ones
to :data:`COMMAND_MODULES`. Packages that build on siamsa_core (the ROS package) add commands
through the ``siamsa.commands`` entry-point group, so siamsa_core never imports them.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import sys
from typing import List, Optional

from siamsa_core.errors import SiamSAError

PLUGIN_GROUP = 'siamsa.commands'
COMMAND_MODULES = (
    'siamsa_core.cli.ope',
    'siamsa_core.cli.track',
    'siamsa_core.cli.checkpoints',
    'siamsa_core.cli.export',
    'siamsa_core.cli.bench',
    'siamsa_core.cli.sim',
    'siamsa_core.cli.train',
    'siamsa_core.cli.prepare',
    'siamsa_core.cli.eval',
    'siamsa_core.cli.compare',
    'siamsa_core.cli.cv',
    'siamsa_core.cli.tune',
)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of the ``siamsa`` command."""
    from siamsa_core._version import __version__

    parser = argparse.ArgumentParser(prog='siamsa', description='SiamSA tracker tools.')
    parser.add_argument('--version', action='version', version=f'siamsa {__version__}')
    commands = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(commands)
    for entry_point in importlib.metadata.entry_points(group=PLUGIN_GROUP):
        entry_point.load()(commands)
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
