"""Property tests: every subscription callback of the node with generated messages (issue 13).

Each generated message goes through the callback the middleware calls (the guarded one), then
one valid frame follows; the node must answer that frame on ``~/status``, must never log an
internal error (an exception the callbacks did not map to a rejection) and must handle each
message in bounded time. ``SIAMSA_FUZZ_EXAMPLES`` raises the number of examples per message
type (default 40).
"""

import os
import struct
import time

import cv2
import numpy as np
import pytest
import torch
from geometry_msgs.msg import Point32, PolygonStamped
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, RegionOfInterest

from siamsa_ros.conversions import SUPPORTED_ENCODINGS, stamp_to_ns
from test.siamsa_ros.rostest_utils import InProcess, make_camera_info, make_image, textured_frame

EXAMPLES = int(os.environ.get('SIAMSA_FUZZ_EXAMPLES', '40'))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow, HealthCheck.data_too_large])
VALID_T0 = 1_700_000_000_000_000_000
U32 = 2 ** 32 - 1
CHANNELS = {'bgr8': 3, '8UC3': 3, 'rgb8': 3, 'bgra8': 4, '8UC4': 4, 'rgba8': 4, 'mono8': 1,
            '8UC1': 1, 'mono16': 2, '16UC1': 2, 'yuv422': 2, 'uyvy': 2, 'yuv422_yuy2': 2,
            'yuyv': 2}


class Fuzzed:
    """A node in a private context, a spy on its status answers and the valid frame feeder."""

    def __init__(self, overrides):
        self.threads = torch.get_num_threads()  # the node sets its own; later tests need theirs
        self.harness = InProcess(overrides)
        self.node = self.harness.node
        self.answered = []
        publish = self.node._status_pub.publish

        def spy(msg):
            self.answered.append(stamp_to_ns(msg.header.stamp))
            publish(msg)

        self.node._status_pub.publish = spy
        self.count = 0
        self.valid = textured_frame(seed=3)
        self.encode = {'jpeg': cv2.imencode('.jpg', self.valid)[1].tobytes()}

    def valid_frame_is_answered(self):
        """Send the next valid frame through the subscription; True when it was answered."""
        self.count += 1
        stamp = VALID_T0 + self.count * 1_000_000
        if self.node.settings.image_transport == 'compressed':
            msg = CompressedImage(format='jpeg', data=self.encode['jpeg'])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        else:
            msg = make_image(self.valid, stamp)
        self.node._image_sub.callback(msg)
        return stamp in self.answered

    def init_and_step_s(self):
        """The same-run baseline: the fastest of three inits + steps of the node's own tracker
        on the valid frame (s), measured once."""
        if not hasattr(self, '_init_and_step_s'):
            tracker, times = self.node.tracker, []
            for _ in range(3):
                start = time.perf_counter()
                state = tracker.start(self.valid, (120.0, 90.0, 40.0, 40.0))
                tracker.step(state, self.valid)
                times.append(time.perf_counter() - start)
            self._init_and_step_s = min(times)
        return self._init_and_step_s

    def close(self):
        self.harness.close()
        torch.set_num_threads(self.threads)


@pytest.fixture(scope='module')
def raw_node(ros_checkpoint):
    fuzzed = Fuzzed({'checkpoint': ros_checkpoint, 'threads': 1, 'log_throttle_s': 0.0,
                     'object_width_m': 0.5, 'frame_buffer_size': 4})
    fuzzed.node._info_sub.callback(make_camera_info(300.0, 300.0, 160.0, 120.0, 320, 240))
    yield fuzzed
    fuzzed.close()


@pytest.fixture(scope='module')
def compressed_node(ros_checkpoint):
    fuzzed = Fuzzed({'checkpoint': ros_checkpoint, 'threads': 1, 'log_throttle_s': 0.0,
                     'image_transport': 'compressed', 'initial_range_m': 3.0})
    yield fuzzed
    fuzzed.close()


def _check(fuzzed, callback, msg):
    internal = fuzzed.node.rejected['internal']
    start = time.perf_counter()
    callback(msg)  # the guarded callback: it must not raise
    # no message costs more than a few frames (a stamped init may catch up 4 buffered ones:
    # an init and five steps), against this run's own init + step (30x: a busy machine)
    assert time.perf_counter() - start < 30 * fuzzed.init_and_step_s()
    assert fuzzed.valid_frame_is_answered(), fuzzed.node.last_warning
    assert fuzzed.node.rejected['internal'] == internal, fuzzed.node.last_warning['internal']


# -- strategies ------------------------------------------------------------------------------
stamps = st.one_of(
    st.just((0, 0)),
    st.builds(lambda n: divmod(VALID_T0 + n * 1_000_000, 1_000_000_000),
              st.integers(-3, 3)).map(lambda sn: (sn[0], sn[1])),
    st.tuples(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, U32)))
floats32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
big_or_small = st.one_of(st.integers(0, 40), st.integers(0, U32))


def _stamped(msg, stamp):
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    return msg


@st.composite
def images(draw):
    encoding = draw(st.one_of(st.sampled_from(SUPPORTED_ENCODINGS), st.text(max_size=12)))
    height, width = draw(big_or_small), draw(big_or_small)
    row = width * CHANNELS.get(encoding, 1)
    step = draw(st.one_of(st.just(row), st.integers(row, row + 9).filter(lambda s: s <= U32),
                          st.integers(0, U32))) if row <= U32 else draw(st.integers(0, U32))
    wanted = step * height
    size = draw(st.one_of(st.just(min(wanted, 60000)), st.integers(0, 60000)))
    data = np.random.default_rng(draw(st.integers(0, 2 ** 32))).bytes(size)
    msg = Image(height=height, width=width, encoding=encoding, step=step,
                is_bigendian=draw(st.integers(0, 255)), data=data)
    msg.header.frame_id = draw(st.text(max_size=16))
    return _stamped(msg, draw(stamps))


def _forged_header(kind, width, height):
    if kind == 'png':
        return (b'\x89PNG\r\n\x1a\n' + struct.pack('>I', 13) + b'IHDR'
                + struct.pack('>IIBBBBB', width, height, 8, 2, 0, 0, 0) + b'\x00' * 8)
    if kind == 'bmp':
        return b'BM' + b'\x00' * 16 + struct.pack('<ii', width, -height) + b'\x00' * 40
    return (b'\xff\xd8\xff\xc0\x00\x11\x08' + struct.pack('>HH', height & 0xFFFF, width & 0xFFFF)
            + b'\x03\x01\x22\x00\x02\x11\x01\x03\x11\x01\xff\xd9')


@st.composite
def compressed_images(draw):
    kind = draw(st.sampled_from(['valid', 'mutated', 'truncated', 'random', 'forged']))
    if kind == 'forged':
        data = _forged_header(draw(st.sampled_from(['png', 'bmp', 'jpeg'])),
                              draw(st.integers(0, 70000)), draw(st.integers(0, 70000)))
    elif kind == 'random':
        data = np.random.default_rng(draw(st.integers(0, 2 ** 32))).bytes(
            draw(st.integers(0, 3000)))
    else:
        height, width = draw(st.integers(1, 48)), draw(st.integers(1, 48))
        ext = draw(st.sampled_from(['.jpg', '.png', '.bmp', '.webp', '.ppm', '.tiff']))
        pixels = np.random.default_rng(draw(st.integers(0, 2 ** 32))).integers(
            0, 256, (height, width, 3), dtype=np.uint8)
        data = bytearray(cv2.imencode(ext, pixels)[1].tobytes())
        if kind == 'mutated':
            for _ in range(draw(st.integers(1, 8))):
                data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        elif kind == 'truncated':
            data = data[:draw(st.integers(0, len(data)))]
        data = bytes(data)
    fmt = draw(st.one_of(st.sampled_from(['jpeg', 'png', 'rgb8; jpeg compressed bgr8',
                                          '16UC1; compressedDepth png', '']),
                         st.text(max_size=10)))
    return _stamped(CompressedImage(format=fmt, data=data), draw(stamps))


@st.composite
def camera_infos(draw):
    base = [300.0, 0.0, 160.0, 0.0, 300.0, 120.0, 0.0, 0.0, 1.0]
    if draw(st.booleans()):
        k = [float(v) for v in draw(st.lists(st.floats(), min_size=9, max_size=9))]
    else:
        k = list(base)
        for _ in range(draw(st.integers(1, 3))):
            k[draw(st.integers(0, 8))] = draw(st.one_of(
                st.floats(), st.sampled_from([1e308, -1e308, 0.0, 1e-320, 1e6, 1e7])))
    model = draw(st.one_of(st.sampled_from(['plumb_bob', 'rational_polynomial', 'equidistant',
                                            '']), st.text(max_size=10)))
    d = draw(st.lists(st.one_of(st.floats(-1.0, 1.0), st.floats()), max_size=14))
    msg = CameraInfo(width=draw(big_or_small), height=draw(big_or_small),
                     distortion_model=model)
    msg.k, msg.d = k, [float(v) for v in d]
    return _stamped(msg, draw(stamps))


rois = st.builds(RegionOfInterest, x_offset=big_or_small, y_offset=big_or_small,
                 width=st.one_of(st.integers(0, 400), st.integers(0, U32)),
                 height=st.one_of(st.integers(0, 300), st.integers(0, U32)),
                 do_rectify=st.booleans())


@st.composite
def polygons(draw):
    coordinate = st.one_of(st.floats(-50.0, 400.0, width=32), floats32)
    points = draw(st.lists(st.builds(Point32, x=coordinate, y=coordinate, z=floats32),
                           max_size=8))
    msg = PolygonStamped()
    msg.polygon.points = points
    return _stamped(msg, draw(stamps))


# -- properties ------------------------------------------------------------------------------
@FUZZ
@given(msg=images())
def test_any_image_message_is_handled_and_the_next_frame_answered(raw_node, msg):
    _check(raw_node, raw_node.node._image_sub.callback, msg)


@FUZZ
@given(msg=compressed_images())
def test_any_compressed_image_is_handled_and_the_next_frame_answered(compressed_node, msg):
    _check(compressed_node, compressed_node.node._image_sub.callback, msg)


@FUZZ
@given(msg=camera_infos())
def test_any_camera_info_is_handled_and_the_next_frame_answered(raw_node, msg):
    _check(raw_node, raw_node.node._info_sub.callback, msg)
    camera = raw_node.node._camera
    if camera is not None:  # whatever was accepted gives finite positions
        assert all(np.isfinite([camera.fx, camera.fy, camera.cx, camera.cy]))


@FUZZ
@given(msg=rois)
def test_any_init_roi_is_handled_and_the_next_frame_answered(raw_node, msg):
    _check(raw_node, raw_node.node._roi_sub.callback, msg)


@FUZZ
@given(msg=polygons())
def test_any_init_box_is_handled_and_the_next_frame_answered(raw_node, msg):
    _check(raw_node, raw_node.node._box_sub.callback, msg)


@FUZZ
@given(sequence=st.lists(st.one_of(images().map(lambda m: ('image', m)),
                                   camera_infos().map(lambda m: ('info', m)),
                                   rois.map(lambda m: ('roi', m)),
                                   polygons().map(lambda m: ('box', m))),
                         min_size=1, max_size=6))
def test_any_sequence_of_messages_keeps_the_node_answering(raw_node, sequence):
    callbacks = {'image': raw_node.node._image_sub.callback,
                 'info': raw_node.node._info_sub.callback,
                 'roi': raw_node.node._roi_sub.callback, 'box': raw_node.node._box_sub.callback}
    internal = raw_node.node.rejected['internal']
    for kind, msg in sequence:
        callbacks[kind](msg)
    assert raw_node.valid_frame_is_answered()
    assert raw_node.node.rejected['internal'] == internal, raw_node.node.last_warning
