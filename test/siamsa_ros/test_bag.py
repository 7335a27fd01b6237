"""Bag tools end to end: a val sequence to a bag, lockstep replay through the node process,
boxes equal to ``siamsa run-ope``; corrupt bags and other bad input to the bag tools."""

import os
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from siamsa_core.datasets import UAMTDataset, read_boxes_xywh
from siamsa_ros.bag import (BagError, COMPRESSED_TOPIC, GROUND_TRUTH_TOPIC, IMAGE_TOPIC,
                            deserialize, from_sequence, read_bag, replay)
from siamsa_ros.conversions import compressed_to_bgr, image_to_bgr
from test.siamsa_ros.processes import NodeProcess, siamsa_command

VIDEO = 'UAV123_10fps_wakeboard7'  # 67 frames: the shortest val sequence


def run(*args, check=True, timeout=600):
    proc = subprocess.run(siamsa_command(*args), capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)
    if check and proc.returncode != 0:
        raise AssertionError(f'siamsa {args} failed ({proc.returncode}):\n{proc.stdout}\n'
                             f'{proc.stderr}')
    return proc


@pytest.fixture(scope='module')
def sequence_bag(val_dataset_root, tmp_path_factory):
    out = str(tmp_path_factory.mktemp('bags') / 'wakeboard7.mcap')
    proc = run('bag', 'from-sequence', '--dataset', val_dataset_root, '--video', VIDEO,
               '--out', out, '--camera-info', '500,500,319.5,179.5')
    assert 'wrote 67 frames' in proc.stdout
    return out


def test_bag_holds_the_jpeg_bytes_camera_info_init_and_ground_truth(sequence_bag,
                                                                    val_dataset_root):
    video = UAMTDataset(val_dataset_root, [VIDEO]).video(VIDEO)
    messages = read_bag(sequence_bag)
    images = [m for m in messages if m.topic == COMPRESSED_TOPIC]
    assert len(images) == len(video) == 67
    first = deserialize(images[0])
    with open(video.frame_paths[0], 'rb') as handle:
        assert bytes(first.data) == handle.read()
    np.testing.assert_array_equal(compressed_to_bgr(first), cv2.imread(video.frame_paths[0]))
    assert [m.topic for m in messages[:3]] == [COMPRESSED_TOPIC, '/camera_info',
                                               '/siamsa_tracker/init_box']
    truth = [deserialize(m) for m in messages if m.topic == GROUND_TRUTH_TOPIC]
    assert len(truth) == 67
    corners = [(p.x, p.y) for p in truth[0].polygon.points]
    x, y, w, h = video.gt_xywh[0]
    assert corners == [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]
    info = deserialize(messages[1])
    assert list(info.k) == [500.0, 0.0, 319.5, 0.0, 500.0, 179.5, 0.0, 0.0, 1.0]


def test_raw_bag_holds_the_decoded_pixels(val_dataset_root, tmp_path):
    out = str(tmp_path / 'raw')
    from_sequence(val_dataset_root, VIDEO, out, raw=True, rate_hz=30.0)
    video = UAMTDataset(val_dataset_root, [VIDEO]).video(VIDEO)
    images = [m for m in read_bag(out, [IMAGE_TOPIC])]
    assert len(images) == 67
    msg = deserialize(images[5])
    assert msg.encoding == 'bgr8'
    assert msg.header.stamp.nanosec == round(5 * 1e9 / 30) % 1_000_000_000
    np.testing.assert_array_equal(image_to_bgr(msg), cv2.imread(video.frame_paths[5]))


@pytest.fixture(scope='module')
def lockstep_run(sequence_bag, ros_checkpoint, val_dataset_root, tmp_path_factory):
    """``siamsa run-ope`` and a node process fed by ``bag replay --lockstep`` (then ``--rate``)."""
    work = tmp_path_factory.mktemp('lockstep')
    ope = str(work / 'ope')
    run('run-ope', '--dataset', val_dataset_root, '--videos', VIDEO, '--out', ope,
        '--checkpoint', ros_checkpoint, '--threads', '1', '--no-progress')
    record, results = str(work / 'recorded'), str(work / 'replay.txt')
    node_command = siamsa_command('node', '--ros-args', '-p', f'checkpoint:={ros_checkpoint}',
                                  '-p', 'image_transport:=compressed', '-p',
                                  'image_qos:=reliable', '-p', 'threads:=1', '-p',
                                  'object_width_m:=0.5', '-p', 'backend:=torch')
    with NodeProcess(node_command, str(work / 'node.log')) as node:
        lockstep = run('bag', 'replay', sequence_bag, '--lockstep', '--record', record,
                       '--results-out', results, '--annotate', check=False)
        assert lockstep.returncode == 0, lockstep.stdout + lockstep.stderr + node.log()
        # timed replay at 3x the bag's 10 Hz: the node re-inits on the bag's init box; frames
        # that arrive while a step runs are dropped (allowed here), every answer is reported
        timed = run('bag', 'replay', sequence_bag, '--rate', '3', '--allow-missing',
                    '--results-out', str(work / 'timed.txt'), check=False)
        assert timed.returncode == 0, timed.stdout + timed.stderr + node.log()
        code = node.interrupt()
        log = node.log()
    return {'ope': os.path.join(ope, VIDEO + '.txt'), 'record': record, 'results': results,
            'lockstep': lockstep.stdout, 'timed': timed.stdout, 'exit_code': code, 'log': log}


def test_lockstep_replay_through_the_node_process_equals_run_ope(lockstep_run):
    assert lockstep_run['exit_code'] == 0, lockstep_run['log']
    assert 'Traceback' not in lockstep_run['log']
    assert 'answered 67/67 tracked frames' in lockstep_run['lockstep']
    assert 'end-to-end latency' in lockstep_run['lockstep']
    assert 'node overhead' in lockstep_run['lockstep']
    replayed = read_boxes_xywh(lockstep_run['results'])
    offline = read_boxes_xywh(lockstep_run['ope'])
    assert replayed.shape == offline.shape == (67, 4)
    np.testing.assert_allclose(replayed, offline, rtol=0, atol=0.01)
    assert 'tracked frames (67 images played)' in lockstep_run['timed']


@pytest.fixture(scope='module')
def default_backend_run(sequence_bag, val_dataset_root, tmp_path_factory):
    """``siamsa run-ope`` with the bundled model on torch (the commands' default) and a node
    process on its defaults (no checkpoint, ``backend:=auto``: the bundled graphs on OpenVINO
    fp32 where installed, else ONNX Runtime) fed by ``bag replay --lockstep``."""
    work = tmp_path_factory.mktemp('default_backend')
    ope = str(work / 'ope')
    run('run-ope', '--dataset', val_dataset_root, '--videos', VIDEO, '--out', ope,
        '--threads', '1', '--no-progress')
    results = str(work / 'replay.txt')
    node_command = siamsa_command('node', '--ros-args', '-p', 'image_transport:=compressed',
                                  '-p', 'image_qos:=reliable', '-p', 'threads:=1')
    with NodeProcess(node_command, str(work / 'node.log')) as node:
        lockstep = run('bag', 'replay', sequence_bag, '--lockstep', '--results-out', results,
                       check=False)
        assert lockstep.returncode == 0, lockstep.stdout + lockstep.stderr + node.log()
        code = node.interrupt()
        log = node.log()
    return {'ope': os.path.join(ope, VIDEO + '.txt'), 'results': results, 'exit_code': code,
            'log': log}


def test_lockstep_replay_on_the_default_backend_equals_torch_offline(default_backend_run):
    """The node's default path replayed from a bag gives the boxes of ``siamsa run-ope`` (torch
    fp32 on ``default.pt``, the same recorded tracker settings). Measured (AMD EPYC, OpenVINO
    fp32, 2026-12-24): within 5e-5 px on every frame in process (test_node.py)."""
    run_ = default_backend_run
    assert run_['exit_code'] == 0, run_['log']
    first = run_['log'].split('tracker: ')[1].splitlines()[0]
    assert first.startswith('the bundled default model') and ('OpenVINO fp32' in first or
                                                              'ONNX Runtime fp32' in first), first
    replayed = read_boxes_xywh(run_['results'])
    offline = read_boxes_xywh(run_['ope'])
    assert replayed.shape == offline.shape == (67, 4)
    np.testing.assert_allclose(replayed, offline, rtol=0, atol=1e-3)


def test_recorded_bag_has_outputs_markers_annotated_images_and_truth(lockstep_run):
    counts = {}
    for message in read_bag(lockstep_run['record']):
        counts[message.topic] = counts.get(message.topic, 0) + 1
    for topic in ('/siamsa_tracker/bbox', '/siamsa_tracker/position', '/siamsa_tracker/scale',
                  '/siamsa_tracker/bbox_marker', GROUND_TRUTH_TOPIC, COMPRESSED_TOPIC,
                  '/siamsa_tracker/image_annotated/compressed'):
        assert counts.get(topic) == 67, (topic, counts)
    assert counts['/siamsa_tracker/status'] == 68  # + the idle answer before the init box


def test_eval_of_the_recorded_replay(lockstep_run, tmp_path):
    scores = run('bag', 'eval', lockstep_run['record'], '--json', str(tmp_path / 's.json'))
    for key in ('auc', 'p20', 'np20', 'np_auc'):
        assert f'"{key}"' in scores.stdout


def _recorded_from_truth(sequence_bag, out, drop=()):
    """A bag like a replay's record whose boxes are the ground truth (minus ``drop`` frames)."""
    from siamsa_ros.bag import BagWriter

    writer = BagWriter(out)
    for index, message in enumerate(read_bag(sequence_bag, [GROUND_TRUTH_TOPIC])):
        writer.write(GROUND_TRUTH_TOPIC, message.msgtype, message.t_ns, message.data)
        if index not in drop:
            writer.write('/siamsa_tracker/bbox', message.msgtype, message.t_ns, message.data)
    writer.close()
    return out


def test_eval_refuses_missing_boxes_unless_allowed(sequence_bag, tmp_path):
    from siamsa_ros.bag import evaluate

    recorded = _recorded_from_truth(sequence_bag, str(tmp_path / 'rec'), drop=(3, 4))
    with pytest.raises(BagError, match='2 of 67 ground-truth frames have no recorded box'):
        evaluate(recorded)
    with pytest.raises(BagError, match='no recorded boxes'):
        evaluate(sequence_bag)
    scores = evaluate(recorded, allow_missing=True)
    assert scores['missing'] == 2 and 0 < scores['auc'] < 1


def test_eval_of_perfect_boxes(sequence_bag, tmp_path):
    recorded = _recorded_from_truth(sequence_bag, str(tmp_path / 'rec'))
    proc = run('bag', 'eval', recorded, '--gt', sequence_bag)
    import json

    scores = json.loads(proc.stdout)
    assert scores['frames'] == 67 and scores['missing'] == 0
    assert set(scores) >= {'auc', 'p20', 'np20', 'np_auc'} and scores['auc'] > 0.5


def _truncated_copy(bag, out, keep=0.5):
    shutil.copytree(bag, out)
    mcap = [f for f in os.listdir(out) if f.endswith('.mcap')][0]
    path = os.path.join(out, mcap)
    size = os.path.getsize(path)
    with open(path, 'r+b') as handle:
        handle.truncate(int(size * keep))
    return out


@pytest.mark.parametrize('make,message', [
    (lambda bag, tmp: _truncated_copy(bag, str(tmp / 'cut')), 'cannot read bag'),
    (lambda bag, tmp: _truncated_copy(bag, str(tmp / 'tiny'), 0.0001), 'cannot read bag'),
    (lambda bag, tmp: str(tmp / 'missing'), 'bag not found'),
    (lambda bag, tmp: (tmp / 'junk').mkdir() or str(tmp / 'junk'), 'cannot read bag'),
])
def test_corrupt_or_missing_bags_give_a_clear_error(sequence_bag, tmp_path, make, message):
    bag = make(sequence_bag, tmp_path)
    for args in (['bag', 'replay', bag, '--lockstep', '--wait-node', '1'],
                 ['bag', 'eval', bag]):
        proc = run(*args, check=False)
        assert proc.returncode == 2, proc.stderr
        assert message in proc.stderr and 'Traceback' not in proc.stderr


def test_replay_without_a_node_says_so(sequence_bag):
    with pytest.raises(BagError, match='no tracker node answered within 1 s'):
        replay(sequence_bag, lockstep=True, discovery_timeout_s=1.0, log=lambda text: None)


@pytest.mark.parametrize('args,message', [
    (['--video', 'nope'], 'videos not in'),
    (['--video', VIDEO, '--camera-info', '1,2,3'], 'fx,fy,cx,cy'),
    (['--video', VIDEO, '--rate', '0'], 'positive'),
])
def test_from_sequence_bad_arguments(val_dataset_root, tmp_path, args, message):
    proc = run('bag', 'from-sequence', '--dataset', val_dataset_root, '--out',
               str(tmp_path / 'b'), *args, check=False)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr


def test_from_sequence_never_overwrites(sequence_bag, val_dataset_root):
    with pytest.raises(BagError, match='exists already'):
        from_sequence(val_dataset_root, VIDEO, sequence_bag)


def test_simulated_sequence_bag_carries_3d_truth_and_intrinsics(tmp_path):
    from siamsa_core.sim import ApproachConfig, CameraIntrinsics, export_uamt, render_approach
    from siamsa_ros.bag import GROUND_TRUTH_POSITION_TOPIC

    camera = CameraIntrinsics(160, 120, 130.0, 131.0, 79.5, 59.5)
    config = ApproachConfig(camera=camera, frames=5, seed=1)
    frames = list(render_approach(config))
    root = str(tmp_path / 'sim')
    export_uamt(frames, config, root, 'a')
    out = str(tmp_path / 'sim.mcap')
    from_sequence(root, 'a', out)
    messages = read_bag(out)
    points = [deserialize(m) for m in messages if m.topic == GROUND_TRUTH_POSITION_TOPIC]
    assert len(points) == 5
    np.testing.assert_allclose([points[-1].point.x, points[-1].point.y, points[-1].point.z],
                               frames[-1].position_m, atol=1e-6)
    info = deserialize(next(m for m in messages if m.topic == '/camera_info'))
    assert list(info.k) == [130.0, 0.0, 79.5, 0.0, 131.0, 59.5, 0.0, 0.0, 1.0]
    with open(os.path.join(root, 'truth', 'a.csv'), 'a') as handle:
        handle.write('5,0.5,0,0,1,1\n')
    with pytest.raises(BagError, match='expected 5 rows'):
        from_sequence(root, 'a', str(tmp_path / 'again.mcap'))


def test_bundled_demo_bag_is_the_demo_config_clip(tmp_path):
    """bags/demo_approach is still what scripts/make_demo_bag.sh makes from DEMO_CONFIG."""
    from siamsa_core.sim.demo import DEMO_CONFIG, DEMO_NAME, render_demo_sequence
    from siamsa_ros.bag import GROUND_TRUTH_POSITION_TOPIC
    from test.conftest import REPO_ROOT

    bag = os.path.join(REPO_ROOT, 'bags', 'demo_approach')
    assert sum(os.path.getsize(os.path.join(bag, f)) for f in os.listdir(bag)) <= 20 * 2 ** 20
    root = render_demo_sequence(str(tmp_path / 'demo'))
    clip = UAMTDataset(root).video(DEMO_NAME)
    messages = read_bag(bag)
    images = [m for m in messages if m.topic == COMPRESSED_TOPIC]
    assert len(images) == len(clip) == DEMO_CONFIG.frames
    for index in (0, len(clip) // 2, len(clip) - 1):
        with open(clip.frame_paths[index], 'rb') as handle:
            assert bytes(deserialize(images[index]).data) == handle.read()
    points = [deserialize(m).point for m in messages if m.topic == GROUND_TRUTH_POSITION_TOPIC]
    truth = np.loadtxt(os.path.join(root, 'truth', DEMO_NAME + '.csv'), delimiter=',',
                       skiprows=1)
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in points], truth[:, 2:5], atol=1e-6)
    with open(os.path.join(REPO_ROOT, 'bags', 'demo_approach_truth.csv')) as handle:
        with open(os.path.join(root, 'truth', DEMO_NAME + '.csv')) as rendered:
            assert handle.read() == rendered.read()
