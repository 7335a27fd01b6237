"""``scripts/fuzz_node.py``, briefly: the node as its own process under hostile DDS traffic."""

import json
import os
import subprocess
import sys

from test.conftest import REPO_ROOT


def test_fuzz_script_finds_no_crash_and_every_valid_frame_is_answered(ros_checkpoint, tmp_path):
    out = tmp_path / 'fuzz.json'
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [REPO_ROOT, os.environ.get('PYTHONPATH', '')]))
    proc = subprocess.run(
        [sys.executable, os.path.join(REPO_ROOT, 'scripts', 'fuzz_node.py'), '--seconds', '16',
         '--seed', '3', '--checkpoint', ros_checkpoint, '--json', str(out)],
        capture_output=True, text=True, timeout=400, env=env, cwd=str(tmp_path))
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    summary = json.loads(out.read_text())
    text = json.dumps(summary, indent=1)[-6000:]
    assert summary['crashes'] == 0 and summary['internal_errors'] == 0, text
    assert summary['unanswered'] == 0 and summary['valid_answered'] == summary['valid_sent']
    for kind in ('image', 'compressed_image', 'camera_info', 'init_roi', 'init_box'):
        assert summary['sent'][kind] >= 20, (kind, summary['sent'])
    for phase in summary['phases']:
        assert phase['exit_code'] == 0 and phase['tracebacks_in_log'] == 0, text
        # the node counted the hostile inputs it skipped
        assert int(phase['node_skipped'].get('image', 0)) > 0
        assert phase['rss_peak_mb'] < 1.5 * phase['rss_idle_mb'] + 512
