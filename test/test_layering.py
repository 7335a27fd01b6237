"""Dependencies point one way: siamsa_core never imports ROS; the code passes flake8."""

import ast
import os
import subprocess
import sys

from test.conftest import REPO_ROOT

ROS_MODULES = ('rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'std_srvs', 'rosbags',
               'siamsa_ros', 'builtin_interfaces', 'rosidl_runtime_py')


def test_importing_siamsa_core_loads_no_ros():
    code = ('import sys, siamsa_core, siamsa_core.cli, siamsa_core.harness; '
            f'print([m for m in sys.modules if m.split(".")[0] in {ROS_MODULES!r}])')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=REPO_ROOT).stdout
    assert out.strip() == '[]'


def test_no_siamsa_core_module_imports_ros():
    offenders = []
    for folder, _, files in os.walk(os.path.join(REPO_ROOT, 'siamsa_core')):
        for name in files:
            if not name.endswith('.py'):
                continue
            path = os.path.join(folder, name)
            with open(path, encoding='utf-8') as handle:
                tree = ast.parse(handle.read())
            for node in ast.walk(tree):
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module:
                    names = [node.module]
                offenders += [f'{path}: {n}' for n in names if n.split('.')[0] in ROS_MODULES]
    assert offenders == []


def test_flake8():
    proc = subprocess.run([sys.executable, '-m', 'flake8', 'siamsa_core', 'siamsa_ros', 'test',
                           'setup.py'], capture_output=True, text=True, cwd=REPO_ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
