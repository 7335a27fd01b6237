"""``siamsa sim closed-loop``: a short episode with both nodes as processes over DDS."""

import json
import os
import subprocess
import sys

import pytest

from siamsa_ros.bag import read_bag
from siamsa_ros.closed_loop import APPROACH_PARAMS

SCALE_BIAS = APPROACH_PARAMS['target_scale_bias']


def test_a_short_closed_loop_episode_records_everything_and_reports(tmp_path):
    out = tmp_path / 'loop'
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(p for p in sys.path if p)
    proc = subprocess.run(
        [sys.executable, '-m', 'siamsa_core.cli', 'sim', 'closed-loop', '--seeds', '4',
         '--duration', '1.0', '--out', str(out), '--json', str(tmp_path / 'figures.json')],
        capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr + (out / 'tracker.log').read_text()
    assert 'seed   4:' in proc.stdout and 'success' in proc.stdout
    figures = json.loads((tmp_path / 'figures.json').read_text())
    assert 0.0 <= figures['success_rate'] <= 1.0 and figures['episodes'] == 1
    (episode,) = figures['per_episode']
    assert json.loads((out / 'closed_loop.json').read_text())['episodes'] == [episode]
    assert episode['frames'] == 11 and episode['seed'] == 4
    # a 1 s episode from 2.5 m ends far from the standoff: not a success, no contact
    assert not episode['success'] and episode['final_range_m'] > 1.5
    assert episode['min_range_m'] > 0.2 and episode['target_frames'] >= 9
    assert 0.0 <= figures['target_coverage_95'] <= 1.0
    assert (out / 'closed_loop.png').stat().st_size > 10_000
    (series,) = json.loads((out / 'series.json').read_text())['episodes']
    assert series['seed'] == 4 and len(series['t_s']) == 11
    assert len(series['true_m']) == len(series['estimate_m']) == len(series['command_mps']) == 11
    assert series['true_m'][0][2] == 2.5 and len(series['statuses']) == 11
    # the report of issue 35: blind time, re-acquisitions, the guards (modes from the node)
    assert len(series['modes']) == 11 and series['modes'][0] == 'idle'
    assert episode['time_without_estimate_s'] >= 0.0 and episode['reacquisitions'] >= 0
    assert episode['ttc_guard_triggers'] is not None and episode['backoffs'] is not None
    assert figures['time_without_estimate_max_s'] >= 0.0
    topics = {m.topic for m in read_bag(str(out / 'closed_loop'))}
    for topic in ('/clock', '/camera_info', '/image_raw/compressed', '/ground_truth/position',
                  '/siamsa_tracker/init_box', '/siamsa_tracker/bbox', '/siamsa_tracker/target',
                  '/siamsa_tracker/status', '/siamsa_approach_controller/cmd_vel',
                  '/siamsa_approach_controller/status'):
        assert topic in topics, topic
    commands = read_bag(str(out / 'closed_loop'), ['/siamsa_approach_controller/cmd_vel'])
    assert len(commands) >= 11
    # The same episode without ROS (scripts/closed_loop_in_process.py: the same vehicle, camera
    # and maths in one process, the network on torch) flies the same way.
    script = os.path.join(os.path.dirname(__file__), '..', '..', 'scripts',
                          'closed_loop_in_process.py')
    in_process = tmp_path / 'in_process.json'
    proc = subprocess.run([sys.executable, script, '--seeds', '4', '--duration', '1.0',
                           '--coverage-bias', f'0,{SCALE_BIAS:g}', '--json', str(in_process)],
                          capture_output=True, text=True,
                          timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'in process: success 0 % of 1 episodes' in proc.stdout
    (alone,) = json.loads(in_process.read_text())['per_episode']
    assert alone['frames'] == 11 and alone['seed'] == 4
    for key in ('final_range_m', 'final_lateral_m', 'min_range_m'):
        assert alone[key] == pytest.approx(episode[key], abs=0.01), key
    # The node's scale_bias counts as the filter as set; a smaller one only narrows the ellipsoid.
    inside = alone['target_inside_95_by_bias']
    assert set(inside) == {'0', f'{SCALE_BIAS:g}'} and 0 < alone['target_frames'] <= 11
    assert inside[f'{SCALE_BIAS:g}'] == alone['target_inside_95'] >= inside['0']
