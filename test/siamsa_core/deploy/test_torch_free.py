"""The inference path without torch: node -> builder -> OnnxBackend -> tracker on the bundled
graphs, in a process where ``import torch`` fails (a ``sys.meta_path`` blocker), against the
torch backend on the bundled checkpoint in this process."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from siamsa_core import SiamSATracker, load_model
from siamsa_core.bundled import BUNDLED_WEIGHTS
from test.conftest import REPO_ROOT

VIDEO = 'UAV123_10fps_building4'
STEPS = 12

# Makes torch and openvino (and their submodules) unimportable, as in an install without them
# (the Jazzy path: ROS wheels and onnxruntime only).
BLOCKER = '''
import sys

class _NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'openvino'):
            raise ImportError(f'No module named {name!r} (blocked by the test)')
        return None

sys.meta_path.insert(0, _NoTorch())
'''

# Runs in the torch-free process: the node's import path, its parameters and tracker, steps.
TRACK = BLOCKER + '''
import json
import rclpy
import siamsa_core
from siamsa_core.datasets import UAMTDataset
from siamsa_ros.node import TrackerNode
from siamsa_ros.params import build_tracker, settings_with

rclpy.init()
node = TrackerNode(parameter_overrides=[])  # the node's defaults: backend auto
node_backend = type(node.tracker.backend).__name__
node.destroy_node()
rclpy.shutdown()
tracker, description = build_tracker(settings_with(threads=2))
video = UAMTDataset(sys.argv[1], [sys.argv[2]]).video(sys.argv[2])
frames = video.frames()
state = tracker.start(next(frames), video.gt_xywh[0])
boxes, scores = [], []
for _, frame in zip(range(int(sys.argv[3])), frames):
    state, result = tracker.step(state, frame)
    boxes.append([float(v) for v in result.box_xywh])
    scores.append(float(result.score))
print(json.dumps({'boxes': boxes, 'scores': scores, 'description': description,
                  'node_backend': node_backend,
                  'loaded': sorted(m for m in sys.modules
                                   if m.split('.')[0] in ('torch', 'onnx', 'torchvision'))}))
'''

# Asks for what needs torch; prints each error message.
ERRORS = BLOCKER + '''
import json
from siamsa_core.errors import ConfigError
from siamsa_ros.params import build_tracker, settings_with

messages = {}
for name, changes in (('torch', {'backend': 'torch'}),
                      ('checkpoint', {'backend': 'onnx', 'checkpoint': sys.argv[1]})):
    try:
        build_tracker(settings_with(threads=1, **changes))
        messages[name] = None
    except ConfigError as exc:
        messages[name] = str(exc)
print(json.dumps(messages))
'''


def _run(code, *args):
    proc = subprocess.run([sys.executable, '-c', code, *args], capture_output=True, text=True,
                          cwd=REPO_ROOT, timeout=300,
                          env={**os.environ, 'PYTHONPATH': REPO_ROOT,
                               'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_node_path_runs_the_bundled_graphs_without_torch(val_dataset_root):
    out = _run(TRACK, val_dataset_root, VIDEO, str(STEPS))
    assert out['loaded'] == [], out['loaded']  # neither torch nor the onnx package
    assert out['node_backend'] == 'OnnxBackend'
    assert 'ONNX Runtime' in out['description']
    assert 'openvino is not installed: backend auto runs ONNX Runtime' in out['description']
    assert 'ONNX Runtime fp32' in out['description']  # precision auto
    assert 'bundled default model as exported graphs' in out['description']

    assert 'size_calibration=0.5' in out['description']  # the settings the graphs record

    # The same steps on the torch backend and the bundled checkpoint, with the settings the
    # checkpoint records (the same as the graphs'): within the ONNX tolerance of
    # test_onnx_export (boxes 1e-3 px, scores 1e-5 on the reference clip; here 1e-4, the
    # exporter's output tolerance, for the score).
    from siamsa_core.datasets import UAMTDataset

    tracker = SiamSATracker(load_model(BUNDLED_WEIGHTS))
    assert tracker.config.size_calibration == 0.5
    video = UAMTDataset(val_dataset_root, [VIDEO]).video(VIDEO)
    frames = video.frames()
    state = tracker.start(next(frames), video.gt_xywh[0])
    boxes, scores = [], []
    for _, frame in zip(range(STEPS), frames):
        state, result = tracker.step(state, frame)
        boxes.append(result.box_xywh)
        scores.append(result.score)
    assert len(out['boxes']) == STEPS
    np.testing.assert_allclose(out['boxes'], boxes, atol=1e-3, rtol=0)
    np.testing.assert_allclose(out['scores'], scores, atol=1e-4, rtol=0)
    # The steps moved the box: a comparison of a tracker that stood still would prove little.
    assert np.abs(np.subtract(boxes[-1], boxes[0])).max() > 1.0


def test_torch_asked_for_without_torch_is_one_clear_error():
    messages = _run(ERRORS, BUNDLED_WEIGHTS)
    assert messages['torch'] is not None and messages['checkpoint'] is not None, messages
    for message in messages.values():
        assert 'needs PyTorch' in message and "'torch' extra" in message, message
        assert 'Traceback' not in message
    assert messages['torch'].startswith('the torch backend needs PyTorch')
    assert 'exporting the model' in messages['checkpoint']


@pytest.mark.parametrize('module', ['siamsa_core', 'siamsa_core.tracking.tracker',
                                    'siamsa_core.deploy.builder', 'siamsa_core.deploy.runtimes',
                                    'siamsa_core.cli', 'siamsa_ros.node'])
def test_inference_modules_import_without_torch(module):
    code = BLOCKER + f'import importlib; importlib.import_module({module!r}); print("[]")'
    assert _run(code) == []
