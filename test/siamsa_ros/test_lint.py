"""ament linters on the ROS package, as ``colcon test`` runs them (ament_flake8, ament_pep257)."""

import subprocess
import sys

from test.conftest import REPO_ROOT


def _ament(tool, *args):
    code = f'import sys; from {tool}.main import main; sys.exit(main(argv={list(args)!r}))'
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=REPO_ROOT, timeout=300)


def test_ament_flake8():
    proc = _ament('ament_flake8', '--config', 'setup.cfg', 'siamsa_ros', 'test/siamsa_ros')
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_ament_pep257():
    # The project's docstrings follow the Google convention (Args: / Returns: / Raises:, summary
    # on the first line), as siamsa_core; __init__ and magic methods are documented by their
    # class, as ament's own convention allows.
    proc = _ament('ament_pep257', 'siamsa_ros', '--convention', 'google', '--add-ignore',
                  'D105', 'D107')
    assert proc.returncode == 0, proc.stdout + proc.stderr
