"""Square crops around the target, as the release computes them (spec section 7, ``subwindow``)."""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import cv2
import numpy as np

# The largest padded canvas built the release's way (pad, slice, resize), px: 1024 x 1024 (3 MiB
# as uint8 BGR). Larger crops that overhang the image (a target of more than about 250 px at a
# border, or a box larger than the image) are resampled straight from the image instead, so a
# crop never costs more than this, whatever the box.
MAX_CANVAS_PX = 1024 * 1024


def crop_window_px(center_xy: Sequence[float], crop_size: float
                   ) -> Tuple[float, float, float, float]:
    """Return the inclusive pixel window ``(xmin, ymin, xmax, ymax)`` of a crop.

    ``c = (crop_size + 1) / 2``, ``xmin = floor(cx - c + 0.5)``, ``xmax = xmin + crop_size - 1``.
    """
    half = (crop_size + 1) / 2
    xmin = math.floor(center_xy[0] - half + 0.5)
    ymin = math.floor(center_xy[1] - half + 0.5)
    return xmin, ymin, xmin + crop_size - 1, ymin + crop_size - 1


# How a backend takes its crops (``InferenceBackend.crop_format``): the network's own input
# ``(1, 3, S, S)`` float32 (torch, ONNX Runtime), or ``(1, S, S, 3)`` uint8, the crop's pixels as
# they are, for a runtime that converts inside its compiled graph (OpenVINO): no transpose or
# float copy in numpy, and the same values.
CROP_NCHW_FLOAT32 = 'nchw_float32'
CROP_NHWC_UINT8 = 'nhwc_uint8'
CROP_FORMATS = (CROP_NCHW_FLOAT32, CROP_NHWC_UINT8)


def to_network_input(patch_bgr: np.ndarray) -> np.ndarray:
    """``(S, S, 3)`` uint8 BGR patch -> ``(1, 3, S, S)`` float32, values 0..255."""
    return np.ascontiguousarray(patch_bgr.transpose(2, 0, 1)[np.newaxis], dtype=np.float32)


def crop_in_format(image_bgr: np.ndarray, center_xy: Sequence[float], out_size: int,
                   crop_size: float, pad_color_bgr: np.ndarray,
                   crop_format: str = CROP_NCHW_FLOAT32,
                   max_canvas_px: int = MAX_CANVAS_PX,
                   context_dim: float = 0.0, box_wh_out: Sequence[float] = (0.0, 0.0),
                   gain: float = 1.0) -> np.ndarray:
    """The crop of :func:`crop_patch_bgr` in ``crop_format``, one of :data:`CROP_FORMATS`.

    With ``gain != 1`` the crop's pixels (the pad colour's too) are multiplied by it and
    clipped to 0..255 (uint8, truncated) first: the crop of the image in another light. With
    ``context_dim > 0`` the pixels outside a ``box_wh_out`` (output px) box at the crop centre
    are dimmed then (:func:`dim_outside_box`). Returns ``(1, 3, S, S)`` float32 (the
    network's input, the default) or ``(1, S, S, 3)`` uint8 (contiguous): the same values.
    """
    if crop_format not in CROP_FORMATS:
        raise ValueError(f'crop_format must be one of {CROP_FORMATS}, got {crop_format!r}')
    patch = crop_patch_bgr(image_bgr, center_xy, out_size, crop_size, pad_color_bgr,
                           max_canvas_px)
    if gain != 1.0:
        if not (math.isfinite(gain) and gain > 0):
            raise ValueError(f'gain must be positive and finite, got {gain}')
        patch = np.clip(patch.astype(np.float32) * np.float32(gain), 0, 255).astype(np.uint8)
    if context_dim > 0:
        patch = dim_outside_box(patch, (0.0, 0.0, box_wh_out[0], box_wh_out[1]), context_dim)
    if crop_format == CROP_NHWC_UINT8:
        return np.ascontiguousarray(patch[np.newaxis])
    return to_network_input(patch)


def dim_outside_box(patch_bgr: np.ndarray, box_cxcywh: Sequence[float],
                    amount: float) -> np.ndarray:
    """A copy of the ``(S, S, 3)`` uint8 patch whose pixels outside the box are moved
    ``amount`` (0..1) of the way to the patch's mean colour (``ModelConfig.
    template_context_dim``: the template then shows which part of its crop is the target).

    ``box_cxcywh`` is the box's centre relative to the patch centre ``((S - 1) / 2, (S - 1) /
    2)`` and its size, patch px (the frame of :func:`siamsa_core.training.pairs.crop_around`'s
    target); a pixel is inside when its centre is within half the box's size of the box's
    centre. Rounded to the nearest integer, so training crops and the tracker's agree.
    """
    size = patch_bgr.shape[0]
    cx, cy, w, h = (float(v) for v in box_cxcywh)
    offsets = np.arange(size) - (size - 1) / 2
    inside = ((np.abs(offsets - cy) <= h / 2)[:, None]
              & (np.abs(offsets - cx) <= w / 2)[None, :])
    mean = patch_bgr.reshape(-1, 3).mean(axis=0)
    out = patch_bgr.astype(np.float32)
    out[~inside] += np.float32(amount) * (mean.astype(np.float32) - out[~inside])
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def crop_patch_bgr(image_bgr: np.ndarray, center_xy: Sequence[float], out_size: int,
                   crop_size: float, pad_color_bgr: np.ndarray,
                   max_canvas_px: int = MAX_CANVAS_PX) -> np.ndarray:
    """Crop a ``crop_size`` square centred on ``center_xy`` and resize it to ``out_size``.

    Pixels outside the image take ``pad_color_bgr`` written into a uint8 canvas (so a fractional
    mean is truncated, as in the release). Only the crop-sized canvas is allocated, not the whole
    padded image; the pixels are the same. A crop that overhangs the image with a canvas of more
    than ``max_canvas_px`` pixels is instead resampled from the image with the same bilinear
    pixel-centre mapping (:func:`cv2.warpAffine`, pad colour as the border), so its cost and
    memory do not grow with ``crop_size``; its pixels then differ from the release's by
    interpolation rounding only.

    Args:
        image_bgr: ``(H, W, 3)`` uint8 image.
        center_xy: crop centre ``(cx, cy)`` in image px.
        out_size: side of the returned crop, px.
        crop_size: side of the crop in image px (an integer value; may exceed the image).
        pad_color_bgr: ``(3,)`` fill colour, BGR.
        max_canvas_px: largest canvas built the release's way, px.

    Returns:
        ``(out_size, out_size, 3)`` uint8 crop, BGR (a view of the image where no resize or
        padding was needed).
    """
    height, width = image_bgr.shape[:2]
    xmin, ymin, xmax, ymax = crop_window_px(center_xy, crop_size)
    xmin, ymin, xmax, ymax = int(xmin), int(ymin), int(xmax), int(ymax)
    inside = xmin >= 0 and ymin >= 0 and xmax < width and ymax < height
    side_y, side_x = ymax - ymin + 1, xmax - xmin + 1
    if inside:
        patch = image_bgr[ymin:ymax + 1, xmin:xmax + 1]
    elif side_x * side_y > max_canvas_px:
        patch = _resample_from_image(image_bgr, xmin, ymin, side_x, out_size, pad_color_bgr)
    else:
        patch = np.empty((side_y, side_x, 3), np.uint8)
        patch[:] = np.asarray(pad_color_bgr, dtype=np.float64)  # truncated into uint8
        x0, y0 = max(xmin, 0), max(ymin, 0)
        x1, y1 = min(xmax + 1, width), min(ymax + 1, height)
        if x0 < x1 and y0 < y1:
            patch[y0 - ymin:y1 - ymin, x0 - xmin:x1 - xmin] = image_bgr[y0:y1, x0:x1]
    if patch.shape[0] != out_size or patch.shape[1] != out_size:
        patch = cv2.resize(patch, (out_size, out_size))
    return patch


def _resample_from_image(image_bgr: np.ndarray, xmin: int, ymin: int, side: int, out_size: int,
                         pad_color_bgr: np.ndarray) -> np.ndarray:
    """``(out_size, out_size, 3)`` uint8: the crop ``[xmin, xmin + side)`` resampled directly.

    ``cv2.resize`` maps output pixel ``d`` to canvas ``(d + 0.5) side / out - 0.5``; the same
    map, shifted by the crop origin, is applied to the image with the pad colour as border.
    """
    scale = side / out_size
    offset = 0.5 * scale - 0.5
    inverse = np.array([[scale, 0.0, xmin + offset], [0.0, scale, ymin + offset]], np.float64)
    fill = np.empty(3, np.uint8)
    fill[:] = np.asarray(pad_color_bgr, dtype=np.float64)  # truncated into uint8, as above
    return cv2.warpAffine(image_bgr, inverse, (out_size, out_size),
                          flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_CONSTANT,
                          borderValue=tuple(float(v) for v in fill))
