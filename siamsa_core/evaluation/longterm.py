"""Long-term tracking measures: does the tracker know when the target is not there?

Two views, both pure numpy:

* :func:`longterm_curves`, the VOT long-term measures (Lukezic et al., "Now you see me",
  2018/2020): a tracker reports a box and a confidence per frame; at a threshold ``tau`` the
  frames with confidence >= ``tau`` count as "the target is here". Tracking precision
  ``Pr(tau)`` is the mean IoU over those frames (IoU 0 where the truth is absent), tracking
  recall ``Re(tau)`` the sum of their IoUs over the frames where the truth is present, and the
  F-score ``2 Pr Re / (Pr + Re)``; the reported figure is the maximum F over ``tau``.
* :func:`absence_detection`, the controller's question: on frames where the target is
  hidden or out of view, how often does the tracker say ``lost`` (recall), and when it says
  ``lost``, how often is the target really hidden (precision).

A truth row is *present* when it is finite with a positive width and height; NaN rows (the
datasets' absent frames) and zero-size rows are absent.
"""

from __future__ import annotations

from typing import Dict, Optional, Sequence

import numpy as np

from siamsa_core.errors import InvalidInputError
from siamsa_core.evaluation.metrics import overlap_ratio


def truth_present(gt_xywh: np.ndarray) -> np.ndarray:
    """``(n,)`` bool: the truth row is finite with positive width and height."""
    gt = np.asarray(gt_xywh, dtype=np.float64)
    return np.all(np.isfinite(gt), axis=1) & (gt[:, 2] > 0) & (gt[:, 3] > 0)


def _checked(gt_xywh, pred_xywh, confidence):
    gt = np.asarray(gt_xywh, dtype=np.float64)
    pred = np.asarray(pred_xywh, dtype=np.float64)
    conf = np.asarray(confidence, dtype=np.float64)
    if gt.ndim != 2 or gt.shape[1] != 4 or pred.shape != gt.shape:
        raise InvalidInputError(f'boxes must both be (n, 4), got {gt.shape} and {pred.shape}')
    if conf.shape != (len(gt),):
        raise InvalidInputError(f'confidence must be ({len(gt)},), got {conf.shape}')
    return gt, pred, conf


def frame_ious(gt_xywh: np.ndarray, pred_xywh: np.ndarray) -> np.ndarray:
    """``(n,)`` IoU per frame; 0 where the truth is absent or the prediction is not a box."""
    gt = np.asarray(gt_xywh, dtype=np.float64)
    pred = np.asarray(pred_xywh, dtype=np.float64)
    present = truth_present(gt)
    valid = present & np.all(np.isfinite(pred), axis=1) & (pred[:, 2] > 0) & (pred[:, 3] > 0)
    ious = np.zeros(len(gt))
    if valid.any():
        ious[valid] = overlap_ratio(gt[valid], pred[valid])
    return ious


def longterm_curves(gt_xywh: np.ndarray, pred_xywh: np.ndarray, confidence: np.ndarray,
                    thresholds: Optional[Sequence[float]] = None) -> Dict[str, object]:
    """VOT long-term precision, recall and F over confidence thresholds (module docstring).

    Args:
        gt_xywh: ``(n, 4)`` truth, ``x, y, w, h`` px; absent frames NaN.
        pred_xywh: ``(n, 4)`` the tracker's boxes.
        confidence: ``(n,)`` the tracker's confidence per frame (higher: more sure the target
            is there); ``-inf`` for a frame it reports no target in.
        thresholds: the ``tau`` values (default: every distinct finite confidence).

    Returns:
        ``thresholds``, ``precision``, ``recall``, ``f_score`` (lists), ``f_max`` and the
        ``tau``, ``precision`` and ``recall`` at it, ``present_frames``.

    Raises:
        InvalidInputError: shapes that do not match, or no frame with the target present.
    """
    gt, pred, conf = _checked(gt_xywh, pred_xywh, confidence)
    present = truth_present(gt)
    if not present.any():
        raise InvalidInputError('the truth has no frame with the target present')
    ious = frame_ious(gt, pred)
    if thresholds is None:
        finite = np.unique(conf[np.isfinite(conf)])
        thresholds = finite if finite.size else np.array([0.0])
    taus = np.asarray(thresholds, dtype=np.float64)
    precision, recall = np.zeros(len(taus)), np.zeros(len(taus))
    for i, tau in enumerate(taus):
        reported = conf >= tau
        precision[i] = ious[reported].mean() if reported.any() else 0.0
        recall[i] = ious[reported & present].sum() / present.sum()
    total = precision + recall
    f_score = np.where(total > 0, 2 * precision * recall / np.where(total > 0, total, 1), 0.0)
    best = int(np.argmax(f_score))
    return {'thresholds': taus.tolist(), 'precision': precision.tolist(),
            'recall': recall.tolist(), 'f_score': f_score.tolist(),
            'f_max': float(f_score[best]), 'tau': float(taus[best]),
            'precision_at_f_max': float(precision[best]),
            'recall_at_f_max': float(recall[best]), 'present_frames': int(present.sum())}


def absence_detection(gt_xywh: np.ndarray, said_lost: np.ndarray,
                      hidden: Optional[np.ndarray] = None) -> Dict[str, Optional[float]]:
    """How well ``lost`` marks the frames where the target cannot be seen.

    Args:
        gt_xywh: ``(n, 4)`` truth (absent frames NaN).
        said_lost: ``(n,)`` bool, the tracker reported ``lost`` on that frame.
        hidden: ``(n,)`` bool, the target cannot be seen (default: the truth is absent); a
            simulator passes its own visibility (fully occluded or out of view).

    Returns:
        ``hidden_frames``, ``lost_frames``, ``recall`` (share of hidden frames said lost) and
        ``precision`` (share of lost frames that are hidden); None where undefined.
    """
    gt = np.asarray(gt_xywh, dtype=np.float64)
    lost = np.asarray(said_lost, dtype=bool)
    hid = ~truth_present(gt) if hidden is None else np.asarray(hidden, dtype=bool)
    if lost.shape != (len(gt),) or hid.shape != (len(gt),):
        raise InvalidInputError(f'said_lost and hidden must be ({len(gt)},) flags')
    both = int(np.sum(lost & hid))
    return {'hidden_frames': int(hid.sum()), 'lost_frames': int(lost.sum()),
            'recall': both / int(hid.sum()) if hid.any() else None,
            'precision': both / int(lost.sum()) if lost.any() else None}
