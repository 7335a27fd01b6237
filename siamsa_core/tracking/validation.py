"""Input checks at the package boundary (explicit checks, never ``assert``)."""

from __future__ import annotations

import math
from typing import Tuple

import numpy as np

from siamsa_core.errors import InvalidInputError

# The largest box accepted, relative to the image: width <= MAX_BOX_TO_IMAGE * image width and
# height <= MAX_BOX_TO_IMAGE * image height. A target that fills the view may overhang the image a
# little; a box many times the image is a wrong unit or a corrupt message.
MAX_BOX_TO_IMAGE = 4.0


def check_image_bgr(image: object, name: str = 'image') -> np.ndarray:
    """Check that ``image`` is a non-empty ``(H, W, 3)`` uint8 BGR array and return it."""
    if not isinstance(image, np.ndarray):
        raise InvalidInputError(f'{name} must be a numpy array, got {type(image).__name__}')
    if image.dtype != np.uint8:
        raise InvalidInputError(f'{name} must have dtype uint8, got {image.dtype}')
    if image.ndim != 3 or image.shape[2] != 3:
        raise InvalidInputError(f'{name} must have shape (H, W, 3) (BGR), got {image.shape}')
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise InvalidInputError(f'{name} is empty: shape {image.shape}')
    return image


def check_box_xywh(box: object, image_shape: Tuple[int, ...],
                   name: str = 'box') -> Tuple[float, float, float, float]:
    """Check a ``(x, y, w, h)`` box (top-left corner and size, px) against an image.

    The box must hold four finite numbers, have positive width and height, be at most
    :data:`MAX_BOX_TO_IMAGE` times the image in each dimension and overlap the image with a
    positive area. Returns the box as four Python floats.
    """
    try:
        values = np.asarray(box, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(f'{name} must be 4 numbers (x, y, w, h), got {box!r}') from None
    if values.size != 4:
        raise InvalidInputError(f'{name} must be 4 numbers (x, y, w, h), got {values.size}')
    x, y, w, h = (float(v) for v in values)
    if not all(math.isfinite(v) for v in (x, y, w, h)):
        raise InvalidInputError(f'{name} must be finite, got {(x, y, w, h)}')
    if w <= 0 or h <= 0:
        raise InvalidInputError(f'{name} must have positive width and height, got w={w}, h={h}')
    height, width = image_shape[:2]
    if w > MAX_BOX_TO_IMAGE * width or h > MAX_BOX_TO_IMAGE * height:
        raise InvalidInputError(
            f'{name} {(x, y, w, h)} is larger than {MAX_BOX_TO_IMAGE:g} times the {width}x'
            f'{height} image')
    if x >= width or y >= height or x + w <= 0 or y + h <= 0:
        raise InvalidInputError(
            f'{name} {(x, y, w, h)} lies entirely outside the {width}x{height} image')
    return x, y, w, h
