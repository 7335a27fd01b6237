"""Message <-> numpy conversions: every supported encoding, row padding, and every bad case."""

import cv2
import numpy as np
import pytest
from geometry_msgs.msg import Point32
from sensor_msgs.msg import CompressedImage, Image

from siamsa_ros.conversions import (MessageError, SUPPORTED_ENCODINGS, compressed_to_bgr,
                                    image_to_bgr, polygon_to_box_xywh, roi_to_box_xywh)
from test.siamsa_ros.rostest_utils import make_roi


def _bgr(height=5, width=7):
    return np.random.default_rng(1).integers(0, 256, (height, width, 3), dtype=np.uint8)


def _msg(pixels, encoding, pad=0, bigendian=0):
    height, width = pixels.shape[:2]
    row = pixels.reshape(height, -1).view(np.uint8).reshape(height, -1)
    padded = np.zeros((height, row.shape[1] + pad), np.uint8)
    padded[:, :row.shape[1]] = row
    return Image(height=height, width=width, encoding=encoding, step=padded.shape[1],
                 is_bigendian=bigendian, data=padded.tobytes())


@pytest.mark.parametrize('pad', [0, 3])
def test_bgr_rgb_mono_with_and_without_row_padding(pad):
    bgr = _bgr()
    np.testing.assert_array_equal(image_to_bgr(_msg(bgr, 'bgr8', pad)), bgr)
    np.testing.assert_array_equal(image_to_bgr(_msg(bgr[..., ::-1].copy(), 'rgb8', pad)), bgr)
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    np.testing.assert_array_equal(image_to_bgr(_msg(gray, 'mono8', pad)),
                                  np.repeat(gray[..., None], 3, axis=2))
    rgba = np.dstack([bgr[..., ::-1], np.full(bgr.shape[:2], 9, np.uint8)])
    np.testing.assert_array_equal(image_to_bgr(_msg(rgba, 'rgba8', pad)), bgr)
    bgra = np.dstack([bgr, np.full(bgr.shape[:2], 9, np.uint8)])
    np.testing.assert_array_equal(image_to_bgr(_msg(bgra, 'bgra8', pad)), bgr)


def test_bgr8_without_padding_is_a_zero_copy_view():
    bgr = _bgr()
    msg = _msg(bgr, 'bgr8')
    out = image_to_bgr(msg)
    assert not out.flags.owndata


@pytest.mark.parametrize('bigendian', [0, 1])
def test_mono16_keeps_the_high_byte_in_either_byte_order(bigendian):
    values = np.array([[0x1234, 0xff00, 0x00ff]], np.uint16)
    stored = values.astype('>u2' if bigendian else '<u2')
    out = image_to_bgr(_msg(stored, 'mono16', bigendian=bigendian))
    assert out.shape == (1, 3, 3) and out[0, :, 0].tolist() == [0x12, 0xff, 0x00]


def test_every_supported_encoding_converts():
    for encoding in SUPPORTED_ENCODINGS:
        channels = {'bgr8': 3, '8UC3': 3, 'rgb8': 3, 'bgra8': 4, '8UC4': 4, 'rgba8': 4,
                    'yuv422': 2, 'uyvy': 2, 'yuv422_yuy2': 2, 'yuyv': 2}.get(encoding, 1)
        depth = 2 if encoding in ('mono16', '16UC1') else 1
        msg = Image(height=4, width=6, encoding=encoding, step=6 * channels * depth,
                    data=bytes(4 * 6 * channels * depth))
        out = image_to_bgr(msg)
        assert out.shape == (4, 6, 3) and out.dtype == np.uint8, encoding


@pytest.mark.parametrize('changes,message', [
    ({'encoding': '32FC1'}, 'unsupported image encoding'),
    ({'step': 20}, 'step 20 is smaller than a bgr8 row of width 7'),
    ({'data': bytes(50)}, 'truncated'),
    ({'height': 0}, 'empty'),
    ({'width': 0}, 'empty'),
])
def test_bad_images_raise_clear_errors(changes, message):
    msg = _msg(_bgr(), 'bgr8')
    for key, value in changes.items():
        setattr(msg, key, value)
    with pytest.raises(MessageError, match=message):
        image_to_bgr(msg)


def test_compressed_gives_the_pixels_of_imread(val_dataset_root):
    import os

    folder = os.path.join(val_dataset_root, 'data_seq', 'VOT_ball1')
    path = os.path.join(folder, sorted(os.listdir(folder))[0])
    with open(path, 'rb') as handle:
        msg = CompressedImage(format='jpeg', data=handle.read())
    np.testing.assert_array_equal(compressed_to_bgr(msg), cv2.imread(path, cv2.IMREAD_COLOR))
    png = CompressedImage(format='png', data=cv2.imencode('.png', _bgr())[1].tobytes())
    np.testing.assert_array_equal(compressed_to_bgr(png), _bgr())


@pytest.mark.parametrize('msg,message', [
    (CompressedImage(format='jpeg', data=b''), 'no data'),
    (CompressedImage(format='jpeg', data=b'\xff\xd8\xff garbage'), 'cannot decode'),
    (CompressedImage(format='16UC1; compressedDepth png', data=b'x'), 'compressed depth'),
])
def test_bad_compressed_images(msg, message):
    with pytest.raises(MessageError, match=message):
        compressed_to_bgr(msg)


def test_init_boxes():
    assert roi_to_box_xywh(make_roi(3, 4, 5, 6)) == (3.0, 4.0, 5.0, 6.0)
    points = [Point32(x=10.5, y=2.0), Point32(x=30.0, y=2.0), Point32(x=30.0, y=12.25)]
    assert polygon_to_box_xywh(points) == (10.5, 2.0, 19.5, 10.25)
    with pytest.raises(MessageError, match='at least 2 points'):
        polygon_to_box_xywh(points[:1])
    with pytest.raises(MessageError, match='no area'):
        polygon_to_box_xywh([Point32(x=1.0, y=1.0), Point32(x=1.0, y=5.0)])
    with pytest.raises(MessageError, match='no area'):
        roi_to_box_xywh(make_roi(0, 0, 0, 0))


@pytest.mark.parametrize('encoding', ['yuv422', 'uyvy', 'yuv422_yuy2', 'yuyv'])
@pytest.mark.parametrize('width', [1, 3, 801])
def test_odd_width_yuv422_is_a_message_error(encoding, width):
    msg = Image(height=2, width=width, encoding=encoding, step=2 * width,
                data=b'\x80' * (4 * width))
    with pytest.raises(MessageError, match='needs an even width'):
        image_to_bgr(msg)


def test_raw_images_above_the_pixel_cap_are_rejected_before_reading_data():
    from siamsa_ros.conversions import ImageTooLargeError

    # data is absent: the size alone decides, nothing is allocated
    msg = Image(height=100000, width=100000, encoding='bgr8', step=300000)
    with pytest.raises(ImageTooLargeError, match='exceeds the cap of 16777216 px'):
        image_to_bgr(msg)
    small = _msg(_bgr(), 'bgr8')
    with pytest.raises(ImageTooLargeError, match='exceeds the cap of 34 px'):
        image_to_bgr(small, max_pixels=34)
    assert image_to_bgr(small, max_pixels=35).shape == (5, 7, 3)


def test_a_bgr8_view_never_keeps_a_larger_buffer_alive():
    bgr = _bgr()
    msg = _msg(bgr, 'bgr8')
    msg.data = msg.data.tobytes() + b'\x00' * 10_000 if hasattr(msg.data, 'tobytes') else (
        bytes(msg.data) + b'\x00' * 10_000)
    out = image_to_bgr(msg)
    np.testing.assert_array_equal(out, bgr)
    assert out.base is None or out.base.nbytes == out.nbytes


@pytest.mark.parametrize('ext', ['.jpg', '.png', '.bmp', '.webp', '.ppm'])
def test_compressed_sizes_are_read_from_the_header(ext):
    from siamsa_ros.conversions import ImageTooLargeError, compressed_image_size

    data = cv2.imencode(ext, _bgr(37, 53))[1].tobytes()
    assert compressed_image_size(data) == (53, 37)
    msg = CompressedImage(format=ext[1:], data=data)
    assert compressed_to_bgr(msg).shape == (37, 53, 3)
    with pytest.raises(ImageTooLargeError, match=r'compressed image \(header\) of 53x37'):
        compressed_to_bgr(msg, max_pixels=53 * 37 - 1)


def test_a_jpeg_header_claiming_a_huge_size_is_rejected_before_decoding():
    from siamsa_ros.conversions import ImageTooLargeError

    data = bytearray(cv2.imencode('.jpg', _bgr(8, 8))[1].tobytes())
    sof = data.index(b'\xff\xc0')
    data[sof + 5:sof + 9] = (60000).to_bytes(2, 'big') + (60000).to_bytes(2, 'big')
    with pytest.raises(ImageTooLargeError, match='60000x60000'):
        compressed_to_bgr(CompressedImage(format='jpeg', data=bytes(data)))


def test_undecodable_bytes_never_raise_a_raw_cv2_error():
    for data in (b'\xff\xd8\xff', b'\x89PNG\r\n\x1a\n' + b'\x00' * 30, b'BM' + b'\xff' * 60,
                 b'RIFF\x00\x00\x00\x00WEBPVP8 ' + b'\x00' * 20, b'P6\n1 1\n255\n'):
        with pytest.raises(MessageError):
            compressed_to_bgr(CompressedImage(format='jpeg', data=data))


def test_header_parsing_takes_linear_time_on_hostile_bytes():
    import time

    from siamsa_ros.conversions import compressed_image_size

    def cost_s(data):  # the fastest of five: a busy machine only ever adds time
        times = []
        for _ in range(5):
            start = time.perf_counter()
            compressed_image_size(data)
            times.append(time.perf_counter() - start)
        return min(times)

    # Linear: eight times the bytes cost about eight times as much (quadratic: 64 times).
    for pattern in (lambda n: b'P6' + b'#' * n + b'x', lambda n: b'P6' + b' #' * (n // 2),
                    lambda n: b'\xff\xd8' + b'\xff' * n):
        small, large = cost_s(pattern(4000)), cost_s(pattern(32000))
        assert large <= 24 * small, (pattern(8)[:8], small, large)
    assert compressed_image_size(b'P6\n# c\n 12 # x\n 7\n255\n') == (12, 7)


def test_a_compressed_messages_size_comes_from_its_header_without_decoding():
    from siamsa_ros.conversions import compressed_msg_size

    image = np.zeros((37, 53, 3), np.uint8)
    jpeg = CompressedImage(format='jpeg', data=cv2.imencode('.jpg', image)[1].tobytes())
    assert compressed_msg_size(jpeg) == (53, 37)
    assert compressed_msg_size(CompressedImage(format='jpeg', data=b'garbage')) is None
