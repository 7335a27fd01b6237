"""Crop and feature-map geometry of SiamSA, in one place.

The tracker crops a ``EXEMPLAR_SIZE`` px template and an ``INSTANCE_SIZE`` px search region
around the target (context ``CONTEXT_AMOUNT``); every backbone delivers features at ``STRIDE``
px per cell, and the heads need ``f4`` maps of :func:`template_cells` (template) and
:func:`search_cells` (search) cells, with ``f5`` two cells smaller (a 3x3 valid conv), so that the
depthwise correlations give a score map of ``score_size()`` cells, as the release does.
"""

from __future__ import annotations

import numpy as np
from typing import Union

EXEMPLAR_SIZE = 127
INSTANCE_SIZE = 287
CONTEXT_AMOUNT = 0.5
STRIDE = 8
# f5 is f4 after one more 3x3 convolution without padding.
F5_SHRINK = 2
# A px size: a float or a numpy array of them.
ArrayOrFloat = Union[float, np.ndarray]


def score_size(exemplar_size: int = EXEMPLAR_SIZE, instance_size: int = INSTANCE_SIZE,
               stride: int = STRIDE) -> int:
    """Side of the score map: ``(instance - exemplar) // stride + 1`` (21 as released)."""
    return (instance_size - exemplar_size) // stride + 1


def template_cells(exemplar_size: int = EXEMPLAR_SIZE, stride: int = STRIDE) -> int:
    """Side of the template ``f4`` map: the cells covering the target, which spans half of the
    template crop (context 0.5): ``ceil((exemplar // 2) / stride)``, 8 as released."""
    return -(-(exemplar_size // 2) // stride)


def search_cells(exemplar_size: int = EXEMPLAR_SIZE, instance_size: int = INSTANCE_SIZE,
                 stride: int = STRIDE) -> int:
    """Side of the search ``f4`` map: ``template_cells + score_size - 1`` (28 as released)."""
    return template_cells(exemplar_size, stride) + score_size(exemplar_size, instance_size,
                                                              stride) - 1


def context_size(w: ArrayOrFloat, h: ArrayOrFloat, context_amount: float = CONTEXT_AMOUNT
                 ) -> ArrayOrFloat:
    """Side of the template context square ``sqrt((w + p)(h + p))``, ``p = context (w + h)``.

    The one crop-geometry rule of the release, used by the tracker (template and search crop
    sides, the scale-change penalty), the training pairs and the export's parity crops. ``w``
    and ``h`` are target sizes in px (floats or numpy arrays, which keep their dtype); the
    result is in the same px. The template crop is this side resized to ``EXEMPLAR_SIZE``,
    the search crop ``side * INSTANCE_SIZE / EXEMPLAR_SIZE`` resized to ``INSTANCE_SIZE``.
    """
    pad = context_amount * (w + h)
    return np.sqrt((w + pad) * (h + pad))
