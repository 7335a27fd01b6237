"""The tracking node in-process: topics, stamps, exact X / Y / Z, bad inputs of every kind."""

import math

import cv2
import numpy as np
import pytest
import torch
import rclpy
from geometry_msgs.msg import Point32, PolygonStamped
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, RegionOfInterest
from std_srvs.srv import Trigger

from siamsa_core.errors import ConfigError, SiamSAError
from siamsa_ros.conversions import compressed_to_bgr, image_to_bgr
from siamsa_ros.params import PARAMETER_NAMES
from test.siamsa_ros.rostest_utils import (InProcess, make_camera_info, make_image, make_roi,
                                           textured_frame)

FX, FY, CX, CY = 500.0, 400.0, 160.0, 120.0
INIT = (120, 90, 40, 40)
T0 = 1_000_000_000_000


def frames(count, step_px=2):
    return [textured_frame(target_xy=(INIT[0] + step_px * i, INIT[1] + i)) for i in range(count)]


def feed(harness, images, start=0, encoding='bgr8'):
    for index, image in enumerate(images, start):
        harness.node._on_image(make_image(image, T0 + index * 100_000_000, encoding),
                               image_to_bgr)


def start_tracking(harness, images):
    """Feed ``images[0]`` and init on ``INIT`` there (the usual start of a test)."""
    feed(harness, images[:1])
    harness.node._on_init_roi(make_roi(*INIT))


def wait_outputs(harness, count, name='bbox'):
    assert harness.spin_until(lambda: len(harness.recorder.received[name]) >= count), (
        f'expected {count} {name} messages, got {len(harness.recorder.received[name])}')
    return harness.recorder.received[name]


def box_of(polygon_msg):
    xs = [p.x for p in polygon_msg.polygon.points]
    ys = [p.y for p in polygon_msg.polygon.points]
    return min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys)


def test_tracks_over_dds_and_every_output_carries_the_image_header(env):
    harness = env(object_width_m=0.4)
    image_pub = harness.publisher(Image, '/image_raw')
    info_pub = harness.publisher(CameraInfo, '/camera_info')
    roi_pub = harness.publisher(RegionOfInterest, '/siamsa_tracker/init_roi')
    images = frames(4)
    info_pub.publish(make_camera_info(FX, FY, CX, CY, 320, 240))
    image_pub.publish(make_image(images[0], T0))
    assert harness.spin_until(lambda: harness.recorder.received['status'])  # idle answer
    roi_pub.publish(make_roi(*INIT))
    wait_outputs(harness, 1)
    for index in range(1, 4):
        image_pub.publish(make_image(images[index], T0 + index * 100_000_000))
        wait_outputs(harness, index + 1)
    wait_outputs(harness, 5, 'status')
    wait_outputs(harness, 4, 'position')
    rec = harness.recorder
    expected = [T0 + i * 100_000_000 for i in range(4)]
    for name in ('bbox', 'position', 'scale'):
        assert rec.stamps(name) == expected, name
        assert {m.header.frame_id for m in rec.received[name]} == {'camera_optical_frame'}
    assert box_of(rec.received['bbox'][0]) == INIT
    statuses = [{kv.key: kv.value for kv in m.status[0].values} for m in rec.received['status']]
    assert statuses[0]['status'] == 'idle'
    assert [s['frame_index'] for s in statuses[1:]] == ['0', '1', '2', '3']
    assert all(s['status'] in ('tracking', 'low_confidence', 'lost') for s in statuses[1:])
    assert rec.received['scale'][0].vector.x == 1.0
    assert float(statuses[2]['step_ms']) > 0


def test_size_calibration_reaches_the_tracker_and_measures_at_init(env):
    harness = env(size_calibration=0.5, size_calibration_fade=1.5)
    images = frames(3)
    start_tracking(harness, images)
    feed(harness, images[1:], start=1)
    wait_outputs(harness, 3, 'status')
    config = harness.node.tracker.config
    assert (config.size_calibration, config.size_calibration_fade) == (0.5, 1.5)
    state = harness.node._state
    assert state is not None and np.all(np.isfinite(state.size_bias_log))
    assert np.any(state.size_bias_log != 0)


@pytest.fixture(scope='module')
def calibrated_checkpoint(ros_checkpoint, tmp_path_factory):
    """``ros_checkpoint`` recording size_calibration 0.5 / fade 0.7 (as the bundled model)."""
    import siamsa_core
    from siamsa_core.network.checkpoint import save_derived_checkpoint

    path = str(tmp_path_factory.mktemp('calibrated') / 'model.pt')
    save_derived_checkpoint(siamsa_core.load_model(ros_checkpoint), path, 'note', 'test',
                            tracker_defaults={'size_calibration': 0.5,
                                              'size_calibration_fade': 0.7})
    return path


@pytest.mark.parametrize('overrides,expected', [
    ({}, (0.5, 0.7)),  # -1 (the default): the model's values
    ({'size_calibration': 0.0}, (0.0, 0.7)),  # a set value replaces the model's
    ({'size_calibration': 0.25, 'size_calibration_fade': 2.0}, (0.25, 2.0)),
])
def test_size_calibration_defaults_to_the_models_recorded_value(env, calibrated_checkpoint,
                                                                overrides, expected):
    harness = env(checkpoint=calibrated_checkpoint, **overrides)
    config = harness.node.tracker.config
    assert (config.size_calibration, config.size_calibration_fade) == expected


def test_a_recorded_setting_that_a_node_parameter_replaces_is_named(ros_checkpoint, tmp_path):
    # size_rate_gain is a node parameter (default 0, the release): it replaces the recorded
    # 0.5, and build_tracker's description (the node's debug log at start) says so.
    import siamsa_core
    from siamsa_core.network.checkpoint import save_derived_checkpoint
    from siamsa_ros.params import build_tracker, settings_with

    path = str(tmp_path / 'model.pt')
    save_derived_checkpoint(siamsa_core.load_model(ros_checkpoint), path, 'note', 'test',
                            tracker_defaults={'size_rate_gain': 0.5, 'size_calibration': 0.25})
    tracker, description = build_tracker(settings_with(checkpoint=path, backend='torch'))
    assert (tracker.config.size_rate_gain, tracker.config.size_calibration) == (0.0, 0.25)
    assert 'as applied: size_calibration=0.25, size_rate_gain=0.0' in description
    assert 'replaced the recorded size_rate_gain 0.5 -> 0.0' in description
    tracker, description = build_tracker(settings_with(checkpoint=path, backend='torch',
                                                       size_rate_gain=0.5))
    assert tracker.config.size_rate_gain == 0.5 and 'replaced' not in description


def test_a_model_that_records_no_settings_runs_the_release_settings(env):
    config = env().node.tracker.config
    assert (config.size_calibration, config.size_calibration_fade) == (0.0, 0.7)


def test_flow_turn_parameters_reach_the_tracker(env):
    config = env(size_source='flow', flow_turn_frames=0.0, max_flow_turn=0.1).node.tracker.config
    assert (config.flow_turn_frames, config.max_flow_turn) == (0.0, 0.1)


def test_the_cue_parameters_reach_the_tracker(env):
    config = env(appearance_ratio=0.85, appearance_frames=3, cue_patience=2,
                 reacquire_wide_scales=3, reacquire_growth_step=0.4).node.tracker.config
    assert (config.appearance_ratio, config.appearance_frames, config.cue_patience,
            config.reacquire_wide_scales, config.reacquire_growth_step) == (0.85, 3, 2, 3, 0.4)


def test_flow_size_source_reports_its_frames_in_status(env):
    harness = env(size_source='flow')
    images = frames(5)
    start_tracking(harness, images)
    feed(harness, images[1:], start=1)
    wait_outputs(harness, 5, 'status')
    statuses = [{kv.key: kv.value for kv in m.status[0].values}
                for m in harness.recorder.received['status']]
    # a plain square target: few corners, so most steps fall back to the network's size
    counts = [int(s['flow_frames']) for s in statuses[-5:]]
    assert counts[0] == 0 and counts == sorted(counts) and counts[-1] <= 4
    assert harness.node.tracker.config.size_source == 'flow'
    assert (harness.node.tracker.config.flow_turn_frames,
            harness.node.tracker.config.max_flow_turn) == (100.0, 0.3)
    plain = env()
    start_tracking(plain, images)
    wait_outputs(plain, 1, 'status')
    assert 'flow_frames' not in {kv.key for kv in plain.recorder.received['status'][-1]
                                 .status[0].values}


def test_position_is_exact_from_object_width(env):
    harness = env(object_width_m=0.5)
    harness.node._on_camera_info(make_camera_info(FX, FY, CX, CY, 320, 240))
    feed(harness, frames(1))
    harness.node._on_init_roi(make_roi(*INIT))
    feed(harness, frames(3)[1:], start=1)
    positions = wait_outputs(harness, 3, 'position')
    bboxes = wait_outputs(harness, 3)
    # init frame: u = 120 + 40/2 - 0.5 = 139.5, v = 109.5 (K's pixel centres);
    # Z = fx W / w = 500 * 0.5 / 40 = 6.25 m
    z = 6.25
    assert (positions[0].point.x, positions[0].point.y, positions[0].point.z) == (
        (139.5 - CX) * z / FX, (109.5 - CY) * z / FY, z)
    assert positions[0].point.x == -0.25625 and positions[0].point.y == -0.1640625
    for position, bbox in zip(positions[1:], bboxes[1:]):
        x, y, w, h = box_of(bbox)
        z = FX * 0.5 / w
        assert position.point.z == pytest.approx(z, rel=1e-6)
        # the published corners are float32 (about 1e-5 px here): 1e-6 m is far below that
        assert position.point.x == pytest.approx((x + w / 2 - 0.5 - CX) * z / FX, abs=1e-6)
        assert position.point.y == pytest.approx((y + h / 2 - 0.5 - CY) * z / FY, abs=1e-6)


def test_position_is_exact_from_initial_range_and_scale(env):
    harness = env(initial_range_m=3.0)
    harness.node._on_camera_info(make_camera_info(FX, FY, CX, CY, 320, 240))
    feed(harness, frames(3))
    harness.node._on_init_box(_polygon(INIT, T0 + 200_000_000))
    feed(harness, frames(4)[3:], start=3)
    positions = wait_outputs(harness, 2, 'position')
    scales = wait_outputs(harness, 2, 'scale')
    bboxes = wait_outputs(harness, 2)
    assert (positions[0].point.x, positions[0].point.y, positions[0].point.z) == (
        (139.5 - CX) * 3.0 / FX, (109.5 - CY) * 3.0 / FY, 3.0)
    x, y, w, h = box_of(bboxes[1])
    s = math.sqrt(w * h / (40 * 40))
    assert scales[1].vector.x == pytest.approx(s, rel=1e-6)
    assert (scales[1].vector.y, scales[1].vector.z) == pytest.approx((w / 40, h / 40), rel=1e-6)
    assert positions[1].point.z == pytest.approx(3.0 / s, rel=1e-6)
    assert positions[1].point.x == pytest.approx((x + w / 2 - 0.5 - CX) * (3.0 / s) / FX,
                                                 abs=1e-6)


def _polygon(box, stamp_ns):
    msg = PolygonStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    x, y, w, h = box
    msg.polygon.points = [Point32(x=float(px), y=float(py)) for px, py in
                          ((x, y), (x + w, y), (x + w, y + h), (x, y + h))]
    return msg


def test_stamped_init_starts_on_the_buffered_image_and_catches_up(env):
    harness = env()
    feed(harness, frames(5))
    harness.node._on_init_box(_polygon(INIT, T0 + 200_000_000))
    bboxes = wait_outputs(harness, 3)
    assert harness.recorder.stamps('bbox') == [T0 + i * 100_000_000 for i in (2, 3, 4)]
    assert box_of(bboxes[0]) == INIT


def test_stamped_init_for_a_future_image_waits_for_it(env):
    harness = env()
    feed(harness, frames(1))
    harness.node._on_init_box(_polygon(INIT, T0 + 100_000_000))
    assert not harness.node.tracking
    feed(harness, frames(2)[1:], start=1)
    wait_outputs(harness, 1)
    assert harness.recorder.stamps('bbox') == [T0 + 100_000_000]


def test_stamped_init_older_than_the_buffer_is_rejected(env):
    harness = env(frame_buffer_size=2)
    feed(harness, frames(4))
    harness.node._on_init_box(_polygon(INIT, T0))
    assert not harness.node.tracking
    assert 'no image with that stamp among the 2 buffered images' in (
        harness.node.last_warning['init'])


def test_stale_frames_are_dropped_not_queued(env):
    harness = env()
    image_pub = harness.publisher(Image, '/image_raw')
    roi_pub = harness.publisher(RegionOfInterest, '/siamsa_tracker/init_roi')
    images = frames(8)
    image_pub.publish(make_image(images[0], T0))
    harness.spin_until(lambda: harness.recorder.received['status'])
    roi_pub.publish(make_roi(*INIT))
    wait_outputs(harness, 1)
    for index in range(1, 8):  # a burst while the node is busy (not spinning)
        image_pub.publish(make_image(images[index], T0 + index * 100_000_000))
    harness.spin_until(lambda: False, 1.5)
    stamps = harness.recorder.stamps('bbox')
    assert stamps[0] == T0 and stamps[-1] == T0 + 700_000_000
    assert len(stamps) < 8  # the depth-1 queue kept the latest image only


def test_compressed_transport(env):
    harness = env(image_transport='compressed')
    image = frames(1)[0]
    msg = CompressedImage(format='jpeg', data=cv2.imencode('.jpg', image)[1].tobytes())
    msg.header.stamp.sec = 1000
    harness.node._on_image(msg, compressed_to_bgr)
    harness.node._on_init_roi(make_roi(*INIT))
    assert harness.node.tracking
    pub = harness.publisher(CompressedImage, '/image_raw/compressed')
    msg.header.stamp.sec = 1001
    pub.publish(msg)
    wait_outputs(harness, 2)


def test_reset_service(env):
    harness = env()
    feed(harness, frames(1))
    harness.node._on_init_roi(make_roi(*INIT))
    assert harness.node.tracking
    client = harness.recorder.create_client(Trigger, '/siamsa_tracker/reset')
    assert harness.spin_until(client.service_is_ready)
    future = client.call_async(Trigger.Request())
    assert harness.spin_until(future.done)
    assert future.result().success and future.result().message == 'tracking stopped'
    assert not harness.node.tracking


def _bad(image, **changes):
    msg = make_image(image, T0 + 10 * 100_000_000)
    for key, value in changes.items():
        setattr(msg, key, value)
    return msg


@pytest.mark.parametrize('changes,message', [
    ({'encoding': 'xyz16'}, 'unsupported image encoding'),
    ({'step': 100}, 'step 100 is smaller than a bgr8 row'),
    ({'data': b'\x00' * 1000}, 'image data is truncated'),
    ({'width': 0, 'height': 0, 'step': 0, 'data': b''}, 'image is empty'),
])
def test_bad_images_are_skipped_with_a_clear_message(env, changes, message):
    harness = env()
    images = frames(2)
    start_tracking(harness, images)
    harness.node._on_image(_bad(images[1], **changes), image_to_bgr)
    assert harness.node.rejected['image'] == 1
    assert message in harness.node.last_warning['image']
    feed(harness, images[1:], start=1)  # still alive and tracking
    assert wait_outputs(harness, 2) and harness.node.tracking


def test_undecodable_compressed_image_is_skipped(env):
    harness = env(image_transport='compressed')
    msg = CompressedImage(format='jpeg', data=b'\xff\xd8 not a jpeg')
    harness.node._on_image(msg, compressed_to_bgr)
    assert 'cannot decode compressed image' in harness.node.last_warning['image']


@pytest.mark.parametrize('init,message', [
    (make_roi(0, 0, 0, 10), 'has no area'),
    (_polygon((float('nan'), 1.0, 10.0, 10.0), 0), 'non-finite'),
    (make_roi(1000, 1000, 20, 20), 'lies entirely outside the 320x240 image'),
    (_polygon((-100.0, -100.0, 50.0, 50.0), 0), 'lies entirely outside'),
])
def test_bad_init_boxes_are_rejected(env, init, message):
    harness = env()
    feed(harness, frames(1))
    callback = (harness.node._on_init_roi if isinstance(init, RegionOfInterest)
                else harness.node._on_init_box)
    callback(init)
    assert not harness.node.tracking
    assert message in harness.node.last_warning['init']


def test_init_before_any_image_starts_on_the_next_image(env):
    harness = env()
    harness.node._on_init_roi(make_roi(*INIT))
    assert 'received before any image' in harness.node.last_warning['init_before_image']
    assert not harness.node.tracking
    feed(harness, frames(1))
    assert harness.node.tracking
    wait_outputs(harness, 1)
    assert harness.recorder.stamps('bbox') == [T0]


def test_missing_and_invalid_camera_info(env):
    harness = env(object_width_m=0.5)
    feed(harness, frames(1))
    harness.node._on_init_roi(make_roi(*INIT))
    assert 'no valid camera_info received' in harness.node.last_warning['camera_info']
    harness.node._on_camera_info(make_camera_info(0.0, 0.0, 0.0, 0.0))
    assert 'uncalibrated' in harness.node.last_warning['camera_info']
    bad = make_camera_info(FX, FY, CX, CY)
    bad.k = [FX, 0.0, float('nan'), 0.0, FY, CY, 0.0, 0.0, 1.0]
    harness.node._on_camera_info(bad)
    assert 'finite' in harness.node.last_warning['camera_info']
    wait_outputs(harness, 1)
    assert harness.recorder.received['position'] == []


def test_a_missing_default_model_fails_to_start_with_a_clear_message(monkeypatch, tmp_path):
    monkeypatch.setenv('SIAMSA_DEFAULT_WEIGHTS', str(tmp_path / 'none.pt'))
    with pytest.raises(ConfigError, match='does not exist: set the parameter checkpoint'):
        InProcess({})


@pytest.mark.parametrize('overrides,message', [
    ({'variant': 'v3'}, 'variant'),
    ({'object_width_m': 0.5, 'initial_range_m': 2.0}, 'set only one'),
    ({'object_width_m': -1.0}, 'object_width_m'),
    ({'image_transport': 'theora'}, 'image_transport'),
    ({'size_source': 'depth'}, 'size_source'),
    ({'flow_turn_frames': -1.0}, 'flow_turn_frames'),
    ({'max_flow_turn': 3.0}, 'max_flow_turn'),
    ({'size_calibration': 1.5}, 'size_calibration'),
    ({'size_calibration': -0.5}, 'the model\'s value'),
    ({'size_calibration_fade': 0.0}, 'size_calibration_fade'),
    ({'lost_patience': 'many'}, 'lost_patience'),
    ({'device': 'cuda:7'}, 'cuda'),
    ({'backend': 'onnx', 'precision': 'bf16'}, 'not available with backend'),
    ({'backend': 'torch', 'precision': 'int8'}, 'not available with backend'),
    ({'backend': 'onnx', 'precision': 'int8'}, 'needs onnx_dir'),
    ({'backend': 'onnx', 'onnx_dir': '/nonexistent'}, 'not found'),
])
def test_invalid_parameters_fail_to_start(ros_checkpoint, overrides, message):
    threads = torch.get_num_threads()
    with pytest.raises(SiamSAError, match=message):
        InProcess({'checkpoint': ros_checkpoint, 'threads': 1, **overrides})
    torch.set_num_threads(threads)


def test_onnx_backend_gives_the_torch_boxes(env):
    images = frames(4)
    boxes = {}
    for backend in ('torch', 'onnx'):
        harness = env(backend=backend)
        assert type(harness.node.tracker.backend).__name__ == (
            'OnnxBackend' if backend == 'onnx' else 'TorchBackend')
        start_tracking(harness, images)
        feed(harness, images[1:], start=1)
        boxes[backend] = [box_of(m) for m in wait_outputs(harness, 4)]
    for torch_box, onnx_box in zip(boxes['torch'], boxes['onnx']):
        assert max(abs(a - b) for a, b in zip(torch_box, onnx_box)) < 1e-2


def test_random_weights_demo_model_is_labelled_untrained(env):
    harness = env(checkpoint='', random_weights=True)
    assert harness.node.settings.random_weights
    assert set(PARAMETER_NAMES) <= set(harness.node._parameters)


def test_an_image_in_flight_at_shutdown_is_dropped_quietly(env, monkeypatch):
    # Ctrl-C while a step runs: rclpy invalidates the context, the step's publish fails;
    # that is no internal error (no traceback in the log, and no second publish attempt).
    harness = env()
    images = frames(2)
    start_tracking(harness, images)

    def interrupted(*args):
        rclpy.try_shutdown(context=harness.context)
        raise RuntimeError('Failed to publish: publisher\'s context is invalid')

    monkeypatch.setattr(harness.node, '_process', interrupted)
    harness.node._on_image(make_image(images[1], T0 + 100_000_000), image_to_bgr)
    assert harness.node.rejected['internal'] == 0
    # The same for the other subscriptions (an init whose first publish meets the shutdown).
    monkeypatch.setattr(harness.node, '_init_on_latest', interrupted)
    harness.node._guarded(harness.node._on_init_roi)(make_roi(*INIT))
    assert harness.node.rejected['internal'] == 0


def test_an_unexpected_error_in_a_callback_is_logged_not_raised(env, monkeypatch):
    harness = env()
    images = frames(3)
    start_tracking(harness, images)

    def broken(*args):
        raise RuntimeError('simulated bug')

    monkeypatch.setattr(harness.node.tracker, 'step', broken)
    harness.node._image_sub.callback(make_image(images[1], T0 + 100_000_000))
    assert harness.node.rejected['internal'] == 1
    assert 'simulated bug' in harness.node.last_warning['internal']
    monkeypatch.undo()
    harness.node._image_sub.callback(make_image(images[2], T0 + 200_000_000))
    assert wait_outputs(harness, 2)


# -- hostile input (issue 13): every case once, each followed by a frame that must be answered --
def _statuses(harness):
    return [{kv.key: kv.value for kv in m.status[0].values}
            for m in harness.recorder.received['status']]


def _answered(harness, count):
    """Spin until ``count`` ~/status answers arrived; return them."""
    assert harness.spin_until(lambda: len(harness.recorder.received['status']) >= count), (
        len(harness.recorder.received['status']))
    return _statuses(harness)


def test_a_warning_then_an_unexpected_error_does_not_kill_the_node(env, monkeypatch):
    harness = env()
    images = frames(3)
    start_tracking(harness, images)
    harness.node._image_sub.callback(_bad(images[1], encoding='xyz16'))  # a warning first

    def broken(*args):
        raise RuntimeError('simulated bug')

    monkeypatch.setattr(harness.node.tracker, 'step', broken)
    harness.node._image_sub.callback(make_image(images[1], T0 + 100_000_000))  # then an error
    harness.node._image_sub.callback(_bad(images[1], encoding='xyz16'))  # and a warning again
    assert harness.node.rejected['internal'] == 1 and harness.node.rejected['image'] == 2
    monkeypatch.undo()
    harness.node._image_sub.callback(make_image(images[2], T0 + 200_000_000))
    # the frame that met the bug is answered too (status lost), then tracking goes on
    statuses = _answered(harness, 4)  # idle, init, the bug's frame, the next frame
    assert statuses[2]['status'] == 'lost' and statuses[3]['frame_index'] == '1'


def test_odd_width_yuv422_is_rejected_not_raised(env):
    harness = env()
    msg = Image(height=600, width=801, encoding='yuv422', step=1602, data=b'\x80' * 1602 * 600)
    harness.node._image_sub.callback(msg)
    assert 'needs an even width' in harness.node.last_warning['image']
    feed(harness, frames(1))
    assert _answered(harness, 1)[0]['status'] == 'idle'


@pytest.mark.parametrize('roi', [(0, 0, 100000, 100000), (0, 0, 4294967295, 4294967295)])
def test_a_huge_init_roi_is_rejected_without_allocating(env, roi):
    harness = env()
    feed(harness, frames(1))
    harness.node._roi_sub.callback(make_roi(*roi))
    assert not harness.node.tracking
    assert 'larger than 4 times the 320x240 image' in harness.node.last_warning['init']
    feed(harness, frames(2)[1:], start=1)
    assert _answered(harness, 2)[1]['status'] == 'idle'


def test_a_finite_box_much_larger_than_the_image_costs_at_most_a_normal_step(env):
    harness = env()
    images = [textured_frame(600, 800, (350 + i, 250), 80, seed=i) for i in range(12)]
    harness.node._on_image(make_image(images[0], T0), image_to_bgr)
    harness.node._on_init_roi(make_roi(350, 250, 80, 80))
    for index in range(1, 8):
        harness.node._on_image(make_image(images[index], T0 + index), image_to_bgr)
    steps = [float(s['step_ms']) for s in _answered(harness, 8)[1:]]
    harness.node._on_init_roi(make_roi(0, 0, 3000, 3000))  # rejected: > 4x the image height
    assert 'larger than 4 times' in harness.node.last_warning['init']
    harness.node._on_init_box(_polygon((-1500.0, -1100.0, 3199.0, 2399.0), 0))  # accepted
    assert harness.node.tracking
    for index in range(8, 12):
        harness.node._on_image(make_image(images[index], T0 + index), image_to_bgr)
    big = [float(s['step_ms']) for s in _answered(harness, 13)[-4:]]
    assert min(big) <= 2 * sorted(steps)[len(steps) // 2], (big, steps)


def test_plumb_bob_with_three_d_terms_is_rejected_and_frames_are_answered(env):
    harness = env(object_width_m=0.5)
    info = make_camera_info(FX, FY, CX, CY, 320, 240)
    info.d = [0.1, -0.05, 0.001]
    harness.node._info_sub.callback(info)
    assert 'D has 3 terms; plumb_bob needs 5' in harness.node.last_warning['camera_info']
    feed(harness, frames(1))
    harness.node._on_init_roi(make_roi(*INIT))
    feed(harness, frames(3)[1:], start=1)
    assert [s['frame_index'] for s in _answered(harness, 4)] == ['-1', '0', '1', '2']


def test_a_compressed_image_decoding_to_8000_square_is_capped_before_decoding(env):
    harness = env(image_transport='compressed')
    png = png_of_zeros(8000, 8000)
    assert len(png) < 1_000_000  # under 1 MB of bytes, 192 MB of pixels
    harness.node._image_sub.callback(CompressedImage(format='png', data=png))
    assert 'exceeds the cap of 16777216 px' in harness.node.last_warning['image_too_large']
    assert harness.node.rejected['image_too_large'] == 1 and not len(harness.node._frames)
    image = frames(1)[0]
    good = CompressedImage(format='jpeg', data=cv2.imencode('.jpg', image)[1].tobytes())
    harness.node._image_sub.callback(good)
    assert _answered(harness, 1)[0]['status'] == 'idle'


def png_of_zeros(width, height):
    """A valid black RGB PNG of any size, built row by row (never the whole image in memory)."""
    import struct
    import zlib

    def chunk(kind, data):
        return (struct.pack('>I', len(data)) + kind + data
                + struct.pack('>I', zlib.crc32(kind + data) & 0xFFFFFFFF))

    rows = 100  # height must be a multiple
    packer, block = zlib.compressobj(1), b'\x00' * ((1 + 3 * width) * rows)
    body = b''.join(packer.compress(block) for _ in range(height // rows)) + packer.flush()
    header = struct.pack('>IIBBBBB', width, height, 8, 2, 0, 0, 0)
    return (b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', header) + chunk(b'IDAT', body)
            + chunk(b'IEND', b''))


@pytest.mark.parametrize('k,message', [
    ([1e308, 0.0, 1e308, 0.0, 1e308, 1e308, 0.0, 0.0, 1.0], 'implausible'),
    ([FX, 0.0, 1e12, 0.0, FY, CY, 0.0, 0.0, 1.0], 'cx=1000000000000.0 is implausible'),
    ([FX, 0.0, CX, 0.0, FY, CY, 0.0, 0.0, 0.0], 'not an intrinsic matrix'),
])
def test_implausible_intrinsics_are_rejected_and_no_inf_position_is_published(env, k, message):
    harness = env(object_width_m=0.5)
    info = make_camera_info(FX, FY, CX, CY, 320, 240)
    info.k = k
    harness.node._info_sub.callback(info)
    assert message in harness.node.last_warning['camera_info']
    feed(harness, frames(1))
    harness.node._on_init_roi(make_roi(*INIT))
    _answered(harness, 1)
    assert harness.recorder.received['position'] == []


def test_non_finite_network_outputs_are_status_lost(env, monkeypatch):
    import numpy as np

    harness = env()
    feed(harness, frames(1))
    harness.node._on_init_roi(make_roi(*INIT))
    track = harness.node.tracker.backend.track

    def nan_track(x_crop, features):
        outputs = track(x_crop, features)
        return {name: np.full_like(value, np.nan) for name, value in outputs.items()}

    monkeypatch.setattr(harness.node.tracker.backend, 'track', nan_track)
    feed(harness, frames(3)[1:], start=1)
    statuses = _answered(harness, 4)  # idle, init, then the two NaN steps
    assert [s['status'] for s in statuses[2:]] == ['lost', 'lost']
    assert all(s['score'] == 'nan' for s in statuses[2:])


def test_a_checkpoint_with_a_nan_weight_fails_to_start(ros_checkpoint, tmp_path):
    payload = torch.load(ros_checkpoint, weights_only=True)
    payload['state_dict']['psan.cls1_out.bias'][0] = float('nan')
    bad = str(tmp_path / 'nan.pt')
    torch.save(payload, bad)
    with pytest.raises(SiamSAError, match='non-finite'):
        InProcess({'checkpoint': bad, 'threads': 1})


def test_threads_default_is_one_for_a_shared_cpu():
    from siamsa_ros.params import PARAMETERS, NodeSettings

    assert NodeSettings().threads == 1
    assert {p.name: p.default for p in PARAMETERS}['threads'] == 1


def test_frame_buffer_is_bounded_in_bytes(env):
    harness = env(frame_buffer_size=50, frame_buffer_mb=1)  # 1 MiB: four 320x240 frames
    feed(harness, frames(10))
    assert len(harness.node._frames) == 4 and harness.node._frames.nbytes <= 1024 * 1024
    assert harness.node._frames[-1].stamp_ns == T0 + 9 * 100_000_000
    big = textured_frame(600, 800, (10, 10), 20)  # 1.4 MB: larger than the bound, kept alone
    harness.node._on_image(make_image(big, T0 + 10 ** 10), image_to_bgr)
    assert len(harness.node._frames) == 1


def test_a_raw_image_above_the_pixel_cap_is_skipped_before_conversion(env):
    harness = env(max_image_pixels=320 * 240 - 1)
    harness.node._image_sub.callback(make_image(frames(1)[0], T0, 'rgb8'))
    assert 'exceeds the cap of 76799 px' in harness.node.last_warning['image_too_large']
    harness.node._image_sub.callback(make_image(frames(1)[0][:200], T0 + 1))
    assert _answered(harness, 1)[0]['status'] == 'idle'


def test_the_default_backend_gives_the_torch_boxes_of_the_bundled_model(env, val_dataset_root):
    """The node's default path (no checkpoint, ``backend:=auto``: OpenVINO fp32 where installed,
    else ONNX Runtime, on the bundled graphs) against torch on ``default.pt`` offline, with the
    same tracker settings, on the first 30 frames of a real sequence."""
    import siamsa_core
    from siamsa_core import bundled
    from siamsa_core.datasets import UAMTDataset, read_image_bgr
    from siamsa_core.runs.ope import release_init_box

    video = UAMTDataset(val_dataset_root, ['UAV123_10fps_wakeboard7']).video(
        'UAV123_10fps_wakeboard7')
    images = [read_image_bgr(p) for p in video.frame_paths[:30]]
    init = tuple(int(round(v)) for v in release_init_box(video.gt_xywh[0]))
    harness = env(checkpoint='')
    assert harness.node.tracker.backend.__class__.__name__ in ('OpenVinoBackend', 'OnnxBackend')
    assert harness.node.settings.precision == 'auto'
    feed(harness, images[:1])
    harness.node._on_init_roi(make_roi(*init))
    wait_outputs(harness, 1)
    for index in range(1, len(images)):  # the recorder keeps 10 messages: take each one in turn
        feed(harness, images[index:index + 1], start=index)
        wait_outputs(harness, index + 1)
    node_boxes = np.array([box_of(m) for m in harness.recorder.received['bbox']])
    offline = siamsa_core.SiamSATracker(siamsa_core.load_model(bundled.BUNDLED_WEIGHTS),
                                        harness.node.tracker.config)
    offline.init(images[0], init)
    torch_boxes = np.array([init] + [offline.update(i).box_xywh for i in images[1:]])
    deviation = np.abs(node_boxes - torch_boxes).max(axis=1)
    # Measured (AMD EPYC, OpenVINO fp32, 2026-12-24): at most 5e-5 px over all 67 frames,
    # float32 box corners of ~/bbox included.
    assert deviation.max() <= 1e-3, deviation


def test_the_training_free_tracker_runs_in_the_node(env):
    from siamsa_core.tracking.correlation import CorrelationConfig, CorrelationTracker

    harness = env(tracker_kind='xcorr', checkpoint='', object_width_m=0.4)
    assert isinstance(harness.node.tracker, CorrelationTracker)
    assert harness.node.tracker.config == CorrelationConfig.floor()
    images = frames(5, step_px=3)
    harness.node._on_camera_info(make_camera_info(FX, FY, CX, CY, 320, 240))
    start_tracking(harness, images)
    feed(harness, images[1:], start=1)
    boxes = [box_of(m) for m in wait_outputs(harness, 5)]
    assert boxes[0] == INIT
    x, y, w, h = boxes[-1]  # the target moved (12, 4) px
    assert abs(x - (INIT[0] + 12)) <= 4 and abs(y - (INIT[1] + 4)) <= 4, boxes
    wait_outputs(harness, 5, 'position')
    statuses = [{kv.key: kv.value for kv in m.status[0].values}
                for m in harness.recorder.received['status']]
    assert {s['status'] for s in statuses} <= {'idle', 'tracking'}
    # a click needs the network's proposal: refused with the reason, tracking goes on
    from geometry_msgs.msg import PointStamped

    click = PointStamped()
    click.point.x, click.point.y = 140.0, 110.0
    harness.node._on_init_point(click)
    assert 'tracker_kind siamsa' in harness.node.last_warning['init']
    assert harness.node.tracking


@pytest.mark.parametrize('overrides,message', [
    ({'size_source': 'flow'}, 'size_source do not apply'),
    ({'checkpoint': 'x.pt'}, 'checkpoint do not apply'),
    ({'lost_score': 0.1, 'reacquire_score': 0.8}, 'lost_score, reacquire_score do not apply'),
    ({'precision': 'bf16', 'backend': 'openvino'}, 'fp32 on the CPU'),
])
def test_settings_the_training_free_tracker_cannot_honour_are_refused(overrides, message):
    from siamsa_ros.params import settings_with

    with pytest.raises(ConfigError, match=message):
        settings_with(tracker_kind='xcorr', **overrides)


def test_the_training_free_tracker_without_torch_or_onnx_is_one_clear_error(monkeypatch):
    import sys

    from siamsa_ros.params import build_tracker, settings_with

    monkeypatch.setitem(sys.modules, 'onnx', None)  # import onnx raises ImportError
    with pytest.raises(ConfigError, match='tracker_kind xcorr needs onnx: '):
        build_tracker(settings_with(tracker_kind='xcorr'))
    monkeypatch.setitem(sys.modules, 'torch', None)
    with pytest.raises(ConfigError, match='tracker_kind xcorr needs torch and onnx'):
        build_tracker(settings_with(tracker_kind='xcorr'))
