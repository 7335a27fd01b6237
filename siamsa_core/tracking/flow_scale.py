"""Scale change of the target between two frames from its own image motion (not in the release).

The network's size regression is learnt and inherits the training set's biases (the bundled
model's boxes settle 3 to 15 % too small on a close target, docs/closing_the_loop.md). The
image of a rigid target, though, says by how much it grew: corners inside the previous box are
followed into the new frame with pyramidal Lucas-Kanade optical flow, kept where the flow back
from the new frame returns within ``fb_error_px`` of the start (forward-backward check), moved
to where inside its window each point's motion was measured (``window_centroid``), and an
affine map (or a similarity, ``FlowScaleConfig.motion_model``) is fitted to the kept pairs by
least median of squares. Its area scale ``sqrt(|det A|)`` is the ratio of the target's size in
the new frame to the previous one, the same quantity as ``sqrt(w h)`` of the box; it has no
learnt prior, so integrated from an exact init box it carries no size bias, only a random drift
(about 0.2 % per frame on the demo clip).

Everything here is in image px, ``(x, y, w, h)`` boxes with the top-left corner, and 8-bit
grey images ``(H, W)``. Large targets are measured on a copy of their region scaled down to
``work_size_px``, so that the cost stays near constant (2.4 ms p50, 4.6 ms p90 per frame on
the demo clip, one thread of this CPU with another job on the second core; 1.9 / 3.9 ms
without the window centroid in the same conditions).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Optional, Sequence

import cv2
import numpy as np

from siamsa_core.config import require_finite_non_negative
from siamsa_core.errors import ConfigError


MOTION_MODELS = ('affine', 'similarity')
_NOT_NUMERIC = ('motion_model', 'window_centroid', 'exposure_compensation')


@dataclass(frozen=True)
class FlowScaleConfig:
    """Settings of :func:`measure_scale`.

    Attributes:
        max_points: most corners taken inside the box.
        window_px: side of the Lucas-Kanade window, px of the working image.
        pyramid_levels: Lucas-Kanade pyramid levels above the working image.
        work_size_px: a box whose ``sqrt(w h)`` is larger is measured on a copy of its region
            scaled down to this size, px.
        inner_margin: share of ``w`` and ``h`` left out at each side of the box (at least half
            a window), so that the corners and their windows lie on the target and not on its
            border or the background behind it.
        fb_error_px: largest forward-backward error of a kept point, px of the working image.
        min_points: fewest kept points (and inliers of the fit) for a measurement.
        max_log_scale: largest ``|ln scale|`` of one frame taken as a measurement (0.3: 35 %
            per frame); a larger one is treated as a failure.
        motion_model: the map fitted to the point pairs: ``'affine'`` (six parameters; the
            area scale ``sqrt(|det A|)``, which follows a target that turns) or
            ``'similarity'`` (scale, rotation, translation: one scale for both axes). A target
            whose texture inside the box is mostly lines (a mast, an edge) gives points that
            slide along them (the aperture problem), and the affine map then under-reads the
            growth along the lines: summed over the closed-loop camera's 2.5 to 0.5 m approach
            along the truth boxes (``scripts/flow_scale_drift.py``) the similarity's scale
            error was 1.9 % in the median and 6.7 % at worst over seeds 200-219, the affine
            map's 2.9 % and 8.1 % (on seed 124's night photo 9.5 % against 22.7 %). The
            tracker keeps the affine map: with the similarity, cards that turn during the
            approach read Z worse (20 open-loop approaches: p90 16.6 % of range instead of
            12.7 %; the demo 10.4 % instead of 7.7 %), and the closed loop's stress profile
            got no better (docs/closing_the_loop.md; these figures without the window
            centroid, and the tracker's box then from the area scale alone).
        window_centroid: move each point pair to where its window's motion was measured
            (:func:`window_centroid_offsets`) before the fit. Without it, windows at a
            picture frame's inner corners follow the frame's edges, which move more than the
            corner as the target grows, and the scale reads too much growth: summed over the
            closed-loop camera's 2.5 to 0.5 m approaches along the truth boxes
            (``scripts/flow_scale_drift.py``, seeds 200-219) +2.9 % in the median and up to
            +8.1 % without, -0.2 % in the mean and within 2.9 % with it (median of
            ``|drift|`` 1.0 %; both without the exposure compensation).
        exposure_compensation: multiply the new frame's region by the ratio of the two
            regions' mean grey levels before the flow, so that a global change of brightness
            (auto-exposure, a light) is not read as motion: on a textured 60 x 40 box a 5 %
            darker frame with no motion read a scale of +0.55 % without it (-0.44 % for 5 %
            brighter), within 0.03 % with it; on the closed-loop camera's cards, whose light
            swings between 0.55 and 1.05, a hover at 0.5 m drifted -0.042 % per frame along
            the truth boxes without it, -0.028 % with it (seed 0).
    """

    max_points: int = 64
    window_px: int = 15
    pyramid_levels: int = 2
    work_size_px: float = 128.0
    inner_margin: float = 0.1
    fb_error_px: float = 1.0
    min_points: int = 8
    max_log_scale: float = 0.3
    motion_model: str = 'affine'
    window_centroid: bool = True
    exposure_compensation: bool = True

    def __post_init__(self) -> None:
        for name in ('window_centroid', 'exposure_compensation'):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f'{name} must be True or False, got '
                                  f'{getattr(self, name)!r}')
        if self.motion_model not in MOTION_MODELS:
            raise ConfigError(f'motion_model must be one of {", ".join(MOTION_MODELS)}, got '
                              f'{self.motion_model!r}')
        require_finite_non_negative(self, tuple(f.name for f in dataclasses.fields(self)
                                                if f.name not in _NOT_NUMERIC))
        for name in ('max_points', 'window_px', 'min_points'):
            if getattr(self, name) < 3:
                raise ConfigError(f'{name} must be >= 3, got {getattr(self, name)}')
        if self.inner_margin >= 0.5:
            raise ConfigError(f'inner_margin must be in [0, 0.5), got {self.inner_margin}')
        for name in ('work_size_px', 'fb_error_px', 'max_log_scale'):
            if getattr(self, name) == 0:
                raise ConfigError(f'{name} must be positive, got 0')


@dataclass(frozen=True)
class FlowScale:
    """One measurement of :func:`measure_scale`.

    Attributes:
        scale: size in the new frame over size in the previous one (scale of the fitted map,
            ``sqrt(|det A|)``, so comparable with ``sqrt(w h)`` of a box).
        points: corners that passed the forward-backward check.
        inliers: of those, the inliers of the fitted map.
        linear: the fitted map's linear part, float64 ``(2, 2)`` (px to px, so the same in
            the working image and the frame); its determinant is positive.
    """

    scale: float
    points: int
    inliers: int
    linear: np.ndarray


def to_gray(image_bgr: np.ndarray) -> np.ndarray:
    """8-bit grey ``(H, W)`` of a BGR ``(H, W, 3)`` image (uint8 or float 0..255)."""
    if image_bgr.dtype != np.uint8:
        image_bgr = np.clip(image_bgr, 0, 255).astype(np.uint8)
    return cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)


def measure_scale(prev_gray: np.ndarray, gray: np.ndarray, box_xywh: Sequence[float],
                  shift_xy: Sequence[float] = (0.0, 0.0),
                  config: FlowScaleConfig = FlowScaleConfig()) -> Optional[FlowScale]:
    """Scale change of the target in ``box_xywh`` of ``prev_gray`` into ``gray``.

    Args:
        prev_gray: previous frame, uint8 ``(H, W)``.
        gray: new frame, uint8 ``(H, W)``, same size.
        box_xywh: the target's box in ``prev_gray``, image px.
        shift_xy: expected motion of the target's centre from ``prev_gray`` to ``gray``, image
            px (e.g. the tracker's new centre minus its old one); it seeds the flow so that
            large motions are found.
        config: settings.

    Returns:
        The measurement, or ``None`` when the target's region has too few trackable corners,
        too few points pass the checks, or the scale is implausible (see the config).
    """
    if prev_gray.shape != gray.shape or prev_gray.ndim != 2:
        raise ValueError(f'frames must be grey images of one size, got {prev_gray.shape} and '
                         f'{gray.shape}')
    x, y, w, h = (float(v) for v in box_xywh)
    dx, dy = (float(v) for v in shift_xy)
    if not all(math.isfinite(v) for v in (x, y, w, h, dx, dy)) or w <= 0 or h <= 0:
        return None
    factor = max(1.0, math.sqrt(w * h) / config.work_size_px)
    # The region read: the box, its expected motion and the flow window around it.
    pad = factor * config.window_px * 2 ** config.pyramid_levels / 2 + 0.25 * max(w, h)
    img_h, img_w = gray.shape
    x0 = int(max(0, math.floor(min(x, x + dx) - pad)))
    y0 = int(max(0, math.floor(min(y, y + dy) - pad)))
    x1 = int(min(img_w, math.ceil(max(x, x + dx) + w + pad)))
    y1 = int(min(img_h, math.ceil(max(y, y + dy) + h + pad)))
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    prev_roi, roi = prev_gray[y0:y1, x0:x1], gray[y0:y1, x0:x1]
    if factor > 1.0:
        size = (max(8, round((x1 - x0) / factor)), max(8, round((y1 - y0) / factor)))
        prev_roi = cv2.resize(prev_roi, size, interpolation=cv2.INTER_AREA)
        roi = cv2.resize(roi, size, interpolation=cv2.INTER_AREA)
    if config.exposure_compensation:
        # A camera's auto-exposure or a change of light multiplies the whole image; the flow
        # assumes constant brightness, so the new region is brought to the old one's mean.
        ratio = float(prev_roi.mean()) / max(1e-3, float(roi.mean()))
        roi = np.clip(roi.astype(np.float32) * ratio + 0.5, 0, 255).astype(np.uint8)
    # Box in working-image px.
    bx, by, bw, bh = (x - x0) / factor, (y - y0) / factor, w / factor, h / factor
    mask = np.zeros(prev_roi.shape, np.uint8)
    # A window that reaches over the target's border follows the border (strong edges), which
    # moves by the full scale change: points near the border then read a larger scale change
    # than they undergo (7 % too much growth over a calm 3.0 to 1.2 m approach of the
    # simulator's cards with 21 px windows; 3 % with every window inside the box, as here).
    half = config.window_px / 2 + 1
    mx, my = max(config.inner_margin * bw, half), max(config.inner_margin * bh, half)
    mask[max(0, int(by + my)):max(0, int(math.ceil(by + bh - my))),
         max(0, int(bx + mx)):max(0, int(math.ceil(bx + bw - mx)))] = 255
    if not mask.any():
        return None
    points = cv2.goodFeaturesToTrack(prev_roi, config.max_points, 0.01,
                                     max(2.0, min(bw, bh) / 12), mask=mask)
    if points is None or len(points) < config.min_points:
        return None
    points = points.astype(np.float32)
    guess = points + np.float32([dx / factor, dy / factor])
    lk = dict(winSize=(config.window_px, config.window_px), maxLevel=config.pyramid_levels,
              flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
              criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01))
    moved, status, _ = cv2.calcOpticalFlowPyrLK(prev_roi, roi, points, guess, **lk)
    back, status_back, _ = cv2.calcOpticalFlowPyrLK(roi, prev_roi, moved, points.copy(), **lk)
    fb_error = np.linalg.norm((back - points).reshape(-1, 2), axis=1)
    kept = (status.ravel() == 1) & (status_back.ravel() == 1) & (fb_error < config.fb_error_px)
    if int(kept.sum()) < config.min_points:
        return None
    start, end = points.reshape(-1, 2)[kept], moved.reshape(-1, 2)[kept]
    if config.window_centroid:
        offsets = window_centroid_offsets(prev_roi, start, config.window_px)
        start, end = start + offsets, end + offsets
    fit = (cv2.estimateAffinePartial2D if config.motion_model == 'similarity'
           else cv2.estimateAffine2D)
    matrix, inliers = fit(start, end, method=cv2.LMEDS)
    if matrix is None or int(inliers.sum()) < config.min_points:
        return None
    linear = np.asarray(matrix[:, :2], np.float64)
    # A map that mirrors the target (negative determinant) is no motion of it.
    area_scale = float(np.linalg.det(linear))
    if not (math.isfinite(area_scale) and area_scale > 0):
        return None
    scale = math.sqrt(area_scale)
    if abs(math.log(scale)) > config.max_log_scale:
        return None
    return FlowScale(scale, int(kept.sum()), int(inliers.sum()), linear)


def window_centroid_offsets(gray: np.ndarray, points_xy: np.ndarray,
                            window_px: int) -> np.ndarray:
    """Where inside its window each point's Lucas-Kanade motion was measured, ``(N, 2)`` px.

    Lucas-Kanade finds one translation ``d`` for the whole window: ``G d = sum_x T(x) u(x)``,
    with ``T(x)`` the outer product of the image gradient at ``x``, ``G = sum_x T(x)`` and
    ``u(x)`` the true motion at ``x``. Under a motion that is affine over the window, ``d``
    is the motion at ``c = G^-1 sum_x T(x) x``, not at the window's centre ``p``: a corner
    whose strong edges lie on one side of it (the inner corner of a picture's frame) reads
    the motion of a point on that side. Adding ``c - p`` to the start and the end of a pair
    puts it where its motion belongs. Points whose window leaves the image, or whose ``G`` is
    singular, get no offset; offsets are bounded to half a window.

    Args:
        gray: the image the points were found in, uint8 ``(H, W)``.
        points_xy: the points, px, ``(N, 2)``.
        window_px: side of the Lucas-Kanade window, px.
    """
    points = np.asarray(points_xy, np.float64).reshape(-1, 2)
    offsets = np.zeros((len(points), 2), np.float32)
    half = (window_px - 1) // 2
    cols, rows = np.rint(points[:, 0]).astype(int), np.rint(points[:, 1]).astype(int)
    inside = ((cols - half >= 0) & (rows - half >= 0) & (cols + half < gray.shape[1])
              & (rows + half < gray.shape[0]))
    if not inside.any():
        return offsets
    image = gray.astype(np.float32)
    grad_x = cv2.Scharr(image, cv2.CV_32F, 1, 0).astype(np.float64)
    grad_y = cv2.Scharr(image, cv2.CV_32F, 0, 1).astype(np.float64)
    steps = np.arange(-half, half + 1)
    # Every inside point's window, (N, side, side).
    window_rows = rows[inside, None, None] + steps[None, :, None]
    window_cols = cols[inside, None, None] + steps[None, None, :]
    gx, gy = grad_x[window_rows, window_cols], grad_y[window_rows, window_cols]
    xx, xy, yy = gx * gx, gx * gy, gy * gy
    # Window positions relative to the (sub-pixel) point, px.
    rel_x = window_cols - points[inside, 0, None, None]
    rel_y = window_rows - points[inside, 1, None, None]
    tensor = np.stack([np.stack([xx.sum((1, 2)), xy.sum((1, 2))], -1),
                       np.stack([xy.sum((1, 2)), yy.sum((1, 2))], -1)], -2)
    moment = np.stack([(xx * rel_x + xy * rel_y).sum((1, 2)),
                       (xy * rel_x + yy * rel_y).sum((1, 2))], -1)
    trace = tensor[:, 0, 0] + tensor[:, 1, 1]
    regular = np.linalg.det(tensor) > 1e-9 * np.maximum(trace, 1.0) ** 2
    solved = np.zeros_like(moment)
    if regular.any():
        solved[regular] = np.linalg.solve(tensor[regular], moment[regular][..., None])[..., 0]
    solved = np.where(np.isfinite(solved), np.clip(solved, -half, half), 0.0)
    offsets[inside] = solved
    return offsets


__all__ = ['FlowScale', 'FlowScaleConfig', 'MOTION_MODELS', 'measure_scale', 'to_gray',
           'window_centroid_offsets']
