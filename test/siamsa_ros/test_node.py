"""The tracking node in-process: topics, stamps, exact X / Y / Z, bad inputs of every kind."""

import math

import cv2
import pytest
import torch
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


@pytest.fixture
def env(ros_checkpoint):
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


def frames(count, step_px=2):
    return [textured_frame(target_xy=(INIT[0] + step_px * i, INIT[1] + i)) for i in range(count)]


def feed(harness, images, start=0, encoding='bgr8'):
    for index, image in enumerate(images, start):
        harness.node._on_image(make_image(image, T0 + index * 100_000_000, encoding),
                               image_to_bgr)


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


def test_position_is_exact_from_object_width(env):
    harness = env(object_width_m=0.5)
    harness.node._on_camera_info(make_camera_info(FX, FY, CX, CY, 320, 240))
    feed(harness, frames(1))
    harness.node._on_init_roi(make_roi(*INIT))
    feed(harness, frames(3)[1:], start=1)
    positions = wait_outputs(harness, 3, 'position')
    bboxes = wait_outputs(harness, 3)
    # init frame: u = 120 + 40/2 = 140, v = 110; Z = fx W / w = 500 * 0.5 / 40 = 6.25 m
    z = 6.25
    assert (positions[0].point.x, positions[0].point.y, positions[0].point.z) == (
        (140 - CX) * z / FX, (110 - CY) * z / FY, z)
    assert positions[0].point.x == -0.25 and positions[0].point.y == -0.15625
    for position, bbox in zip(positions[1:], bboxes[1:]):
        x, y, w, h = box_of(bbox)
        z = FX * 0.5 / w
        assert position.point.z == pytest.approx(z, rel=1e-6)
        # the published corners are float32 (about 1e-5 px here): 1e-6 m is far below that
        assert position.point.x == pytest.approx((x + w / 2 - CX) * z / FX, abs=1e-6)
        assert position.point.y == pytest.approx((y + h / 2 - CY) * z / FY, abs=1e-6)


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
        (140 - CX) * 3.0 / FX, (110 - CY) * 3.0 / FY, 3.0)
    x, y, w, h = box_of(bboxes[1])
    s = math.sqrt(w * h / (40 * 40))
    assert scales[1].vector.x == pytest.approx(s, rel=1e-6)
    assert (scales[1].vector.y, scales[1].vector.z) == pytest.approx((w / 40, h / 40), rel=1e-6)
    assert positions[1].point.z == pytest.approx(3.0 / s, rel=1e-6)
    assert positions[1].point.x == pytest.approx((x + w / 2 - CX) * (3.0 / s) / FX, abs=1e-6)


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
    feed(harness, images[:1])
    harness.node._on_init_roi(make_roi(*INIT))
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
        feed(harness, images[:1])
        harness.node._on_init_roi(make_roi(*INIT))
        feed(harness, images[1:], start=1)
        boxes[backend] = [box_of(m) for m in wait_outputs(harness, 4)]
    for torch_box, onnx_box in zip(boxes['torch'], boxes['onnx']):
        assert max(abs(a - b) for a, b in zip(torch_box, onnx_box)) < 1e-2


def test_random_weights_demo_model_is_labelled_untrained(env):
    harness = env(checkpoint='', random_weights=True)
    assert harness.node.settings.random_weights
    assert set(PARAMETER_NAMES) <= set(harness.node._parameters)


def test_an_unexpected_error_in_a_callback_is_logged_not_raised(env, monkeypatch):
    harness = env()
    images = frames(3)
    feed(harness, images[:1])
    harness.node._on_init_roi(make_roi(*INIT))

    def broken(*args):
        raise RuntimeError('simulated bug')

    monkeypatch.setattr(harness.node.tracker, 'step', broken)
    harness.node._image_sub.callback(make_image(images[1], T0 + 100_000_000))
    assert harness.node.rejected['internal'] == 1
    assert 'simulated bug' in harness.node.last_warning['internal']
    monkeypatch.undo()
    harness.node._image_sub.callback(make_image(images[2], T0 + 200_000_000))
    assert wait_outputs(harness, 2)
