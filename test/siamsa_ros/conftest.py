"""Fixtures of the siamsa_ros tests: discovery limited to this host, a small converted model."""

import os
import random
import subprocess
import sys

import pytest
import torch

# Before anything initialises rclpy: keep DDS traffic on this machine, in a domain of our own.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
# The shipped Fast DDS profile (32 MB shared-memory segments) for this process and the node
# processes it starts, so large raw images cross process boundaries.
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', os.path.join(
    os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), 'config',
    'fastdds_large_images.xml'))


@pytest.fixture(autouse=True)
def _restore_torch_threads():
    """A node sets torch's thread count (default 1); later exact-match tests need theirs."""
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope='session')
def ros_checkpoint(tmp_path_factory):
    """A random width-0.25 iros22 model saved in the release layout and converted (own format)."""
    from siamsa_core import ModelConfig
    from siamsa_core.network.checkpoint import convert_release_checkpoint, to_release_state_dict
    from siamsa_core.network.random_model import build_random_model

    folder = tmp_path_factory.mktemp('ros_ckpt')
    release = str(folder / 'model.pth')
    model = build_random_model(ModelConfig.preset('iros22', 0.25), seed=5)
    torch.save({'epoch': 0, 'state_dict': to_release_state_dict(model)}, release)
    converted = str(folder / 'model.pt')
    convert_release_checkpoint(release, converted, 'iros22')
    return converted


VENV = os.path.dirname(os.path.dirname(sys.executable))
REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture(scope='session')
def install_prefix(tmp_path_factory):
    """``python setup.py install --prefix P --single-version-externally-managed`` (as colcon)."""
    work = tmp_path_factory.mktemp('ament_install')
    prefix = str(work / 'install')
    subprocess.run([sys.executable, 'setup.py', '-q', 'egg_info', '--egg-base', str(work),
                    'build', '--build-base', str(work / 'build'), 'install', '--prefix', prefix,
                    '--single-version-externally-managed', '--record', str(work / 'record.txt')],
                   cwd=REPO_ROOT, check=True, capture_output=True, timeout=300)
    return prefix


def installed_env(prefix):
    """Environment of a sourced install: its prefix first on the ament and Python paths."""
    env = dict(os.environ)
    site = os.path.join(prefix, 'lib', f'python{sys.version_info[0]}.{sys.version_info[1]}',
                        'site-packages')
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([prefix, VENV])
    env['PYTHONPATH'] = site
    env['PATH'] = os.pathsep.join([os.path.join(VENV, 'bin'), env.get('PATH', '')])
    return env


@pytest.fixture
def env(ros_checkpoint):
    """``make(**parameters)``: an in-process node harness (closed after the test)."""
    from test.siamsa_ros.rostest_utils import InProcess

    created = []
    threads = torch.get_num_threads()

    def make(**overrides):
        # one torch thread: on a shared 2-core machine two threads can be 30x slower
        values = {'checkpoint': ros_checkpoint, 'log_throttle_s': 0.0, 'threads': 1}
        values.update(overrides)
        harness = InProcess(values)
        created.append(harness)
        return harness

    yield make
    for harness in created:
        harness.close()
    torch.set_num_threads(threads)
