"""The ``siamsa`` command end to end, in subprocesses, as a user runs it."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from siamsa_core import ModelConfig
from siamsa_core.network.checkpoint import to_release_state_dict
from siamsa_core.datasets import UAMTDataset, read_boxes_xywh
from siamsa_core.runs.ope import release_init_box
from siamsa_core.network.random_model import build_random_model
from siamsa_core.tracking.correlation import FLOOR_SETTINGS
from test.conftest import VAL_DATASET
from test.siamsa_core.datasets.test_datasets import make_dataset


def siamsa(*args, check=True, env=None):
    proc = subprocess.run([sys.executable, '-m', 'siamsa_core.cli', *args],
                          capture_output=True, text=True, timeout=900,
                          env=None if env is None else dict(os.environ, **env))
    if check and proc.returncode != 0:
        raise AssertionError(f'siamsa {args} failed ({proc.returncode}):\n{proc.stderr}')
    return proc


@pytest.fixture(scope='module')
def converted_checkpoint(tmp_path_factory):
    """A random width-0.25 model saved in the release layout, then converted by the CLI."""
    folder = tmp_path_factory.mktemp('ckpt')
    release = str(folder / 'model.pth')
    model = build_random_model(ModelConfig.preset('iros22', 0.25), seed=5)
    torch.save({'epoch': 0, 'state_dict': to_release_state_dict(model)}, release)
    converted = str(folder / 'model.pt')
    proc = siamsa('convert', '--input', release, '--variant', 'iros22', '--out', converted)
    assert 'head 64' in proc.stdout
    return converted


def test_run_ope_on_the_val_set(converted_checkpoint, val_dataset_root, tmp_path):
    out = str(tmp_path / 'ope')
    proc = siamsa('run-ope', '--dataset', val_dataset_root, '--out', out,
                  '--checkpoint', converted_checkpoint, '--no-progress')
    dataset = UAMTDataset(val_dataset_root)
    assert len(dataset) == 8
    for name in dataset.video_names:
        video = dataset.video(name)
        boxes = read_boxes_xywh(os.path.join(out, name + '.txt'))
        assert boxes.shape == (len(video), 4), name
        np.testing.assert_array_equal(boxes[0], release_init_box(video.gt_xywh[0]))
        assert np.isfinite(boxes).all() and (boxes[1:, 2:] >= 10).all()
        assert name in proc.stdout
    assert os.path.isfile(os.path.join(out, 'speed.json'))


def test_run_ope_with_a_missing_default_model_says_so(val_dataset_root, tmp_path):
    missing = str(tmp_path / 'nowhere.pt')
    proc = siamsa('run-ope', '--dataset', val_dataset_root, '--out', str(tmp_path),
                  '--videos', 'VOT_ball1', check=False, env={'SIAMSA_DEFAULT_WEIGHTS': missing})
    assert proc.returncode == 2
    assert f'SIAMSA_DEFAULT_WEIGHTS={missing} does not exist' in proc.stderr
    assert '--checkpoint PATH' in proc.stderr and 'Traceback' not in proc.stderr


def test_track_folder_writes_boxes_and_video(converted_checkpoint, tmp_path):
    root = make_dataset(tmp_path / 'data', {'clip': 6})
    boxes_file, video_file = str(tmp_path / 'boxes.txt'), str(tmp_path / 'clip.mp4')
    siamsa('track', '--input', os.path.join(root, 'data_seq', 'clip'), '--init', '10,12,16,16',
           '--checkpoint', converted_checkpoint, '--out', boxes_file, '--video-out', video_file)
    boxes = read_boxes_xywh(boxes_file)
    assert boxes.shape == (6, 4) and boxes[0].tolist() == [10, 12, 16, 16]
    import cv2
    capture = cv2.VideoCapture(video_file)
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 6
    capture.release()


def test_track_with_tracker_overrides(converted_checkpoint, tmp_path):
    """``--set`` changes the tracker's settings: a zero size-update rate keeps the init size."""
    root = make_dataset(tmp_path / 'data', {'clip': 5})
    boxes_file = str(tmp_path / 'boxes.txt')
    siamsa('track', '--input', os.path.join(root, 'data_seq', 'clip'), '--init', '10,12,16,20',
           '--checkpoint', converted_checkpoint, '--out', boxes_file, '--set', 'lr=0',
           '--set', 'size_source=flow')
    boxes = read_boxes_xywh(boxes_file)
    assert boxes.shape == (5, 4)
    # no size update from the network (lr 0); the flow may move the scale, not the aspect
    assert np.allclose(boxes[:, 2] / boxes[:, 3], 16 / 20)


def test_random_weights_and_info(converted_checkpoint, tmp_path):
    root = make_dataset(tmp_path / 'data', {'clip': 3})
    proc = siamsa('run-ope', '--dataset', root, '--out', str(tmp_path / 'r'), '--random-weights',
                  '--width', '0.25', '--no-progress')
    assert 'untrained' in proc.stderr
    info = siamsa('info', converted_checkpoint)
    assert '"layout": "siamsa"' in info.stdout and 'source_sha256' in info.stdout


@pytest.mark.parametrize('args,message', [
    (['run-ope', '--dataset', '/nonexistent', '--out', '/tmp/x', '--random-weights'],
     'not in the UAMT layout'),
    (['track', '--input', '/nonexistent.mp4', '--init', '1,2,3,4', '--random-weights',
      '--width', '0.25'], 'input not found'),
    (['convert', '--input', '/nonexistent.pth', '--variant', 'iros22', '--out', '/tmp/o.pt'],
     'checkpoint not found'),
    (['run-ope', '--dataset', VAL_DATASET, '--out', '/tmp/x', '--random-weights', '--device',
      'cuda:7'], 'cuda'),
    (['run-ope', '--dataset', VAL_DATASET, '--out', '/tmp/x', '--random-weights', '--set',
      'window=0.3'], 'not a tracker setting'),
    (['bench', '--random-weights', '--set', 'lr=fast'], 'expected float'),
    (['bench', '--xcorr', '--xcorr-set', 'scale_search=image'], 'scale_search must be'),
    (['bench', '--xcorr', '--xcorr-against', 'window=0.3'], 'not a xcorr setting'),
    (['track', '--input', '.', '--init', '1,2,3,4', '--tracker-kind', 'xcorr', '--set',
      'lr=0.3'], '--set do not apply'),
])
def test_clear_errors(args, message):
    proc = siamsa(*args, check=False)
    assert proc.returncode == 2
    assert message in proc.stderr.lower() or message in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_bad_init_box_on_the_command_line(tmp_path):
    proc = siamsa('track', '--input', '.', '--init', '1,2,3', check=False)
    assert proc.returncode == 2 and 'x,y,w,h' in proc.stderr


def test_track_video_file(converted_checkpoint, tmp_path):
    import cv2
    video = str(tmp_path / 'in.avi')
    writer = cv2.VideoWriter(video, cv2.VideoWriter_fourcc(*'MJPG'), 10, (64, 48))
    for i in range(5):
        frame = np.full((48, 64, 3), 40, np.uint8)
        frame[12:28, 10 + 2 * i:26 + 2 * i] = 220
        writer.write(frame)
    writer.release()
    proc = siamsa('track', '--input', video, '--init', '10,12,16,16',
                  '--checkpoint', converted_checkpoint)
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 5 and lines[0] == '10.0,12.0,16.0,16.0'


def test_export_then_onnx_backend_matches_torch(converted_checkpoint, tmp_path):
    onnx_dir = str(tmp_path / 'onnx')
    proc = siamsa('export', '--checkpoint', converted_checkpoint, '--out', onnx_dir)
    assert 'parity ok' in proc.stderr
    root = make_dataset(tmp_path / 'data', {'clip': 5})
    outs = {}
    for backend, extra in (('torch', ['--checkpoint', converted_checkpoint]),
                           ('onnx', ['--onnx-dir', onnx_dir])):
        outs[backend] = str(tmp_path / backend)
        siamsa('run-ope', '--dataset', root, '--out', outs[backend], '--backend', backend,
               '--no-progress', *extra)
    torch_boxes = read_boxes_xywh(os.path.join(outs['torch'], 'clip.txt'))
    onnx_boxes = read_boxes_xywh(os.path.join(outs['onnx'], 'clip.txt'))
    np.testing.assert_allclose(onnx_boxes, torch_boxes, atol=1e-2)
    bench = siamsa('bench', '--checkpoint', converted_checkpoint, '--steps', '2',
                   '--json', str(tmp_path / 'bench.json'))
    assert 'speed-up' in bench.stdout


def test_bench_times_the_correlation_tracker_against_a_second_setting(tmp_path):
    root = make_dataset(tmp_path / 'data', {'clip': 5})
    out = tmp_path / 'xcorr.json'
    bench = siamsa('bench', '--xcorr', '--dataset', root, '--steps', '2', '--rounds', '2',
                   '--warmup-s', '0', '--threads', '1', '--xcorr-floor', '--xcorr-set',
                   'dcf_blend=0.3', '--xcorr-against', 'scale_search=template',
                   '--json', str(out))
    assert 'against / settings p50' in bench.stdout
    report = json.loads(out.read_text())
    assert len(report['settings']['rounds_ms_p50']) == 2
    floor = dict(FLOOR_SETTINGS, dcf_blend=0.3)  # --xcorr-set on top of --xcorr-floor
    assert report['settings']['changes'] == floor
    assert report['against']['changes'] == dict(floor, scale_search='template')
    assert report['ratio_p50'] > 0


def test_the_training_free_tracker_runs_ope_and_tracks_a_folder(tmp_path):
    root = make_dataset(tmp_path / 'data', {'clip': 4})
    out = str(tmp_path / 'xcorr')
    proc = siamsa('run-ope', '--dataset', root, '--out', out, '--tracker-kind', 'xcorr',
                  '--threads', '1', '--no-progress')
    assert 'training-free correlation tracker' in proc.stderr
    boxes = read_boxes_xywh(os.path.join(out, 'clip.txt'))
    assert len(boxes) == 4 and np.isfinite(boxes).all()
    video = UAMTDataset(root).video('clip')
    track = siamsa('track', '--input', os.path.dirname(video.frame_paths[0]), '--init',
                   ','.join(str(v) for v in release_init_box(video.gt_xywh[0])),
                   '--tracker-kind', 'xcorr', '--threads', '1')
    assert len(track.stdout.strip().splitlines()) == 4


def test_export_int8_then_bench_and_ope_with_it(converted_checkpoint, tmp_path):
    onnx_dir = str(tmp_path / 'onnx')
    root = make_dataset(tmp_path / 'data', {'clip': 5})
    proc = siamsa('export', '--checkpoint', converted_checkpoint, '--out', onnx_dir, '--int8',
                  '--calibration-dataset', root, '--calibration-pairs', '2')
    assert 'track_int8.onnx' in proc.stdout and 'int8 deviation' in proc.stdout
    out = str(tmp_path / 'int8')
    siamsa('run-ope', '--dataset', root, '--out', out, '--backend', 'onnx', '--precision',
           'int8', '--onnx-dir', onnx_dir, '--no-progress')
    assert len(read_boxes_xywh(os.path.join(out, 'clip.txt'))) == 5
    bench = siamsa('bench', '--checkpoint', converted_checkpoint, '--backend', 'onnx',
                   '--precision', 'int8', '--onnx-dir', onnx_dir, '--steps', '2',
                   '--no-baseline', '--dataset', root)
    assert 'onnxruntime-int8' in bench.stdout
    failed = siamsa('export', '--checkpoint', converted_checkpoint, '--out', onnx_dir, '--int8',
                    check=False)
    assert failed.returncode != 0 and '--calibration-dataset' in failed.stderr


@pytest.mark.parametrize('damage,message', [
    ('missing', 'missing keys: backbone.layer1.0.weight'),
    ('shape', 'wrong shapes: new.cls1.weight'),
    ('extra', 'unexpected keys: extra.weight'),
    ('nan', 'non-finite'),
])
@pytest.mark.parametrize('layout', ['release', 'siamsa'])
def test_info_exits_2_on_a_checkpoint_that_does_not_load(tmp_path, capsys, damage, message,
                                                         layout):
    from siamsa_core.network.checkpoint import save_checkpoint
    from siamsa_core.cli import main

    model = build_random_model(ModelConfig.preset('iros22', 0.125), seed=5)
    state = to_release_state_dict(model)
    if damage == 'missing':
        del state['backbone.layer1.0.weight']
    elif damage == 'shape':
        state['new.cls1.weight'] = torch.zeros(3, 3)
    elif damage == 'extra':
        state['extra.weight'] = torch.zeros(2)
    else:
        state['new.cls1.weight'] = torch.full_like(state['new.cls1.weight'], float('nan'))
    path = str(tmp_path / 'model.pth')
    torch.save({'state_dict': state}, path)
    if layout == 'siamsa':  # the same damage in the project's own format
        good = str(tmp_path / 'good.pt')
        save_checkpoint(model, good)
        payload = torch.load(good, weights_only=True)
        from siamsa_core.network.checkpoint import release_to_internal_name

        payload['state_dict'] = {release_to_internal_name(k) or k: v for k, v in state.items()}
        torch.save(payload, path)
        message = message.replace('backbone.layer1.0.', 'backbone.layer1.conv.').replace(
            'new.cls1.', 'psan.cls1_out.')
    assert main(['info', path]) == 2
    assert message in capsys.readouterr().err
    save_checkpoint(model, str(tmp_path / 'fine.pt'))
    assert main(['info', str(tmp_path / 'fine.pt')]) == 0
    assert '"loads_strictly": true' in capsys.readouterr().out
