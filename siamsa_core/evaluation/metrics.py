"""One-pass evaluation (OPE) metrics as pure numpy functions, in two scoring modes.

Boxes are ``(n, 4)`` float arrays of ``x, y, w, h`` in px (top-left corner and size), one row per
frame, the first frame included. Nothing here mutates its inputs.

Modes (the project's evaluation protocol, written out here):

``release``
    The authors' Python toolkit (pysot-toolkit's OPE benchmark), reproduced operation for
    operation in float64 so that its figures come out bit for bit: IoU with continuous corners,
    ``S(t) = #{iou > t} / n`` over ``np.arange(0, 1.05, 0.05)``; a gt row with ``w <= 0`` or
    ``h <= 0`` (or NaN) gets iou -1 and fails every threshold; centres ``x + (w - 1) / 2``;
    ``P(t) = #{d <= t} / n`` over 0..50 px, a gt centre with a coordinate ``<= 0`` (or NaN) gets
    d = -1 and passes every threshold; normalised precision divides both centres by the gt
    ``(w, h) + 1e-16`` and uses ``np.arange(0, 51) / 100``. The result file is scored as
    written, its line 1 (the init box) included. A NaN prediction gives a NaN iou / distance,
    which fails every threshold (NaN compares false).
``matlab``
    The OTB / UAV123 MATLAB convention of the published figures: a frame is valid only if all of
    the gt ``x, y, w, h`` are ``> 0``; invalid frames get iou -1 (fail) and centre error -1
    (pass); a prediction with a NaN or a non-positive size is replaced by the previous frame's
    (already repaired) prediction, from frame 2 on; then the first prediction is replaced by the
    gt; counts are divided by ``n + eps`` as the toolkit does. The headline NP is NP-AUC.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Optional

import numpy as np

from siamsa_core.errors import InvalidInputError

MODES = ('release', 'matlab')
# np.arange(0, 1.05, 0.05) keeps numpy's float values (0.15000000000000002, ...) on purpose:
# the release compares against exactly these.
SUCCESS_THRESHOLDS = np.arange(0, 1.05, 0.05)
PRECISION_THRESHOLDS_PX = np.arange(0, 51, 1)
NORM_PRECISION_THRESHOLDS = np.arange(0, 51, 1) / 100
P20_INDEX = 20
NP20_INDEX = 20


def matlab_colon(start: float, step: float, stop: float) -> np.ndarray:
    """MATLAB's ``start:step:stop``: built from both ends, so ``0:0.05:1`` holds exactly 0.6.

    The first half is ``start + k * step``, the second half ``stop - k * step`` counted from
    the end, and the middle of an even count is ``(start + stop) / 2``.
    """
    count = int(round((stop - start) / step))
    values = np.empty(count + 1)
    for k in range(count // 2 + 1):
        values[k] = start + k * step
        values[count - k] = stop - k * step
    if count % 2 == 0:
        values[count // 2] = (start + stop) / 2
    return values


MATLAB_SUCCESS_THRESHOLDS = matlab_colon(0, 0.05, 1)
MATLAB_NORM_PRECISION_THRESHOLDS = matlab_colon(0, 0.01, 0.5)


def _check_boxes(gt_xywh, pred_xywh):
    gt = np.array(gt_xywh, dtype=np.float64)
    pred = np.array(pred_xywh, dtype=np.float64)
    for name, boxes in (('gt_xywh', gt), ('pred_xywh', pred)):
        if boxes.ndim != 2 or boxes.shape[1] != 4:
            raise InvalidInputError(f'{name} must have shape (n, 4), got {boxes.shape}')
    if len(gt) != len(pred):
        raise InvalidInputError(f'{len(gt)} ground-truth rows but {len(pred)} predictions')
    if len(gt) == 0:
        raise InvalidInputError('no frames to evaluate')
    return gt, pred


def check_mode(mode: str) -> str:
    """Return ``mode`` if it is a known scoring mode, else raise :class:`InvalidInputError`."""
    if mode not in MODES:
        raise InvalidInputError(f'unknown evaluation mode {mode!r}; use one of {MODES}')
    return mode


def overlap_ratio(rect1_xywh: np.ndarray, rect2_xywh: np.ndarray) -> np.ndarray:
    """IoU of row-paired boxes ``(m, 4)`` ``x, y, w, h``; continuous corners, clipped to [0, 1].

    The release's formula and operation order. A NaN input gives NaN (``np.minimum`` keeps it);
    an empty union gives NaN (0 / 0), which then fails every threshold.
    """
    left = np.maximum(rect1_xywh[:, 0], rect2_xywh[:, 0])
    right = np.minimum(rect1_xywh[:, 0] + rect1_xywh[:, 2], rect2_xywh[:, 0] + rect2_xywh[:, 2])
    top = np.maximum(rect1_xywh[:, 1], rect2_xywh[:, 1])
    bottom = np.minimum(rect1_xywh[:, 1] + rect1_xywh[:, 3],
                        rect2_xywh[:, 1] + rect2_xywh[:, 3])
    intersect = np.maximum(0, right - left) * np.maximum(0, bottom - top)
    union = rect1_xywh[:, 2] * rect1_xywh[:, 3] + rect2_xywh[:, 2] * rect2_xywh[:, 3] - intersect
    with np.errstate(divide='ignore', invalid='ignore'):
        iou = intersect / union
    return np.maximum(np.minimum(1, iou), 0)


def centers_xy(boxes_xywh: np.ndarray) -> np.ndarray:
    """Box centres ``(n, 2)`` px in the toolkit's convention ``(x + (w-1)/2, y + (h-1)/2)``."""
    return np.array([(boxes_xywh[:, 0] + (boxes_xywh[:, 2] - 1) / 2),
                     (boxes_xywh[:, 1] + (boxes_xywh[:, 3] - 1) / 2)]).T


def normalized_centers(boxes_xywh: np.ndarray, gt_wh: np.ndarray) -> np.ndarray:
    """Centres ``(n, 2)`` divided element-wise by the gt size ``(n, 2)`` plus 1e-16."""
    with np.errstate(divide='ignore', invalid='ignore'):
        return centers_xy(boxes_xywh) / (gt_wh + 1e-16)


def box_error_components(gt_xywh: np.ndarray, pred_xywh: np.ndarray) -> np.ndarray:
    """Per-frame box errors split into parts, for diagnosis (not an OPE metric).

    Args:
        gt_xywh: ``(n, 4)`` truth boxes, px.
        pred_xywh: ``(n, 4)`` tracked boxes, px; frame 0 (the init box) is left out.

    Returns:
        ``(k, 4)`` float64 for the frames after the first whose truth and box are finite with
        sides over 1 px (truth) and 0 px (box): the centre error over the truth's size
        ``sqrt(w h)``; the log scale ratio ``log(sqrt(w h) / sqrt(w_gt h_gt))``; the log aspect
        ratio ``log((w / h) / (w_gt / h_gt))``; 1.0 where the centre error is under 0.5 of the
        size (the target counts as tracked), else 0.0.
    """
    truth = np.asarray(gt_xywh, dtype=np.float64)[1:]
    boxes = np.asarray(pred_xywh, dtype=np.float64)[1:]
    if truth.shape != boxes.shape or truth.ndim != 2 or truth.shape[1:] != (4,):
        raise InvalidInputError(f'box_error_components needs two (n, 4) box arrays, got '
                                f'{np.shape(gt_xywh)} and {np.shape(pred_xywh)}')
    with np.errstate(invalid='ignore'):
        usable = (np.all(np.isfinite(truth), axis=1) & np.all(np.isfinite(boxes), axis=1)
                  & (truth[:, 2] > 1) & (truth[:, 3] > 1) & (boxes[:, 2] > 0)
                  & (boxes[:, 3] > 0))
    truth, boxes = truth[usable], boxes[usable]
    size = np.sqrt(truth[:, 2] * truth[:, 3])
    centre = np.linalg.norm(centers_xy(boxes) - centers_xy(truth), axis=1) / size
    scale = np.log(np.sqrt(boxes[:, 2] * boxes[:, 3]) / size)
    aspect = np.log((boxes[:, 2] / boxes[:, 3]) / (truth[:, 2] / truth[:, 3]))
    return np.stack([centre, scale, aspect, (centre < 0.5).astype(np.float64)], axis=1)


def _success_from_iou(iou, thresholds, denominator):
    success = np.zeros(len(thresholds))
    for i in range(len(thresholds)):
        success[i] = np.sum(iou > thresholds[i]) / denominator
    return success


def _precision_from_distance(dist, thresholds, denominator):
    precision = np.zeros(len(thresholds))
    for i in range(len(thresholds)):
        precision[i] = np.sum(dist <= thresholds[i]) / denominator
    return precision


def _center_distance(gt_center, pred_center, mask):
    dist = np.ones(len(gt_center)) * (-1)
    with np.errstate(invalid='ignore', over='ignore'):
        dist[mask] = np.sqrt(np.sum(np.power(gt_center[mask] - pred_center[mask], 2), axis=1))
    return dist


@dataclass(frozen=True)
class _Scoring:
    """How a mode scores one video: repaired predictions, valid-frame masks, thresholds."""

    pred: np.ndarray
    iou_mask: np.ndarray
    center_mask: Optional[np.ndarray]    # None: the release's per-centre ``> 0`` rule
    success_thresholds: np.ndarray
    norm_thresholds: np.ndarray
    denominator: float


def _scoring(gt: np.ndarray, pred: np.ndarray, mode: str) -> _Scoring:
    if mode == 'release':
        return _Scoring(pred, np.sum(gt[:, 2:] > 0, axis=1) == 2, None, SUCCESS_THRESHOLDS,
                        NORM_PRECISION_THRESHOLDS, float(len(gt)))
    valid = np.sum(gt > 0, axis=1) == 4
    # The MATLAB toolkit divides by (frames + eps).
    return _Scoring(repair_predictions_matlab(gt, pred), valid, valid,
                    MATLAB_SUCCESS_THRESHOLDS, MATLAB_NORM_PRECISION_THRESHOLDS,
                    len(gt) + np.finfo(np.float64).eps)


def iou_per_frame(gt_xywh: np.ndarray, pred_xywh: np.ndarray, mode: str = 'release') -> np.ndarray:
    """Per-frame IoU ``(n,)`` as the mode scores it; -1 marks a frame with invalid gt."""
    check_mode(mode)
    gt, pred = _check_boxes(gt_xywh, pred_xywh)
    return _iou(gt, _scoring(gt, pred, mode))


def _iou(gt: np.ndarray, scoring: _Scoring) -> np.ndarray:
    iou = np.ones(len(gt)) * (-1)
    iou[scoring.iou_mask] = overlap_ratio(gt[scoring.iou_mask], scoring.pred[scoring.iou_mask])
    return iou


def repair_predictions_matlab(gt_xywh: np.ndarray, pred_xywh: np.ndarray) -> np.ndarray:
    """The MATLAB toolkit's prediction repair; returns a new ``(n, 4)`` array.

    From frame 2 on, a prediction with a NaN or ``w <= 0`` or ``h <= 0`` takes the previous
    frame's (already repaired) prediction; afterwards frame 1 takes the gt box.
    """
    pred = np.array(pred_xywh, dtype=np.float64)
    for i in range(1, len(pred)):
        row = pred[i]
        if np.isnan(row).any() or row[2] <= 0 or row[3] <= 0:
            pred[i] = pred[i - 1]
    pred[0] = gt_xywh[0]
    return pred


def evaluate_video(gt_xywh: np.ndarray, pred_xywh: np.ndarray,
                   mode: str = 'release') -> Dict[str, object]:
    """Score one video.

    Args:
        gt_xywh: ``(n, 4)`` ground truth, ``x, y, w, h`` px; NaN rows allowed.
        pred_xywh: ``(n, 4)`` predictions of the same frames (line 1 = the init box).
        mode: ``'release'`` or ``'matlab'`` (module docstring).

    Returns:
        ``auc`` (mean of the success curve), ``p20`` (precision at 20 px), ``np20``
        (normalised precision at 0.2), ``np_auc`` (mean of the normalised-precision curve),
        ``frames``, the curves ``success_curve`` (21), ``precision_curve`` (51),
        ``norm_precision_curve`` (51) as lists of floats, and their ``*_thresholds``.
    """
    check_mode(mode)
    gt, pred = _check_boxes(gt_xywh, pred_xywh)
    n_frame = len(gt)
    scoring = _scoring(gt, pred, mode)
    pred = scoring.pred
    success = _success_from_iou(_iou(gt, scoring), scoring.success_thresholds,
                                scoring.denominator)

    gt_center, pred_center = centers_xy(gt), centers_xy(pred)
    mask = scoring.center_mask
    if mask is None:
        mask = np.sum(gt_center > 0, axis=1) == 2
    precision = _precision_from_distance(_center_distance(gt_center, pred_center, mask),
                                         PRECISION_THRESHOLDS_PX, scoring.denominator)

    gt_norm = normalized_centers(gt, gt[:, 2:4])
    pred_norm = normalized_centers(pred, gt[:, 2:4])
    mask = scoring.center_mask
    if mask is None:
        mask = np.sum(gt_norm > 0, axis=1) == 2
    norm_precision = _precision_from_distance(_center_distance(gt_norm, pred_norm, mask),
                                              scoring.norm_thresholds, scoring.denominator)
    success_thresholds, norm_thresholds = scoring.success_thresholds, scoring.norm_thresholds
    return {
        'frames': n_frame,
        'auc': float(np.mean(success)),
        'p20': float(precision[P20_INDEX]),
        'np20': float(norm_precision[NP20_INDEX]),
        'np_auc': float(np.mean(norm_precision)),
        'success_curve': success.tolist(),
        'precision_curve': precision.tolist(),
        'norm_precision_curve': norm_precision.tolist(),
        'success_thresholds': success_thresholds.tolist(),
        'precision_thresholds_px': PRECISION_THRESHOLDS_PX.astype(np.float64).tolist(),
        'norm_precision_thresholds': norm_thresholds.tolist(),
    }


def summarize_videos(per_video: Dict[str, Dict[str, object]]) -> Dict[str, object]:
    """Dataset figures from per-video results: unweighted means, curves averaged pointwise.

    The release computes AUC as ``np.mean`` over the stacked per-video success curves and P@20 /
    NP@0.2 as index 20 of the pointwise mean curves; the same operations are used here so that
    the figures match bit for bit.
    """
    if not per_video:
        raise InvalidInputError('no videos to summarize')
    success = [np.asarray(r['success_curve']) for r in per_video.values()]
    precision = [np.asarray(r['precision_curve']) for r in per_video.values()]
    norm_precision = [np.asarray(r['norm_precision_curve']) for r in per_video.values()]
    mean_precision = np.mean(precision, axis=0)
    mean_norm_precision = np.mean(norm_precision, axis=0)
    first = next(iter(per_video.values()))
    return {
        'auc': float(np.mean(success)),
        'p20': float(mean_precision[P20_INDEX]),
        'np20': float(mean_norm_precision[NP20_INDEX]),
        'np_auc': float(np.mean(norm_precision)),
        'num_videos': len(per_video),
        'frames': int(sum(r['frames'] for r in per_video.values())),
        'success_curve': np.mean(success, axis=0).tolist(),
        'precision_curve': mean_precision.tolist(),
        'norm_precision_curve': mean_norm_precision.tolist(),
        'success_thresholds': first['success_thresholds'],
        'precision_thresholds_px': first['precision_thresholds_px'],
        'norm_precision_thresholds': first['norm_precision_thresholds'],
    }
