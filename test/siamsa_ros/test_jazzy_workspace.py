"""A Jazzy user's install, end to end: Python 3.12, a colcon workspace, ``ros2 run``, no torch.

What README *ROS 2 Jazzy workspace* tells a user without ``/opt/ros``: a fresh Python 3.12 venv
with the ROS 2 wheels and the torch-free runtime (``requirements-jazzy.txt``), ``colcon build``
of this package in a workspace, then in a new, clean shell ``source install/setup.bash`` and the
installed ``lib/siamsa_ros/tracker`` found the way ``ros2 run`` finds it. The node must start on
the bundled ONNX graphs (backend ``auto``, torch absent) and answer a DDS client in the same
venv: images and an init box in, ``~/status`` with ``tracking`` out.

The venv is cached in ``~/.cache/siamsa/py312-venv-<hash of requirements-jazzy.txt>`` (first
run: about a minute of pip with a warm pip cache; later runs reuse it). Skipped, with the
reason, when no Python 3.12 is found (``$SIAMSA_PYTHON312``, ``python3.12`` on PATH or pyenv).
"""

import glob
import hashlib
import json
import os
import random
import shutil
import subprocess
import sys
import time

import pytest
import torch

from test.conftest import REPO_ROOT
from test.siamsa_ros.conftest import installed_env
from test.siamsa_ros.processes import stop
from test.siamsa_ros.ros2_run import executable_path

REQUIREMENTS = os.path.join(REPO_ROOT, 'requirements-jazzy.txt')
PROBE = os.path.join(REPO_ROOT, 'test', 'siamsa_ros', 'dds_probe.py')
ROS2_RUN = os.path.join(REPO_ROOT, 'test', 'siamsa_ros', 'ros2_run.py')
# What colcon needs of the source tree (what a user clones into ws/src/siamsa_ros).
PACKAGE_FILES = ('setup.py', 'setup.cfg', 'package.xml', 'resource', 'siamsa_core', 'siamsa_ros',
                 'config', 'msg_conventions.md')


def _python312():
    candidates = [os.environ.get('SIAMSA_PYTHON312'), shutil.which('python3.12')]
    candidates += sorted(glob.glob(os.path.expanduser('~/.pyenv/versions/3.12*/bin/python3.12')))
    for path in candidates:
        if not (path and os.access(path, os.X_OK)):
            continue
        # A pyenv shim on PATH exists but may not run (no 3.12 selected): ask the interpreter.
        proc = subprocess.run([path, '-c', 'import sys; print(sys.version_info[:2] == (3, 12), '
                               'sys.executable)'], capture_output=True, text=True, timeout=60)
        fields = proc.stdout.split()
        if proc.returncode == 0 and fields and fields[0] == 'True':
            return fields[1]
    return None


def _cached_venv(python):
    """The 3.12 venv of ``requirements-jazzy.txt``, made once per requirement list."""
    import fcntl

    with open(REQUIREMENTS, 'rb') as handle:
        key = hashlib.sha256(handle.read() + python.encode()).hexdigest()[:12]
    cache = os.path.join(os.path.expanduser('~'), '.cache', 'siamsa')
    venv = os.path.join(cache, f'py312-venv-{key}')
    os.makedirs(cache, exist_ok=True)
    with open(venv + '.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one builder at a time; the others wait, then reuse
        if os.path.isfile(os.path.join(venv, '.complete')):
            return venv
        shutil.rmtree(venv, ignore_errors=True)  # a build that was cut off
        subprocess.run([python, '-m', 'venv', venv], check=True, timeout=300)
        proc = subprocess.run([os.path.join(venv, 'bin', 'python'), '-m', 'pip', 'install',
                               '--disable-pip-version-check', '-q', '-r', REQUIREMENTS],
                              capture_output=True, text=True, timeout=1800)
        if proc.returncode != 0:
            shutil.rmtree(venv, ignore_errors=True)
            pytest.fail(f'pip install -r requirements-jazzy.txt failed:\n{proc.stderr[-3000:]}')
        open(os.path.join(venv, '.complete'), 'w').close()
    return venv


@pytest.fixture(scope='module')
def jazzy_venv():
    python = _python312()
    if python is None:
        pytest.skip('no Python 3.12 found ($SIAMSA_PYTHON312, python3.12 on PATH, '
                    '~/.pyenv/versions/3.12*): the Jazzy workspace test needs one')
    return _cached_venv(python)


def _clean_env(**extra):
    """``env -i`` arguments: a new shell that inherits nothing but HOME and a system PATH."""
    env = {'HOME': os.path.expanduser('~'), 'PATH': '/usr/bin:/bin', 'LANG': 'C.UTF-8', **extra}
    return ['env', '-i', *[f'{k}={v}' for k, v in env.items()]]


def _start_and_probe(command, env, probe_python, log_path, timeout_s=180.0):
    """Start ``command`` (the node), run the DDS probe beside it; return (seconds from the
    node's process start to its first status, the probe's JSON, the node's log)."""
    with open(log_path, 'w', encoding='utf-8') as log:
        started = time.time()
        node = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env,
                                stdin=subprocess.DEVNULL)
        probe = subprocess.Popen([probe_python, PROBE, '--timeout', str(timeout_s)], env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            while probe.poll() is None and node.poll() is None:
                time.sleep(0.1)
            if probe.poll() is None:  # the node ended first: no answer will come
                probe.kill()
            probe_out, probe_err = probe.communicate(timeout=60)
        finally:
            code = stop(node)  # SIGINT: the node exits 0 (else its stacks go into the log)
    with open(log_path, encoding='utf-8') as handle:
        text = handle.read()
    lines = [line for line in probe_out.splitlines() if line.startswith('{')]
    assert lines, f'probe printed nothing: {probe_err[-2000:]}\nnode log:\n{text[-3000:]}'
    result = json.loads(lines[-1])
    assert result['ok'], (result, text[-3000:])
    assert code == 0, text[-3000:]
    return result['first_status_wall_s'] - started, result, text


def _dds_env():
    return {'ROS_DOMAIN_ID': str(random.SystemRandom().randint(101, 200)),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def _du_mb(path):
    out = subprocess.run(['du', '-sm', os.path.realpath(path)], capture_output=True, text=True,
                         check=True).stdout
    return int(out.split()[0])


@pytest.mark.slow
def test_colcon_workspace_on_python312_runs_the_node_without_torch(jazzy_venv, tmp_path,
                                                                   install_prefix):
    python = os.path.join(jazzy_venv, 'bin', 'python')
    # The venv really is torch-free (and has no onnx package either: the runtime is enough).
    check = subprocess.run([python, '-c', 'import importlib.util as u, sys; '
                            'sys.exit(any(u.find_spec(m) for m in ("torch", "onnx")))'])
    assert check.returncode == 0, 'the Jazzy venv must not hold torch or onnx'

    src = tmp_path / 'ws' / 'src' / 'siamsa_ros'
    src.mkdir(parents=True)
    for name in PACKAGE_FILES:
        source = os.path.join(REPO_ROOT, name)
        if os.path.isdir(source):
            shutil.copytree(source, src / name,
                            ignore=shutil.ignore_patterns('__pycache__', '*.pyc'))
        else:
            shutil.copy2(source, src / name)
    workspace = str(tmp_path / 'ws')
    build = subprocess.run([*_clean_env(), 'bash', '-c',
                            f'source {jazzy_venv}/bin/activate && cd {workspace} && '
                            'python3 -m colcon build --event-handlers console_direct-'],
                           capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]

    install = os.path.join(workspace, 'install')
    tracker = os.path.join(install, 'siamsa_ros', 'lib', 'siamsa_ros', 'tracker')
    with open(tracker, encoding='utf-8') as handle:
        shebang = handle.readline().strip()
    # setuptools writes the interpreter that built the package: the venv's, not `env python3`.
    assert shebang in (f'#!{python}', f'#!{python}3'), shebang

    # A new shell that knows nothing (no venv active): source the workspace, resolve `ros2 run
    # siamsa_ros tracker` through AMENT_PREFIX_PATH (ros2_run.py applies ros2 run's rule and
    # execs the file, so its shebang picks the Python) and start it. ros2_run.py itself runs
    # on the shell's `python3` (the system one where there is one, which has no rclpy).
    dds = _dds_env()
    profile = os.path.join(install, 'siamsa_ros', 'share', 'siamsa_ros', 'config',
                           'fastdds_large_images.xml')
    lookup = shutil.which('python3', path='/usr/bin:/bin') or python
    script = (f'source {install}/setup.bash && export FASTRTPS_DEFAULT_PROFILES_FILE={profile}'
              f' && exec {lookup} {ROS2_RUN} siamsa_ros tracker --ros-args -p threads:=1')
    probe_env = {'HOME': os.path.expanduser('~'), 'PATH': '/usr/bin:/bin', **dds}
    startup_312, result, log = _start_and_probe([*_clean_env(**dds), 'bash', '-c', script],
                                                probe_env, python,
                                                str(tmp_path / 'node312.log'))
    # The first line says the model, backend and precision (how `auto` resolved is at DEBUG),
    # and ONNX Runtime prints nothing: the bundled graphs hold no unused constants.
    first = log.split('tracker: ')[1].splitlines()[0]
    assert first.startswith('the bundled default model (iros22, '), log[-3000:]
    assert 'ONNX Runtime fp32' in first and '[' not in first, first
    assert ':onnxruntime:' not in log and 'Removing initializer' not in log, log[-3000:]
    assert os.path.join(install, 'siamsa_ros') in log  # the graphs of the install, not the repo
    # Asking for torch where there is none: one line, exit 2, the install hint.
    asked = subprocess.run([*_clean_env(**dds), 'bash', '-c', script + ' -p backend:=torch'],
                           capture_output=True, text=True, timeout=120)
    assert asked.returncode == 2, asked.stderr[-2000:]
    assert "the torch backend needs PyTorch" in asked.stderr and "'torch' extra" in asked.stderr
    assert 'Traceback' not in asked.stderr

    # The full path beside it for the figures: Python 3.11, torch, the same resolution.
    env311 = installed_env(install_prefix)
    env311.update(_dds_env())
    command311 = [executable_path('siamsa_ros', 'tracker', env311['AMENT_PREFIX_PATH']),
                  '--ros-args', '-p', 'threads:=1']
    startup_311, _, log311 = _start_and_probe(command311, env311, sys.executable,
                                              str(tmp_path / 'node311.log'))
    assert 'ONNX Runtime' not in log311.split('tracker: ')[1].splitlines()[0]
    figures = {'py312_torch_free': {'venv_mb': _du_mb(jazzy_venv),
                                    'start_to_first_status_s': round(startup_312, 2)},
               'py311_torch': {'venv_mb': _du_mb(os.path.dirname(os.path.dirname(
                   sys.executable))), 'torch_mb': _du_mb(os.path.dirname(torch.__file__)),
                   'start_to_first_status_s': round(startup_311, 2)}}
    sys.stdout.write(f'\njazzy workspace figures: {json.dumps(figures)}\n')
