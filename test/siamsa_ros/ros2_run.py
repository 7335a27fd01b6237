"""A stand-in for ``ros2 run PKG EXE`` (ros2cli is not installable from PyPI).

Applies the same lookup rule as ``ros2 run``: the first prefix on ``AMENT_PREFIX_PATH`` that has
``share/ament_index/resource_index/packages/PKG`` is the package's prefix, and the command is the
single executable file named ``EXE`` found under ``<prefix>/lib/PKG/``. Remaining arguments
(``--ros-args ...``) are passed through.
"""

import os
import sys
from typing import Optional


class LookupFailure(LookupError):
    """The package or its executable cannot be found (what ``ros2 run`` reports)."""


def package_prefix(package: str, prefix_path: Optional[str] = None) -> str:
    """The install prefix of ``package`` from the ament resource index."""
    path = os.environ.get('AMENT_PREFIX_PATH', '') if prefix_path is None else prefix_path
    for prefix in (p for p in path.split(os.pathsep) if p):
        marker = os.path.join(prefix, 'share', 'ament_index', 'resource_index', 'packages',
                              package)
        if os.path.isfile(marker):
            return prefix
    raise LookupFailure(f'Package {package!r} not found')


def executable_path(package: str, executable: str, prefix_path: Optional[str] = None) -> str:
    """The single executable named ``executable`` under ``<prefix>/lib/<package>/``."""
    libdir = os.path.join(package_prefix(package, prefix_path), 'lib', package)
    found = []
    for folder, _, files in os.walk(libdir):
        found += [os.path.join(folder, f) for f in files
                  if f == executable and os.access(os.path.join(folder, f), os.X_OK)]
    if not found:
        raise LookupFailure(f'No executable found: {executable!r} in {libdir}')
    if len(found) > 1:
        raise LookupFailure(f'Multiple executables found: {found}')
    return found[0]


if __name__ == '__main__':
    if len(sys.argv) < 3:
        sys.exit('usage: ros2_run.py PACKAGE EXECUTABLE [args ...]')
    command = executable_path(sys.argv[1], sys.argv[2])
    os.execv(command, [command] + sys.argv[3:])
