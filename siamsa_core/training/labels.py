"""Training targets of every head, on the 21x21 score map (spec section 8).

All functions work on batches of torch tensors. Positions are search-crop px relative to the
crop centre (the frame of :mod:`siamsa_core.tracking.anchors`); ``K = 21 * 21`` cells,
row-major; target boxes are ``(N, 4)`` ``(cx, cy, w, h)``; ``negative`` ``(N,)`` bool marks
pairs whose search region does not hold the template's object (no positive labels, no
regression).

Choices where the spec leaves details open (chosen to train well; documented here once):
- ``cls2`` positives: cells inside the central ``center_region`` fraction (0.5) of the target box;
  every other cell is negative.
- ``cls3`` target: FCOS-style centre-ness ``sqrt(min(l,r)/max(l,r) * min(t,b)/max(t,b))`` inside
  the box, 0 outside; BCE over all cells.
- ``shape`` and ``loc`` are learned on cells inside the box (``shape_region`` 1.0), weighted by
  centre-ness (cells near the centre matter most, as their anchors are picked by the tracker).
- ``cls1``: IoU of each APN anchor (from the *detached* predicted shape) with the target:
  > 0.86 positive, <= 0.6 negative, else ignored; 16 positives / 48 negatives sampled per pair.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Union

import torch

from siamsa_core.tracking.anchors import anchors_from_shape, grid_xy_px
from siamsa_core.config import TrackerConfig
from siamsa_core.training.config import LossConfig

IGNORE = -1


@dataclass
class Grid:
    """Score-map geometry of the tracker config (one source of truth with the tracker)."""

    x: torch.Tensor
    y: torch.Tensor
    size: int
    scale_px: float

    @classmethod
    def from_config(cls, config: Optional[TrackerConfig] = None,
                    device: Union[str, torch.device] = 'cpu') -> 'Grid':
        """Cell centres ``(K,)`` float32 of ``config`` (the released tracker by default)."""
        cfg = config or TrackerConfig()
        gx, gy = grid_xy_px(cfg.score_size, cfg.stride, cfg.grid_offset_px)
        as_tensor = lambda a: torch.as_tensor(a, dtype=torch.float32, device=device)  # noqa
        return cls(as_tensor(gx), as_tensor(gy), cfg.score_size, float(cfg.anchor_scale_px))


def edge_distances(grid: Grid, target: torch.Tensor) -> torch.Tensor:
    """Distances ``(N, 4, K)`` left/right/top/bottom from each cell to the target's edges, px."""
    cx, cy, w, h = (v[:, None] for v in target.unbind(-1))
    x1, y1, x2, y2 = cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2
    return torch.stack([grid.x - x1, x2 - grid.x, grid.y - y1, y2 - grid.y], dim=1)


def centerness(dist: torch.Tensor) -> torch.Tensor:
    """Centre-ness ``(N, K)`` in [0, 1] from edge distances; 0 outside the box."""
    inside = (dist > 0).all(dim=1)
    d = dist.clamp(min=1e-6)
    lr = torch.minimum(d[:, 0], d[:, 1]) / torch.maximum(d[:, 0], d[:, 1])
    tb = torch.minimum(d[:, 2], d[:, 3]) / torch.maximum(d[:, 2], d[:, 3])
    return torch.where(inside, torch.sqrt(lr * tb), torch.zeros_like(lr))


def region_mask(grid: Grid, target: torch.Tensor, fraction: float) -> torch.Tensor:
    """``(N, K)`` bool: cells inside the central ``fraction`` of the target box."""
    cx, cy, w, h = (v[:, None] for v in target.unbind(-1))
    return (((grid.x - cx).abs() <= fraction * w / 2)
            & ((grid.y - cy).abs() <= fraction * h / 2))


def box_iou(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """IoU of centre boxes ``(N, 4, K)`` with ``(N, 4, K)`` (or ``(N, 4, 1)``), continuous."""
    ax1, ay1, ax2, ay2 = _edges_nk(a)
    bx1, by1, bx2, by2 = _edges_nk(b)
    iw = (torch.minimum(ax2, bx2) - torch.maximum(ax1, bx1)).clamp(min=0)
    ih = (torch.minimum(ay2, by2) - torch.maximum(ay1, by1)).clamp(min=0)
    inter = iw * ih
    area_a = (ax2 - ax1).clamp(min=0) * (ay2 - ay1).clamp(min=0)
    area_b = (bx2 - bx1).clamp(min=0) * (by2 - by1).clamp(min=0)
    union = area_a + area_b - inter
    return inter / union.clamp(min=1e-6)


def _edges_nk(boxes: torch.Tensor):
    cx, cy, w, h = boxes[:, 0], boxes[:, 1], boxes[:, 2], boxes[:, 3]
    return cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2


def anchors(grid: Grid, shape: torch.Tensor) -> torch.Tensor:
    """APN anchors ``(N, 4, K)`` ``(cx, cy, w, h)`` from the shape map ``(N, 4, S, S)``."""
    return anchors_from_shape(shape.flatten(2), grid.x, grid.y, grid.scale_px)


def sample_labels(labels: torch.Tensor, positives: int, negatives: int,
                  generator: torch.Generator) -> torch.Tensor:
    """Keep at most ``positives`` 1s and ``negatives`` 0s per row at random; the rest IGNORE."""
    out = torch.full_like(labels, IGNORE)
    for row in range(labels.shape[0]):
        for value, limit in ((1, positives), (0, negatives)):
            where = torch.nonzero(labels[row] == value).flatten()
            if where.numel() > limit:
                keep = torch.randperm(where.numel(), generator=generator)[:limit]
                where = where[keep.to(where.device)]
            out[row, where] = value
    return out


@dataclass
class Targets:
    """Labels of one batch (``N`` pairs, ``K`` cells).

    Attributes:
        cls1: ``(N, K)`` long, 1 / 0 / IGNORE (sampled anchor IoU labels).
        cls2: ``(N, K)`` long, 1 / 0 (centre region).
        cls3: ``(N, K)`` float centre-ness in [0, 1].
        shape: ``(N, 4, K)`` true edge distances / ``scale_px``.
        loc: ``(N, 4, K)`` ``(dx, dy, log dw, log dh)`` of the target w.r.t. each anchor.
        weight: ``(N, K)`` regression weight (centre-ness inside the box, 0 for negatives).
        anchors: ``(N, 4, K)`` the (detached) anchors used.
    """

    cls1: torch.Tensor
    cls2: torch.Tensor
    cls3: torch.Tensor
    shape: torch.Tensor
    loc: torch.Tensor
    weight: torch.Tensor
    anchors: torch.Tensor


def previous_anchors(grid: Grid, anchor_wh: torch.Tensor) -> torch.Tensor:
    """Anchors ``(N, 4, K)`` of ``box_anchor='previous'``: every cell centre with the size
    ``anchor_wh (N, 2)`` (the previous box in search-crop px), as the tracker builds them."""
    n, k = anchor_wh.shape[0], grid.x.numel()
    centres = torch.stack([grid.x, grid.y]).to(anchor_wh)[None].expand(n, 2, k)
    return torch.cat([centres, anchor_wh.float()[:, :, None].expand(n, 2, k)], dim=1)


def build_targets(grid: Grid, shape_pred: torch.Tensor, target: torch.Tensor,
                  negative: torch.Tensor, cfg: LossConfig,
                  generator: torch.Generator,
                  anchor_wh: Optional[torch.Tensor] = None) -> Targets:
    """All labels of a batch.

    Args:
        grid: score-map geometry.
        shape_pred: ``(N, 4, S, S)`` SA-APN output (detached here).
        target: ``(N, 4)`` ``(cx, cy, w, h)`` px relative to the search-crop centre.
        negative: ``(N,)`` bool.
        cfg: thresholds and sample counts.
        generator: drives the cls1 sampling (seeded by the training loop).
        anchor_wh: ``(N, 2)`` previous-box sizes, search-crop px, for
            ``box_anchor='previous'``: ``loc`` is then relative to them, and ``cls1`` labels
            come from the IoU of the target-sized box at each cell (a position label; the
            size error is the regression's job). None: the SA-APN anchors (the release).
    """
    target = target.float()
    positive = (~negative.bool())[:, None]
    dist = edge_distances(grid, target)
    centre = centerness(dist) * positive
    cls2 = (region_mask(grid, target, cfg.center_region) & positive).long()
    weight = centre * region_mask(grid, target, cfg.shape_region)

    anchor_boxes = (anchors(grid, shape_pred.detach().float()) if anchor_wh is None
                    else previous_anchors(grid, anchor_wh))
    # Untrained APNs can predict negative sizes; a 1 px floor keeps log targets finite.
    anchor_boxes = torch.cat([anchor_boxes[:, :2], anchor_boxes[:, 2:].clamp(min=1.0)], dim=1)
    label_boxes = anchor_boxes if anchor_wh is None else torch.cat(
        [anchor_boxes[:, :2], target[:, 2:, None].expand_as(anchor_boxes[:, 2:])], dim=1)
    iou = box_iou(label_boxes, target[:, :, None])
    cls1 = torch.full_like(cls2, IGNORE)
    cls1[iou <= cfg.negative_iou] = 0
    cls1[(iou > cfg.positive_iou) & positive] = 1
    cls1[~positive.expand_as(cls1)] = 0
    cls1 = sample_labels(cls1, cfg.positives, cfg.negatives, generator)

    t = target[:, :, None]
    loc = torch.stack([(t[:, 0] - anchor_boxes[:, 0]) / anchor_boxes[:, 2],
                       (t[:, 1] - anchor_boxes[:, 1]) / anchor_boxes[:, 3],
                       torch.log(t[:, 2] / anchor_boxes[:, 2]),
                       torch.log(t[:, 3] / anchor_boxes[:, 3])], dim=1)
    return Targets(cls1, cls2, centre, dist / grid.scale_px, loc, weight, anchor_boxes)
