"""ROS messages to numpy and back: the one place where the node touches pixel and box data.

Images become ``(H, W, 3)`` uint8 BGR arrays (OpenCV order, what :mod:`siamsa_core` takes);
boxes are ``(x, y, w, h)`` in image px (top-left corner and size, continuous coordinates, pixel
``(0, 0)`` covers ``0 .. 1``). Every check is explicit and raises :class:`MessageError` with a
message that says what was wrong, so the node can log it and skip the message.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import cv2
import numpy as np

from siamsa_core.errors import InvalidInputError


class MessageError(InvalidInputError):
    """A ROS message cannot be used (bad encoding, sizes, data length, values)."""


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


def _as_bytes_view(data) -> np.ndarray:
    """A zero-copy uint8 view of a message's ``data`` (bytes, array.array or numpy array)."""
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except (TypeError, ValueError, BufferError):
        return np.asarray(data, dtype=np.uint8).reshape(-1)


def image_to_bgr(msg) -> np.ndarray:
    """Convert a ``sensor_msgs/Image`` to an ``(H, W, 3)`` uint8 BGR array.

    Honours ``step`` (row padding) and ``is_bigendian`` (16-bit encodings, scaled to 8 bits by
    keeping the high byte). Returns a view of the message's buffer when no conversion is needed
    (``bgr8`` / ``8UC3``), else a new array.

    Raises:
        MessageError: unsupported encoding, zero size, ``step`` smaller than a row, ``data``
            shorter than ``step * height``.
    """
    encoding = str(msg.encoding)
    if encoding not in _ENCODINGS:
        raise MessageError(f'unsupported image encoding {encoding!r}; supported: '
                           f'{", ".join(SUPPORTED_ENCODINGS)}')
    channels, depth, conversion = _ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height == 0 or width == 0:
        raise MessageError(f'image is empty: {width}x{height}')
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
        return pixels if pixels.flags.c_contiguous else np.ascontiguousarray(pixels)
    return cv2.cvtColor(np.ascontiguousarray(pixels), conversion)


def compressed_to_bgr(msg) -> np.ndarray:
    """Decode a ``sensor_msgs/CompressedImage`` (JPEG, PNG, ...) to ``(H, W, 3)`` uint8 BGR.

    ``cv2.imdecode`` gives exactly the pixels that ``cv2.imread`` gives for the same file.

    Raises:
        MessageError: empty data, ``compressedDepth`` format, or bytes OpenCV cannot decode.
    """
    fmt = str(msg.format)
    if 'compressedDepth' in fmt:
        raise MessageError(f'compressed depth images are not supported (format {fmt!r})')
    data = _as_bytes_view(msg.data)
    if data.size == 0:
        raise MessageError('compressed image has no data')
    image = cv2.imdecode(data, cv2.IMREAD_COLOR)
    if image is None or image.size == 0:
        raise MessageError(f'cannot decode compressed image ({data.size} bytes, format '
                           f'{fmt!r})')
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


def roi_to_box_xywh(roi) -> Tuple[float, float, float, float]:
    """``sensor_msgs/RegionOfInterest`` to ``(x, y, w, h)`` px (a zero-size ROI is an error)."""
    return _check_box((roi.x_offset, roi.y_offset, roi.width, roi.height), 'init ROI')


def polygon_to_box_xywh(points) -> Tuple[float, float, float, float]:
    """Axis-aligned ``(x, y, w, h)`` px around the points of a ``geometry_msgs/Polygon``."""
    if len(points) < 2:
        raise MessageError(f'init polygon needs at least 2 points, got {len(points)}')
    xs = [float(p.x) for p in points]
    ys = [float(p.y) for p in points]
    if not all(math.isfinite(v) for v in xs + ys):
        raise MessageError(f'init polygon has non-finite points: {list(zip(xs, ys))}')
    return _check_box((min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys)), 'init polygon')


def box_corners_xy(box_xywh: Sequence[float]) -> Tuple[Tuple[float, float], ...]:
    """The 4 corners of a box, clockwise from the top-left: ``(x, y), (x+w, y), ...`` px."""
    x, y, w, h = (float(v) for v in box_xywh)
    return (x, y), (x + w, y), (x + w, y + h), (x, y + h)


def stamp_to_ns(stamp) -> int:
    """``builtin_interfaces/Time`` to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def check_image_size(image_bgr: np.ndarray, box_xywh: Sequence[float]) -> None:
    """Raise :class:`MessageError` when a box lies entirely outside the image."""
    height, width = image_bgr.shape[:2]
    x, y, w, h = box_xywh
    if x >= width or y >= height or x + w <= 0 or y + h <= 0:
        raise MessageError(f'init box {tuple(box_xywh)} lies entirely outside the '
                           f'{width}x{height} image')
