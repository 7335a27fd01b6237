"""ROS messages to numpy and back: the one place where the node touches pixel and box data.

Images become ``(H, W, 3)`` uint8 BGR arrays (OpenCV order, what :mod:`siamsa_core` takes);
boxes are ``(x, y, w, h)`` in image px (top-left corner and size, continuous coordinates, pixel
``(0, 0)`` covers ``0 .. 1``). Every check is explicit and raises :class:`MessageError` with a
message that says what was wrong, so the node can log it and skip the message; an image larger
than the pixel cap (:data:`DEFAULT_MAX_IMAGE_PIXELS`, the node's ``max_image_pixels``) raises
:class:`ImageTooLargeError` before any pixel buffer is allocated (for compressed images: from
the JPEG / PNG / BMP / WebP / PNM header, before decoding; other formats after decoding).
"""

from __future__ import annotations

import math
import struct
from typing import TYPE_CHECKING, Optional, Sequence, Tuple

import cv2
import numpy as np

from siamsa_core.errors import InvalidInputError

if TYPE_CHECKING:  # message classes for the annotations only: no ROS import at run time
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Point32
    from sensor_msgs.msg import CompressedImage, Image, RegionOfInterest
    from std_msgs.msg import Header
    from visualization_msgs.msg import ImageMarker


class MessageError(InvalidInputError):
    """A ROS message cannot be used (bad encoding, sizes, data length, values)."""


class ImageTooLargeError(MessageError):
    """An image (raw, or compressed once decoded) has more pixels than the node accepts."""


# The largest image accepted by default: 4096 x 4096 px (48 MiB as BGR), above 4K UHD.
DEFAULT_MAX_IMAGE_PIXELS = 4096 * 4096


# encoding -> (channels, bytes per channel, cv2 conversion to BGR or None when already BGR)
_ENCODINGS = {
    'bgr8': (3, 1, None),
    '8UC3': (3, 1, None),
    'rgb8': (3, 1, cv2.COLOR_RGB2BGR),
    'bgra8': (4, 1, cv2.COLOR_BGRA2BGR),
    '8UC4': (4, 1, cv2.COLOR_BGRA2BGR),
    'rgba8': (4, 1, cv2.COLOR_RGBA2BGR),
    'mono8': (1, 1, cv2.COLOR_GRAY2BGR),
    '8UC1': (1, 1, cv2.COLOR_GRAY2BGR),
    'mono16': (1, 2, cv2.COLOR_GRAY2BGR),
    '16UC1': (1, 2, cv2.COLOR_GRAY2BGR),
    # ROS names the Bayer pattern from the top-left pixel, OpenCV from the second row: the same
    # mapping as cv_bridge.
    'bayer_rggb8': (1, 1, cv2.COLOR_BayerBG2BGR),
    'bayer_bggr8': (1, 1, cv2.COLOR_BayerRG2BGR),
    'bayer_gbrg8': (1, 1, cv2.COLOR_BayerGR2BGR),
    'bayer_grbg8': (1, 1, cv2.COLOR_BayerGB2BGR),
    'yuv422': (2, 1, cv2.COLOR_YUV2BGR_UYVY),
    'uyvy': (2, 1, cv2.COLOR_YUV2BGR_UYVY),
    'yuv422_yuy2': (2, 1, cv2.COLOR_YUV2BGR_YUY2),
    'yuyv': (2, 1, cv2.COLOR_YUV2BGR_YUY2),
}
SUPPORTED_ENCODINGS = tuple(sorted(_ENCODINGS))
# YUV 4:2:2 packs two pixels in one (U, Y, V, Y) group: the width must be even.
_PAIRED_ENCODINGS = frozenset({'yuv422', 'uyvy', 'yuv422_yuy2', 'yuyv'})


def check_pixel_count(width: int, height: int, max_pixels: int, what: str = 'image') -> None:
    """Raise :class:`ImageTooLargeError` when ``width * height`` exceeds ``max_pixels``."""
    if width * height > max_pixels:
        raise ImageTooLargeError(f'{what} of {width}x{height} px ({width * height} px) exceeds '
                                 f'the cap of {max_pixels} px (max_image_pixels)')


def _as_bytes_view(data) -> np.ndarray:
    """A zero-copy uint8 view of a message's ``data`` (bytes, array.array or numpy array)."""
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except (TypeError, ValueError, BufferError):
        return np.asarray(data, dtype=np.uint8).reshape(-1)


def image_to_bgr(msg: Image, max_pixels: int = DEFAULT_MAX_IMAGE_PIXELS) -> np.ndarray:
    """Convert a ``sensor_msgs/Image`` to an ``(H, W, 3)`` uint8 BGR array.

    Honours ``step`` (row padding) and ``is_bigendian`` (16-bit encodings, scaled to 8 bits by
    keeping the high byte). Returns a view of the message's buffer when no conversion is needed
    (``bgr8`` / ``8UC3``) and ``data`` holds exactly the image, else a new array (so the result
    never keeps more memory alive than its own pixels).

    Raises:
        ImageTooLargeError: more than ``max_pixels`` pixels.
        MessageError: unsupported encoding, zero size, odd width for YUV 4:2:2, ``step``
            smaller than a row, ``data`` shorter than ``step * height``.
    """
    encoding = str(msg.encoding)
    if encoding not in _ENCODINGS:
        raise MessageError(f'unsupported image encoding {encoding!r}; supported: '
                           f'{", ".join(SUPPORTED_ENCODINGS)}')
    channels, depth, conversion = _ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height == 0 or width == 0:
        raise MessageError(f'image is empty: {width}x{height}')
    check_pixel_count(width, height, max_pixels)
    if encoding in _PAIRED_ENCODINGS and width % 2:
        raise MessageError(f'{encoding} needs an even width (two pixels share U and V), got '
                           f'{width}')
    row_bytes = width * channels * depth
    if step < row_bytes:
        raise MessageError(f'step {step} is smaller than a {encoding} row of width {width} '
                           f'({row_bytes} bytes)')
    data = _as_bytes_view(msg.data)
    needed = step * (height - 1) + row_bytes
    if data.size < needed:
        raise MessageError(f'image data is truncated: {data.size} bytes for a {width}x{height} '
                           f'{encoding} image with step {step} (needs {step * height})')
    rows = np.lib.stride_tricks.as_strided(data, shape=(height, row_bytes), strides=(step, 1))
    if depth == 2:
        dtype = np.dtype('>u2' if msg.is_bigendian else '<u2')
        pixels = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
        pixels = (pixels >> 8).astype(np.uint8)
    else:
        pixels = rows.reshape(height, width, channels) if channels > 1 else rows
    if conversion is None:
        if pixels.flags.c_contiguous and data.size == needed:
            return pixels
        return pixels.copy()  # C order, only the image's own pixels
    try:
        return cv2.cvtColor(np.ascontiguousarray(pixels), conversion)
    except cv2.error as exc:  # a size the conversion does not support
        reason = str(exc).strip().splitlines()[-1]
        raise MessageError(f'cannot convert a {width}x{height} {encoding} image: '
                           f'{reason}') from None


def _jpeg_size(data: bytes) -> Optional[Tuple[int, int]]:
    """``(width, height)`` from a JPEG's SOF segment, None if not found before the scan."""
    index = 2
    while index + 4 <= len(data):
        if data[index] != 0xFF:
            return None
        marker = data[index + 1]
        if marker == 0xFF:  # fill byte
            index += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # standalone markers
            index += 2
            continue
        if marker == 0xDA:  # start of scan: no frame header before it
            return None
        (length,) = struct.unpack('>H', data[index + 2:index + 4])
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if index + 9 > len(data):
                return None
            height, width = struct.unpack('>HH', data[index + 5:index + 9])
            return (width, height) if height else None  # height 0: defined later (DNL)
        index += 2 + length
    return None


def _webp_size(data: bytes) -> Optional[Tuple[int, int]]:
    chunk = data[12:16]
    if chunk == b'VP8X' and len(data) >= 30:
        return (int.from_bytes(data[24:27], 'little') + 1,
                int.from_bytes(data[27:30], 'little') + 1)
    if chunk == b'VP8L' and len(data) >= 25:
        bits = int.from_bytes(data[21:25], 'little')
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b'VP8 ' and len(data) >= 30:
        width, height = struct.unpack('<HH', data[26:30])
        return width & 0x3FFF, height & 0x3FFF
    return None


def _pnm_size(data: bytes) -> Optional[Tuple[int, int]]:
    """``(width, height)`` from a PNM header (``P1`` .. ``P6``, ``#`` comments), linear time."""
    numbers, index, limit = [], 2, min(len(data), 256)
    while index < limit and len(numbers) < 2:
        char = data[index:index + 1]
        if char == b'#':
            end = data.find(b'\n', index, limit)
            index = limit if end < 0 else end + 1
        elif char.isspace():
            index += 1
        elif char.isdigit():
            start = index
            while index < limit and data[index:index + 1].isdigit():
                index += 1
            numbers.append(int(data[start:index]))
        else:
            return None
    return (numbers[0], numbers[1]) if len(numbers) == 2 else None


# Bytes of a compressed image searched for the size in its header (JPEG's SOF may follow EXIF).
HEADER_BYTES = 1 << 18


def compressed_image_size(data: bytes) -> Optional[Tuple[int, int]]:
    """``(width, height)`` px read from the header of JPEG, PNG, BMP, WebP or PNM bytes.

    Returns None for other formats or a header that does not give the size (the caller then
    checks the size after decoding).
    """
    if data[:2] == b'\xff\xd8':
        return _jpeg_size(data)
    if data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) >= 24 and data[12:16] == b'IHDR':
        return struct.unpack('>II', data[16:24])
    if data[:2] == b'BM' and len(data) >= 26:
        width, height = struct.unpack('<ii', data[18:26])
        return abs(width), abs(height)
    if data[:4] == b'RIFF' and data[8:12] == b'WEBP':
        return _webp_size(data)
    if data[:1] == b'P' and data[1:2] in b'123456' and len(data) > 2:
        return _pnm_size(data)
    return None


def compressed_msg_size(msg: CompressedImage) -> Optional[Tuple[int, int]]:
    """Return ``(width, height)`` px of a ``sensor_msgs/CompressedImage`` from its header.

    Reads the first 256 kB, decodes nothing; None where the header does not give the size.
    """
    return compressed_image_size(_as_bytes_view(msg.data)[:HEADER_BYTES].tobytes())


def compressed_to_bgr(msg: CompressedImage, max_pixels: int = DEFAULT_MAX_IMAGE_PIXELS
                      ) -> np.ndarray:
    """Decode a ``sensor_msgs/CompressedImage`` (JPEG, PNG, ...) to ``(H, W, 3)`` uint8 BGR.

    ``cv2.imdecode`` gives exactly the pixels that ``cv2.imread`` gives for the same file. The
    pixel count is checked from the header before decoding where the format allows
    (:func:`compressed_image_size`), and always after decoding.

    Raises:
        ImageTooLargeError: more than ``max_pixels`` pixels.
        MessageError: empty data, ``compressedDepth`` format, or bytes OpenCV cannot decode.
    """
    fmt = str(msg.format)
    if 'compressedDepth' in fmt:
        raise MessageError(f'compressed depth images are not supported (format {fmt!r})')
    data = _as_bytes_view(msg.data)
    if data.size == 0:
        raise MessageError('compressed image has no data')
    size = compressed_image_size(data[:HEADER_BYTES].tobytes())
    if size is not None:
        check_pixel_count(size[0], size[1], max_pixels, 'compressed image (header)')
    try:
        image = cv2.imdecode(data, cv2.IMREAD_COLOR)
    except cv2.error as exc:
        reason = str(exc).strip().splitlines()[-1]
        raise MessageError(f'cannot decode compressed image ({data.size} bytes, format '
                           f'{fmt!r}): {reason}') from None
    if image is None or image.size == 0:
        raise MessageError(f'cannot decode compressed image ({data.size} bytes, format '
                           f'{fmt!r})')
    check_pixel_count(image.shape[1], image.shape[0], max_pixels, 'decoded compressed image')
    return image


def bgr_to_image_fields(image_bgr: np.ndarray) -> dict:
    """Fields of a ``bgr8`` ``sensor_msgs/Image`` for an ``(H, W, 3)`` uint8 array."""
    height, width = image_bgr.shape[:2]
    return {'height': height, 'width': width, 'encoding': 'bgr8', 'is_bigendian': 0,
            'step': width * 3, 'data': np.ascontiguousarray(image_bgr).reshape(-1)}


def _check_box(box_xywh: Sequence[float], what: str) -> Tuple[float, float, float, float]:
    x, y, w, h = (float(v) for v in box_xywh)
    if not all(math.isfinite(v) for v in (x, y, w, h)):
        raise MessageError(f'{what} is not finite: {(x, y, w, h)}')
    if w <= 0 or h <= 0:
        raise MessageError(f'{what} has no area: w={w}, h={h}')
    return x, y, w, h


def roi_to_box_xywh(roi: RegionOfInterest) -> Tuple[float, float, float, float]:
    """``sensor_msgs/RegionOfInterest`` to ``(x, y, w, h)`` px (a zero-size ROI is an error)."""
    return _check_box((roi.x_offset, roi.y_offset, roi.width, roi.height), 'init ROI')


def polygon_bounds_xywh(points: Sequence[Point32]) -> Tuple[float, float, float, float]:
    """Axis-aligned ``(x, y, w, h)`` px around polygon points.

    NaN x 4 when there are none or one is not finite (a "no target" box, as the ground truth
    of a bag writes it).
    """
    xs = [float(p.x) for p in points]
    ys = [float(p.y) for p in points]
    if not xs or not all(math.isfinite(v) for v in xs + ys):
        return (math.nan,) * 4
    return min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys)


def polygon_to_box_xywh(points: Sequence[Point32]) -> Tuple[float, float, float, float]:
    """Axis-aligned ``(x, y, w, h)`` px around the points of a ``geometry_msgs/Polygon``."""
    if len(points) < 2:
        raise MessageError(f'init polygon needs at least 2 points, got {len(points)}')
    box = polygon_bounds_xywh(points)
    if not all(math.isfinite(v) for v in box):
        xs, ys = [float(p.x) for p in points], [float(p.y) for p in points]
        raise MessageError(f'init polygon has non-finite points: {list(zip(xs, ys))}')
    return _check_box(box, 'init polygon')


def box_corners_xy(box_xywh: Sequence[float]) -> Tuple[Tuple[float, float], ...]:
    """The 4 corners of a box, clockwise from the top-left: ``(x, y), (x+w, y), ...`` px."""
    x, y, w, h = (float(v) for v in box_xywh)
    return (x, y), (x + w, y), (x + w, y + h), (x, y + h)


def box_marker(header: Header, box_xywh: Sequence[float]) -> ImageMarker:
    """``visualization_msgs/ImageMarker``: the box as a green 2 px polygon, on ``header``."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import ImageMarker

    marker = ImageMarker(header=header, ns='siamsa', id=0, type=ImageMarker.POLYGON,
                         action=ImageMarker.ADD, scale=2.0,
                         outline_color=ColorRGBA(r=0.0, g=1.0, b=0.0, a=1.0))
    marker.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in box_corners_xy(box_xywh)]
    return marker


def stamp_to_ns(stamp: Time) -> int:
    """``builtin_interfaces/Time`` to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def check_image_size(image_bgr: np.ndarray, box_xywh: Sequence[float]) -> None:
    """Raise :class:`MessageError` when a box lies entirely outside the image."""
    height, width = image_bgr.shape[:2]
    x, y, w, h = box_xywh
    if x >= width or y >= height or x + w <= 0 or y + h <= 0:
        raise MessageError(f'init box {tuple(box_xywh)} lies entirely outside the '
                           f'{width}x{height} image')
