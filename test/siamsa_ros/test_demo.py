"""The README's main command: the bundled simulated approach through the node process."""

import json
import os
import shutil
import subprocess

import numpy as np
import pytest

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
    # The figures the README gives, as regression bounds a little outside them. Measured
    # (2026-12-24, AMD EPYC VM, OpenVINO fp32 on the bundled graphs; the same on 2026-12-22):
    # AUC 0.892, X / Y median 0.004 / 0.003 m, Z median 1.8 % / p90 3.5 % of range.
    position = metrics['position']
    assert metrics['auc'] >= 0.85, metrics['auc']
    assert position['z_median_fraction_of_range'] <= 0.03, position
    assert position['z_p90_fraction_of_range'] <= 0.06, position
    assert position['x_median_m'] <= 0.01 and position['y_median_m'] <= 0.01, position
    log = open(os.path.join(out, 'node.log'), encoding='utf-8').read()
    assert 'the bundled default model' in log and 'UNTRAINED' not in log, log[:2000]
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


def _demo_without(tmp_path, env_changes, remove=()):
    """``scripts/demo.sh`` in a copy of the repository's demo inputs without ``remove``."""
    root = tmp_path / 'repo'
    (root / 'scripts').mkdir(parents=True)
    shutil.copy(os.path.join(REPO_ROOT, 'scripts', 'demo.sh'), root / 'scripts')
    shutil.copytree(os.path.join(REPO_ROOT, 'siamsa_core', 'weights'),
                    root / 'siamsa_core' / 'weights')
    for rel in remove:
        os.remove(root / rel)
    env = dict(os.environ, OUT=str(tmp_path / 'out'), **env_changes)
    return subprocess.run(['bash', str(root / 'scripts' / 'demo.sh')], cwd=str(root), env=env,
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize('remove', [('siamsa_core/weights/default.pt',),
                                    ('siamsa_core/weights/default_onnx/track.onnx',)])
def test_the_demo_fails_loudly_without_its_model(tmp_path, remove):
    """No silent untrained fallback: a missing bundled file is an error before anything runs
    (the copy has no .venv: had the script gone on, the node could not even start)."""
    proc = _demo_without(tmp_path, {}, remove)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "the demo's model is missing" in proc.stderr and remove[0] in proc.stderr
    assert 'UNTRAINED' not in proc.stdout + proc.stderr


def test_the_demo_fails_loudly_when_the_weights_variable_names_no_file(tmp_path):
    missing = str(tmp_path / 'nowhere.pt')
    proc = _demo_without(tmp_path, {'SIAMSA_DEFAULT_WEIGHTS': missing})
    assert proc.returncode == 1 and missing in proc.stderr, proc.stdout + proc.stderr


def test_the_plot_heading_says_what_ran_and_its_errors(tmp_path):
    from siamsa_ros.bag.plot import error_line, plot_position_errors

    summary = {'x_median_m': 0.004, 'y_median_m': 0.003, 'z_median_fraction_of_range': 0.018,
               'z_p90_fraction_of_range': 0.035}
    line = error_line(summary, 0.892)
    assert line == ('AUC 0.892, X / Y error median 0.004 / 0.003 m, Z error median 1.8 % / '
                    'p90 3.5 % of range')
    series = {'t_s': [0.0, 0.1], 'true_m': [[0, 0, 3.0], [0, 0, 2.9]],
              'estimate_m': [[0, 0, 3.0], [0, 0, 2.95]], 'true_scale': [1.0, 1.03],
              'estimate_scale': [1.0, 1.02]}
    out = str(tmp_path / 'p.png')
    heading = plot_position_errors(series, out, title='Simulated approach: SiamSA', subtitle=line)
    assert heading == 'Simulated approach: SiamSA\n' + line
    assert os.path.getsize(out) > 10_000
