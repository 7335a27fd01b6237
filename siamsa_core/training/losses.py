"""Losses of every SiamSA head and their weighted total (spec section 8).

Inputs are the network outputs of :meth:`siamsa_core.SiamSA.forward` and the
:class:`siamsa_core.training.labels.Targets` of the batch. Every loss is a mean that is 0 (with a
gradient path) when no cell carries its label, so a batch of negative pairs is valid.
"""

from __future__ import annotations

from typing import Dict

import torch
import torch.nn.functional as F

from siamsa_core.network.model import PRIOR_OUTPUT
from siamsa_core.tracking.anchors import decode_boxes
from siamsa_core.training.config import LossConfig
from siamsa_core.training.labels import IGNORE, Targets, box_iou


def _flat_logits(logits: torch.Tensor) -> torch.Tensor:
    """``(N, C, S, S)`` -> ``(N, K, C)``."""
    return logits.flatten(2).transpose(1, 2)


def _masked_ce(logits: torch.Tensor, labels: torch.Tensor, value: int) -> torch.Tensor:
    mask = labels == value
    if not mask.any():
        return logits.sum() * 0.0
    return F.cross_entropy(logits[mask], labels[mask])


def balanced_cross_entropy(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Two-class CE, the mean of the positive-cell and negative-cell averages (pysot's
    ``select_cross_entropy_loss``); IGNORE cells do not count.

    Args:
        logits: ``(N, 2, S, S)``, channel 1 foreground.
        labels: ``(N, K)`` long in {1, 0, IGNORE}.
    """
    flat = _flat_logits(logits.float())
    return 0.5 * _masked_ce(flat, labels, 1) + 0.5 * _masked_ce(flat, labels, 0)


def centre_bce(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """BCE-with-logits of the ``cls3`` map ``(N, 1, S, S)`` against centre-ness ``(N, K)``."""
    return F.binary_cross_entropy_with_logits(logits.float().flatten(1), target)


def _weighted_mean(values: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``sum(values * weight) / sum(weight)``, 0 when the weights are all 0."""
    total = weight.sum()
    # where(): a diverging value on a zero-weight cell must not turn the sum into NaN.
    values = torch.where(weight > 0, values, torch.zeros_like(values))
    return (values * weight).sum() / total.clamp(min=1e-6)


def weighted_l1(pred: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """L1 over the 4 channels of ``(N, 4, K)`` offsets, averaged with ``(N, K)`` weights."""
    return _weighted_mean((pred - target).abs().sum(dim=1), weight)


def iou_loss(pred_boxes: torch.Tensor, target: torch.Tensor,
             weight: torch.Tensor) -> torch.Tensor:
    """``1 - IoU`` of decoded boxes ``(N, 4, K)`` with the target ``(N, 4)``, weighted.

    ``1 - IoU`` (rather than ``-log IoU``) stays bounded for the poor boxes of early training.
    """
    iou = box_iou(pred_boxes, target[:, :, None].float())
    return _weighted_mean(1.0 - iou, weight)


def shape_loss(pred: torch.Tensor, target: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Smooth-L1 (beta 1/9, units of 71 px) between the APN distances and the true ones."""
    per_cell = F.smooth_l1_loss(pred, target, beta=1.0 / 9, reduction='none').sum(dim=1)
    return _weighted_mean(per_cell, weight)


def compute_losses(outputs: Dict[str, torch.Tensor], targets: Targets, target_boxes: torch.Tensor,
                   cfg: LossConfig) -> Dict[str, torch.Tensor]:
    """Every head's loss and ``total`` (the release's weights, see :class:`LossConfig`)."""
    loc = outputs['loc'].float().flatten(2)
    losses = {
        'cls1': balanced_cross_entropy(outputs['cls1'], targets.cls1),
        'cls2': balanced_cross_entropy(outputs['cls2'], targets.cls2),
        'cls3': centre_bce(outputs['cls3'], targets.cls3),
        'l1': weighted_l1(loc, targets.loc, targets.weight),
        'iou': iou_loss(decode_boxes(loc, targets.anchors), target_boxes, targets.weight),
        'shape': shape_loss(outputs['shape'].float().flatten(2), targets.shape, targets.weight),
    }
    losses['cls'] = (cfg.cls1_weight * losses['cls1'] + cfg.cls2_weight * losses['cls2']
                     + cfg.cls3_weight * losses['cls3'])
    losses['loc'] = cfg.l1_weight * losses['l1'] + cfg.iou_weight * losses['iou']
    losses['total'] = (cfg.loc_weight * losses['loc'] + cfg.cls_weight * losses['cls']
                       + cfg.shape_weight * losses['shape'])
    prior = outputs.get(PRIOR_OUTPUT)
    if prior is not None:
        # The prior as the foreground logit of a two-class map (background logit 0).
        two_class = torch.cat((torch.zeros_like(prior), prior), dim=1)
        losses['prior'] = balanced_cross_entropy(two_class, targets.cls1)
        losses['total'] = losses['total'] + cfg.prior_weight * losses['prior']
    return losses


__all__ = ['IGNORE', 'balanced_cross_entropy', 'centre_bce', 'compute_losses', 'iou_loss',
           'shape_loss', 'weighted_l1']
