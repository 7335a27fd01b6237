"""Click-to-track: propose a target box around one clicked pixel (numpy / OpenCV, no ROS).

The operator clicks on the target; the tracker needs a box. :func:`propose_box` asks the
tracker's own network, from several start sizes, and keeps the most convincing answer.

One start (:func:`settle`): a square box of ``start_frac`` times the image's shorter side is put
on the click, the template is cut from it and one search on the same image regresses the
target's box; the box moves to that regression (in log size, by ``gain`` times the difference;
its centre too when ``follow_center``) and the step repeats ``iterations`` times. The network
was trained to regress the whole object from a template of it, and it keeps only part of a
wrong template size (``scripts/size_bias_report.py``), so the iteration walks the size towards
the object's. No single start size suits both a 10 px and a 200 px target, so every size of
``start_fracs`` is settled and each settled box is judged (:class:`Candidate`) by

- ``score``: the tracker's fused score of one step from a template cut at the settled box
  (the confidence tracking would start with);
- ``residual_log``: how far the network still moves a template of the settled box, the norm
  of ``log(regressed (w, h) / (w, h))`` (a box the network regresses onto itself is a fixed
  point: small residual);
- ``agreement``: the IoU of the settled box with OpenCV's GrabCut seeded with it grown by
  ``grabcut_grow`` (the click is sure foreground; the bounding box of the foreground component
  that holds the click), 0 when GrabCut finds nothing.

The candidate with the highest ``score_weight * score + agreement_weight * agreement -
residual_weight * residual_log`` is chosen (ties: the earlier start). With ``refine='grabcut'``
its GrabCut box replaces it when that box is plausible (area within ``grabcut_min_ratio`` ..
``grabcut_max_ratio`` of the network's box). When the chosen candidate's score is below
``min_score`` the click gave no confident box: :class:`~siamsa_core.errors.NoProposalError`
is raised (the node then reports the click as rejected rather than tracking a bad box).

Settings were chosen on the ``train`` and ``train_extra`` sequences only (never on ``val``);
``scripts/click_proposal_report.py --tune`` prints the comparison, docs/operator.md the rule
and the figures.

Boxes are ``(x, y, w, h)`` in image px, pixel edges at integers (``msg_conventions.md``); the
click ``(u, v)`` is a position in the same continuous coordinates (a viewer's rounded pixel
index is within half a pixel of it, far below the accuracy of any proposal).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from siamsa_core.errors import ConfigError, InvalidInputError, NoProposalError
from siamsa_core.tracking.validation import check_image_bgr

REFINE_CHOICES = ('none', 'grabcut')


@dataclass(frozen=True)
class ProposalConfig:
    """Settings of :func:`propose_box` (defaults: chosen on train / train_extra, see module).

    ``start_fracs``: sides of the start boxes as shares of the image's shorter side, one
    settled candidate each; ``iterations``: template-and-search rounds per start (each costs
    about one tracker init plus one search); ``gain``: share of the log-size difference to the
    regressed box taken per round (1: take the regression as is; above 1 over-relaxes against
    the network's habit of keeping the template's size); ``follow_center``: move the centre to
    the regressed one too (never so far that the click leaves the box); ``min_size_px``:
    smallest side. ``score_weight``, ``agreement_weight``, ``residual_weight``: the choice
    among the candidates; ``min_score``: below it no box is proposed (``-inf``: never
    refused). ``refine``: ``none`` or ``grabcut`` (module docstring).
    """

    start_fracs: Tuple[float, ...] = (0.03, 0.16, 0.24)
    iterations: int = 4
    gain: float = 1.5
    follow_center: bool = True
    min_size_px: float = 4.0
    score_weight: float = 1.0
    agreement_weight: float = 1.0
    residual_weight: float = 1.0
    min_score: float = float('-inf')
    refine: str = 'none'
    grabcut_grow: float = 1.4
    grabcut_iterations: int = 3
    grabcut_min_ratio: float = 0.3
    grabcut_max_ratio: float = 3.0

    def __post_init__(self) -> None:
        fracs = tuple(float(f) for f in self.start_fracs)
        object.__setattr__(self, 'start_fracs', fracs)
        if not 1 <= len(fracs) <= 12 or not all(0.0 < f <= 1.0 for f in fracs):
            raise ConfigError(f'start_fracs must be 1 to 12 values in (0, 1], got {fracs}')
        if not 0 <= self.iterations <= 20:
            raise ConfigError(f'iterations must be in [0, 20], got {self.iterations}')
        if not 0.0 < self.gain <= 3.0:
            raise ConfigError(f'gain must be in (0, 3], got {self.gain}')
        if not self.min_size_px >= 1.0:
            raise ConfigError(f'min_size_px must be >= 1, got {self.min_size_px}')
        for name in ('score_weight', 'agreement_weight', 'residual_weight'):
            if not 0.0 <= getattr(self, name) <= 100.0:
                raise ConfigError(f'{name} must be in [0, 100], got {getattr(self, name)}')
        if np.isnan(self.min_score) or self.min_score == float('inf'):
            raise ConfigError(f'min_score must be a number or -inf, got {self.min_score}')
        if self.refine not in REFINE_CHOICES:
            raise ConfigError(f'refine must be one of {REFINE_CHOICES}, got {self.refine!r}')
        if not 1.0 <= self.grabcut_grow <= 4.0:
            raise ConfigError(f'grabcut_grow must be in [1, 4], got {self.grabcut_grow}')

    def replace(self, **changes) -> 'ProposalConfig':
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Candidate:
    """One settled start: the network's box and what judges it (module docstring).

    ``box_xywh``: float64 ``(4,)`` image px; ``score``: fused tracker score (not a
    probability; NaN when the network gives none); ``residual_log``: norm of the log size
    change the network still asks for (>= 0, ``inf`` when none); ``grabcut_xywh``: GrabCut's
    box float64 ``(4,)`` or None; ``agreement``: IoU of the two boxes in [0, 1].
    """

    start_frac: float
    box_xywh: np.ndarray
    score: float
    residual_log: float
    grabcut_xywh: Optional[np.ndarray]
    agreement: float

    def merit(self, config: ProposalConfig) -> float:
        """The choice's value of this candidate under ``config`` (NaN scores lose)."""
        value = (config.score_weight * (self.score if np.isfinite(self.score) else -1e9)
                 + config.agreement_weight * self.agreement
                 - config.residual_weight * min(self.residual_log, 1e3))
        return float(value)


def _rect(center_xy, size_wh, shape) -> Tuple[int, int, int, int]:
    """Integer ``(x0, y0, x1, y1)`` of a box clipped to the image (at least one pixel)."""
    h_img, w_img = shape[:2]
    x0 = int(np.clip(np.floor(center_xy[0] - size_wh[0] / 2), 0, w_img - 1))
    y0 = int(np.clip(np.floor(center_xy[1] - size_wh[1] / 2), 0, h_img - 1))
    x1 = int(np.clip(np.ceil(center_xy[0] + size_wh[0] / 2), x0 + 1, w_img))
    y1 = int(np.clip(np.ceil(center_xy[1] + size_wh[1] / 2), y0 + 1, h_img))
    return x0, y0, x1, y1


def _iou_xywh(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two ``(x, y, w, h)`` boxes (0 for empty ones)."""
    iw = min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0])
    ih = min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1])
    inter = max(iw, 0.0) * max(ih, 0.0)
    union = a[2] * a[3] + b[2] * b[3] - inter
    return float(inter / union) if union > 0 else 0.0


def network_box(tracker: Any, image: np.ndarray, click_xy: Tuple[float, float],
                config: ProposalConfig, start_frac: Optional[float] = None) -> np.ndarray:
    """The network's box ``(x, y, w, h)`` float64 after ``config.iterations`` rounds.

    ``tracker``: anything with :meth:`~siamsa_core.SiamSATracker.start` and
    :meth:`~siamsa_core.SiamSATracker.search_box` (the node's own tracker); ``start_frac``:
    the start size (default: ``config.start_fracs[0]``).
    """
    h_img, w_img = image.shape[:2]
    frac = config.start_fracs[0] if start_frac is None else start_frac
    side = max(config.min_size_px, frac * min(h_img, w_img))
    center = np.array(click_xy, np.float64)
    size = np.array([side, side])
    for _ in range(config.iterations):
        state = tracker.start(image, (center[0] - size[0] / 2, center[1] - size[1] / 2,
                                      size[0], size[1]))
        found = tracker.search_box(state, image)
        if not (np.all(np.isfinite(found)) and found[2] > 0 and found[3] > 0):
            break  # the network has no answer here: keep the last box
        size = np.exp(np.log(size) + config.gain * (np.log(found[2:]) - np.log(size)))
        size = np.clip(size, config.min_size_px, [w_img, h_img])
        if config.follow_center:
            # The tracker's centre is in pixel-centre coordinates (x + (w - 1) / 2): + 0.5.
            moved = state.center_xy + found[:2] + 0.5
            center = np.clip(moved, np.asarray(click_xy) - size / 2 + 0.5,
                             np.asarray(click_xy) + size / 2 - 0.5)
    return np.array([center[0] - size[0] / 2, center[1] - size[1] / 2, size[0], size[1]])


def _grabcut_box(image_bgr: np.ndarray, click_xy: Sequence[float], box_xywh: np.ndarray,
                 config: ProposalConfig):
    """GrabCut seeded with ``box_xywh`` (and the click as sure foreground) in a crop around it;
    the bounding box ``(x, y, w, h)`` of the foreground component holding the click, or None."""
    import cv2

    x, y, w, h = box_xywh
    center = (x + w / 2, y + h / 2)
    cx0, cy0, cx1, cy1 = _rect(center, (w * 2.0 + 8, h * 2.0 + 8), image_bgr.shape)
    crop = np.ascontiguousarray(image_bgr[cy0:cy1, cx0:cx1])
    # GrabCut on a crop of at most ~160 px per side: its cost grows with the pixels.
    factor = min(1.0, 160.0 / max(crop.shape[:2]))
    if factor < 1.0:
        crop = cv2.resize(crop, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA)
    rx0 = int(np.clip(np.floor((x - cx0) * factor), 0, crop.shape[1] - 2))
    ry0 = int(np.clip(np.floor((y - cy0) * factor), 0, crop.shape[0] - 2))
    rx1 = int(np.clip(np.ceil((x + w - cx0) * factor), rx0 + 2, crop.shape[1]))
    ry1 = int(np.clip(np.ceil((y + h - cy0) * factor), ry0 + 2, crop.shape[0]))
    if rx0 == 0 and ry0 == 0 and rx1 == crop.shape[1] and ry1 == crop.shape[0]:
        return None  # no background left to learn from
    mask = np.full(crop.shape[:2], cv2.GC_BGD, np.uint8)
    mask[ry0:ry1, rx0:rx1] = cv2.GC_PR_FGD
    px = int(np.clip((click_xy[0] - cx0) * factor, 0, crop.shape[1] - 1))
    py = int(np.clip((click_xy[1] - cy0) * factor, 0, crop.shape[0] - 1))
    mask[py, px] = cv2.GC_FGD
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    try:
        cv2.grabCut(crop, mask, None, bgd, fgd, config.grabcut_iterations,
                    cv2.GC_INIT_WITH_MASK)
    except cv2.error:
        return None
    foreground = ((mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)).astype(np.uint8)
    count, components = cv2.connectedComponents(foreground, connectivity=8)
    label = components[py, px]
    if count < 2 or label == 0:
        return None
    ys, xs = np.nonzero(components == label)
    gx0, gy0 = xs.min() / factor + cx0, ys.min() / factor + cy0
    gx1, gy1 = (xs.max() + 1) / factor + cx0, (ys.max() + 1) / factor + cy0
    return np.array([gx0, gy0, gx1 - gx0, gy1 - gy0])


def settle(tracker: Any, image: np.ndarray, click_xy: Tuple[float, float],
           config: ProposalConfig, start_frac: float) -> Candidate:
    """The :class:`Candidate` of one start size (module docstring): the network's settled box,
    then one template at it, one search (residual) and one step (score), and GrabCut.

    ``tracker`` also needs :meth:`~siamsa_core.SiamSATracker.step`; ``image`` is checked
    ``(H, W, 3)`` uint8 BGR.
    """
    box = network_box(tracker, image, click_xy, config, start_frac)
    state = tracker.start(image, tuple(box))
    with np.errstate(invalid='ignore', divide='ignore'):
        found = np.asarray(tracker.search_box(state, image), np.float64)
        residual = float(np.linalg.norm(np.log(found[2:] / box[2:])))
    if not np.isfinite(residual):
        residual = float('inf')
    _, result = tracker.step(state, image)
    grown = box[2:] * config.grabcut_grow
    seed = np.concatenate([box[:2] + box[2:] / 2 - grown / 2, grown])
    grabcut = _grabcut_box(image, click_xy, seed, config)
    agreement = 0.0 if grabcut is None else _iou_xywh(box, grabcut)
    return Candidate(float(start_frac), box, float(result.score), residual, grabcut, agreement)


def choose(candidates: Sequence[Candidate], config: ProposalConfig) -> Candidate:
    """The candidate of highest :meth:`Candidate.merit` (the earliest among equals)."""
    if not candidates:
        raise InvalidInputError('no proposal candidates to choose from')
    merits = [c.merit(config) for c in candidates]
    return candidates[int(np.argmax(merits))]


def finish(candidate: Candidate, image_wh: Tuple[int, int], config: ProposalConfig
           ) -> Tuple[float, float, float, float]:
    """The proposed box of the chosen ``candidate``: GrabCut's when ``refine='grabcut'`` and
    plausible, clipped to the ``(W, H)`` px image. Raises :class:`NoProposalError` when its
    score is below ``config.min_score``."""
    if not (candidate.score >= config.min_score):
        raise NoProposalError(f'no confident box around the click: the best candidate\'s '
                              f'score {candidate.score:.3f} is below min_score '
                              f'{config.min_score:.3f}; click again or drag a box')
    box = candidate.box_xywh
    if config.refine == 'grabcut' and candidate.grabcut_xywh is not None:
        refined = candidate.grabcut_xywh
        ratio = refined[2] * refined[3] / (box[2] * box[3])
        if config.grabcut_min_ratio <= ratio <= config.grabcut_max_ratio:
            box = refined
    w_img, h_img = image_wh
    x0, y0 = max(0.0, box[0]), max(0.0, box[1])
    x1, y1 = min(float(w_img), box[0] + box[2]), min(float(h_img), box[1] + box[3])
    return (float(x0), float(y0), float(max(x1 - x0, 1.0)), float(max(y1 - y0, 1.0)))


def candidates_for(image_bgr: np.ndarray, click_xy: Sequence[float], tracker: Any,
                   config: ProposalConfig) -> List[Candidate]:
    """One :class:`Candidate` per size of ``config.start_fracs``, after checking the image and
    the click (:class:`InvalidInputError` for a click not finite or outside the image)."""
    image = check_image_bgr(image_bgr)
    u, v = (float(c) for c in click_xy)
    h_img, w_img = image.shape[:2]
    if not (np.isfinite(u) and np.isfinite(v)) or not (0 <= u < w_img and 0 <= v < h_img):
        raise InvalidInputError(f'click ({u}, {v}) px is outside the {w_img}x{h_img} image')
    return [settle(tracker, image, (u, v), config, frac) for frac in config.start_fracs]


def propose_box(image_bgr: np.ndarray, click_xy: Sequence[float], tracker: Any,
                config: Optional[ProposalConfig] = None) -> Tuple[float, float, float, float]:
    """A box ``(x, y, w, h)`` px around the clicked position ``click_xy = (u, v)`` px.

    ``image_bgr``: ``(H, W, 3)`` uint8 BGR; ``tracker``: the tracker whose network proposes
    (see :func:`settle`); ``config``: default :class:`ProposalConfig`. The box is clipped to
    the image. Raises :class:`InvalidInputError` for a click that is not finite or lies
    outside the image, :class:`NoProposalError` when no candidate reaches ``min_score``.
    """
    config = config or ProposalConfig()
    candidates = candidates_for(image_bgr, click_xy, tracker, config)
    h_img, w_img = np.asarray(image_bgr).shape[:2]
    return finish(choose(candidates, config), (w_img, h_img), config)
