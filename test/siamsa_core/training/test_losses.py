"""Each training loss on a case with a known value, sign or gradient."""

import math

import torch

from siamsa_core.training.config import LossConfig
from siamsa_core.training.labels import IGNORE, Targets
from siamsa_core.training.losses import (balanced_cross_entropy, centre_bce, compute_losses,
                                         iou_loss, shape_loss, weighted_l1)


def test_balanced_cross_entropy_values():
    logits = torch.zeros(1, 2, 2, 2, requires_grad=True)
    labels = torch.tensor([[1, 0, 0, IGNORE]])
    loss = balanced_cross_entropy(logits, labels)
    assert math.isclose(loss.item(), math.log(2), rel_tol=1e-6)
    loss.backward()
    flat = logits.grad.flatten(2)[0]
    # Positive cell pushes foreground up, negatives push it down, the ignored cell is untouched.
    assert flat[1, 0] < 0 and flat[1, 1] > 0 and flat[1, 2] > 0 and flat[:, 3].eq(0).all()
    confident = torch.tensor([[-9.0, 9.0, 9.0, 0.0], [9.0, -9.0, -9.0, 0.0]]).view(1, 2, 2, 2)
    assert balanced_cross_entropy(confident, labels) < 1e-6


def test_cross_entropy_without_labels_is_zero_with_gradient_path():
    logits = torch.randn(1, 2, 2, 2, requires_grad=True)
    loss = balanced_cross_entropy(logits, torch.full((1, 4), IGNORE))
    assert loss.item() == 0
    loss.backward()
    assert logits.grad is not None


def test_centre_bce_value():
    loss = centre_bce(torch.zeros(1, 1, 2, 2), torch.tensor([[1.0, 0.0, 0.5, 0.25]]))
    assert math.isclose(loss.item(), math.log(2), rel_tol=1e-6)


def test_weighted_l1_value():
    pred = torch.zeros(1, 4, 3)
    target = torch.ones(1, 4, 3)
    target[0, :, 2] = 100.0  # weight 0: ignored
    weight = torch.tensor([[1.0, 3.0, 0.0]])
    assert math.isclose(weighted_l1(pred, target, weight).item(), 4.0, rel_tol=1e-6)
    # A NaN on a zero-weight cell is ignored too.
    pred[0, :, 2] = float('nan')
    assert math.isclose(weighted_l1(pred, target, weight).item(), 4.0, rel_tol=1e-6)


def test_iou_loss_values():
    target = torch.tensor([[0.0, 0.0, 40.0, 40.0]])
    same = torch.tensor([[[0.0], [0.0], [40.0], [40.0]]])
    assert iou_loss(same, target, torch.ones(1, 1)).item() < 1e-6
    half = torch.tensor([[[20.0], [0.0], [40.0], [40.0]]])  # IoU 800 / 2400
    assert math.isclose(iou_loss(half, target, torch.ones(1, 1)).item(), 2 / 3, rel_tol=1e-5)


def test_shape_loss_gradient_sign():
    pred = torch.full((1, 4, 1), 0.5, requires_grad=True)
    target = torch.full((1, 4, 1), 0.3)
    loss = shape_loss(pred, target, torch.ones(1, 1))
    # |d| = 0.2 > beta = 1/9: linear part, 4 * (0.2 - beta / 2).
    assert math.isclose(loss.item(), 4 * (0.2 - 0.5 / 9), rel_tol=1e-5)
    loss.backward()
    assert (pred.grad > 0).all()


def _zero_outputs_one_positive():
    """All-zero head outputs and targets with one positive cell (cell 0) of 441, box 40x40."""
    n, k = 1, 441
    outputs = {'cls1': torch.zeros(n, 2, 21, 21), 'cls2': torch.zeros(n, 2, 21, 21),
               'cls3': torch.zeros(n, 1, 21, 21), 'loc': torch.zeros(n, 4, 21, 21),
               'shape': torch.zeros(n, 4, 21, 21)}
    labels = torch.zeros(n, k, dtype=torch.long)
    labels[0, 0] = 1
    anchors = torch.zeros(n, 4, k)
    anchors[:, 2:] = 40.0
    targets = Targets(labels, labels, torch.zeros(n, k), torch.full((n, 4, k), 0.1),
                      torch.full((n, 4, k), 0.5), torch.ones(n, k), anchors)
    return outputs, targets


def test_total_uses_the_release_weights():
    outputs, targets = _zero_outputs_one_positive()
    cfg = LossConfig()
    losses = compute_losses(outputs, targets, torch.tensor([[0.0, 0.0, 40.0, 40.0]]), cfg)
    assert math.isclose(losses['cls1'].item(), math.log(2), rel_tol=1e-5)
    assert math.isclose(losses['l1'].item(), 2.0, rel_tol=1e-5)
    assert losses['iou'].item() < 1e-6
    cls = 0.8 * losses['cls1'] + 1.3 * losses['cls2'] + 1.1 * losses['cls3']
    loc = 1.5 * losses['l1'] + 1.0 * losses['iou']
    expected = 2.2 * loc + 1.0 * cls + 1.8 * losses['shape']
    assert math.isclose(losses['total'].item(), expected.item(), rel_tol=1e-6)


def test_prior_loss_is_the_balanced_ce_of_the_prior_alone():
    outputs, targets = _zero_outputs_one_positive()
    box = torch.tensor([[0.0, 0.0, 40.0, 40.0]])
    cfg = LossConfig(prior_weight=2.0)
    without = compute_losses(outputs, targets, box, cfg)
    assert 'prior' not in without
    prior = torch.full((1, 1, 21, 21), -1.0)
    prior.view(-1)[0] = 3.0
    losses = compute_losses(dict(outputs, prior=prior), targets, box, cfg)
    # Positive cell: -log sigmoid(3); negatives: -log(1 - sigmoid(-1)); balanced halves.
    expected = 0.5 * math.log1p(math.exp(-3.0)) + 0.5 * math.log1p(math.exp(-1.0))
    assert math.isclose(losses['prior'].item(), expected, rel_tol=1e-5)
    assert math.isclose(losses['total'].item(), without['total'].item() + 2.0 * expected,
                        rel_tol=1e-6)
