"""Score-map geometry shared by the tracker and the training labels (spec section 7).

One source of truth for the grid of score-map cells, the scale-aware anchors decoded from the
SA-APN ``shape`` output and the boxes decoded from ``loc``. Every function accepts numpy arrays
(the tracker, bit-identical to the release) or torch tensors (training, differentiable).
Positions are in search-crop px relative to the crop centre; ``K = score_size ** 2`` cells,
flattened row-major.
"""

from __future__ import annotations

import sys
from typing import Any, Tuple

import numpy as np

# numpy arrays (the tracker) or torch tensors (training): the functions work on both.
Tensorish = Any


def _torch_of(value: Any) -> Any:
    """The torch module when ``value`` is a torch tensor, else None.

    torch is never imported here: a tensor can only exist once torch is loaded, so the tracker's
    numpy path runs where torch is not installed.
    """
    torch = sys.modules.get('torch')
    if torch is not None and isinstance(value, torch.Tensor):
        return torch
    return None


def grid_offsets_px(score_size: int, stride: int, offset_px: int) -> np.ndarray:
    """Cell-centre offsets of one axis, ``stride * i + offset_px``, float64 ``(score_size,)``."""
    return stride * np.linspace(0, score_size - 1, score_size) + offset_px


def grid_xy_px(score_size: int, stride: int, offset_px: int) -> Tuple[np.ndarray, np.ndarray]:
    """Return ``(grid_x, grid_y)``, float64 ``(K,)`` each: cell centres, row-major."""
    offsets = grid_offsets_px(score_size, stride, offset_px)
    return np.tile(offsets, score_size), np.repeat(offsets, score_size)


def _stack(items, like):
    torch = _torch_of(like)
    if torch is not None:
        return torch.stack(items, dim=-2)
    return np.stack(items, axis=-2)


def anchors_from_shape(shape_flat: Tensorish, grid_x: Tensorish, grid_y: Tensorish,
                       scale_px: float) -> Tensorish:
    """Scale-aware anchors ``(..., 4, K)`` ``(cx, cy, w, h)`` from the SA-APN distances.

    Args:
        shape_flat: ``(..., 4, K)`` left/right/top/bottom distances in units of ``scale_px``
            (``instance // 4`` = 71 px as released).
        grid_x, grid_y: ``(K,)`` cell centres (:func:`grid_xy_px`; tensors for torch input).
        scale_px: unit of the distances, px.
    """
    dist = shape_flat * scale_px
    left, right, top, bottom = (dist[..., i, :] for i in range(4))
    width, height = left + right, top + bottom
    return _stack([grid_x - left + width / 2, grid_y - top + height / 2, width, height],
                  shape_flat)


def decode_boxes(loc_flat: Tensorish, anchors: Tensorish) -> Tensorish:
    """Boxes ``(..., 4, K)`` ``(cx, cy, w, h)`` from ``loc`` offsets ``(dx, dy, log dw, log dh)``.

    For numpy the result is stored in the dtype of ``loc`` (float32), as the release's in-place
    decoding into its float32 output does.
    """
    torch = _torch_of(loc_flat)
    if torch is not None:
        return torch.stack([loc_flat[..., 0, :] * anchors[..., 2, :] + anchors[..., 0, :],
                            loc_flat[..., 1, :] * anchors[..., 3, :] + anchors[..., 1, :],
                            torch.exp(loc_flat[..., 2, :]) * anchors[..., 2, :],
                            torch.exp(loc_flat[..., 3, :]) * anchors[..., 3, :]], dim=-2)
    boxes = np.empty_like(loc_flat)
    boxes[0] = loc_flat[0] * anchors[2] + anchors[0]
    boxes[1] = loc_flat[1] * anchors[3] + anchors[1]
    boxes[2] = np.exp(loc_flat[2]) * anchors[2]
    boxes[3] = np.exp(loc_flat[3]) * anchors[3]
    return boxes
