"""The README's main command: the bundled simulated approach through the node process."""

import json
import os
import subprocess

import numpy as np

from siamsa_ros.bag import position_errors
from test.conftest import REPO_ROOT


def test_demo_end_to_end(tmp_path):
    out = str(tmp_path / 'demo')
    env = dict(os.environ, OUT=out)
    proc = subprocess.run(['bash', os.path.join(REPO_ROOT, 'scripts', 'demo.sh')], cwd=REPO_ROOT,
                          env=env, capture_output=True, text=True, timeout=600,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'X error: median' in proc.stdout and 'AUC' in proc.stdout
    with open(os.path.join(out, 'metrics.json')) as handle:
        metrics = json.load(handle)
    assert metrics['frames'] == 80 and metrics['missing'] == 0
    assert metrics['position']['frames_with_position'] == 80
    assert os.path.getsize(os.path.join(out, 'position_vs_truth.png')) > 10_000
    # Frame 0 is the init box: the node's pinhole estimate must agree with the simulator's
    # truth (Z exactly from the known 0.30 m width; X, Y within the protocol's 0.5 px shift).
    errors = position_errors(os.path.join(out, 'recorded.mcap'),
                             os.path.join(out, 'recorded.mcap'))
    first_true = np.array(errors['series']['true_m'][0])
    first_est = np.array(errors['series']['estimate_m'][0])
    assert abs(first_est[2] - first_true[2]) < 1e-6 * first_true[2]
    assert np.abs(first_est[:2] - first_true[:2]).max() < 0.01
    assert errors['series']['estimate_scale'][0] == 1.0
