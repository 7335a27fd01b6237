"""Label assignment on hand-computed cases, and the shared anchor geometry."""

import math

import numpy as np
import torch

from siamsa_core.tracking.anchors import anchors_from_shape, decode_boxes
from siamsa_core.config import ModelConfig
from siamsa_core.network.random_model import build_random_model
from siamsa_core.tracking.tracker import SiamSATracker
from siamsa_core.training.config import LossConfig
from siamsa_core.training.labels import (IGNORE, Grid, box_iou, build_targets, centerness,
                                         edge_distances, sample_labels)

CENTRE = 10 * 21 + 10  # cell (row 10, column 10): the search-crop centre


def _cell(row, col):
    return row * 21 + col


def _targets(target, shape_value=20 / 71, negative=False, cfg=LossConfig()):
    grid = Grid.from_config()
    shape = torch.full((1, 4, 21, 21), shape_value)
    return build_targets(grid, shape, torch.tensor([target], dtype=torch.float32),
                         torch.tensor([negative]), cfg, torch.Generator().manual_seed(0))


def test_grid_is_the_trackers():
    tracker = SiamSATracker(build_random_model(ModelConfig.preset('iros22', 0.25)))
    grid = Grid.from_config(tracker.config)
    assert np.array_equal(grid.x.numpy(), tracker._grid_x.astype(np.float32))
    assert np.array_equal(grid.y.numpy(), tracker._grid_y.astype(np.float32))
    assert grid.x[0] == -80 and grid.x[20] == 80 and grid.y[21] == -72 and grid.scale_px == 71


def test_torch_and_numpy_geometry_agree():
    rng = np.random.default_rng(0)
    shape = rng.uniform(0.1, 1, (4, 441)).astype(np.float32)
    loc = rng.normal(0, 0.2, (4, 441)).astype(np.float32)
    grid = Grid.from_config()
    a_np = anchors_from_shape(shape, grid.x.numpy().astype(np.float64),
                              grid.y.numpy().astype(np.float64), 71)
    a_t = anchors_from_shape(torch.from_numpy(shape)[None], grid.x, grid.y, 71)[0]
    np.testing.assert_allclose(a_t.numpy(), a_np, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(decode_boxes(torch.from_numpy(loc)[None], a_t[None])[0].numpy(),
                               decode_boxes(loc, a_np.astype(np.float32)), rtol=1e-5, atol=1e-3)


def test_edge_distances_and_centerness_by_hand():
    grid = Grid.from_config()
    dist = edge_distances(grid, torch.tensor([[0.0, 0.0, 40.0, 40.0]]))
    assert dist[0, :, CENTRE].tolist() == [20, 20, 20, 20]
    # One cell right: 8 px from the centre; left 28, right 12.
    assert dist[0, :, _cell(10, 11)].tolist() == [28, 12, 20, 20]
    c = centerness(dist)
    assert c[0, CENTRE] == 1
    assert math.isclose(c[0, _cell(10, 11)].item(), math.sqrt(12 / 28), rel_tol=1e-6)
    assert c[0, _cell(10, 13)] == 0  # 24 px right of the centre: outside the 40 px box


def test_cls2_centre_region_and_shape_targets():
    t = _targets([0.0, 0.0, 40.0, 40.0])
    positives = set(torch.nonzero(t.cls2[0] == 1).flatten().tolist())
    # Central half of a 40 px box: |offset| <= 10 px -> cells at -8, 0, 8 on each axis.
    assert positives == {_cell(r, c) for r in (9, 10, 11) for c in (9, 10, 11)}
    assert torch.allclose(t.shape[0, :, CENTRE], torch.full((4,), 20 / 71))
    assert t.weight[0, CENTRE] == 1 and t.weight[0, _cell(10, 13)] == 0


def test_cls1_iou_labels_with_known_anchors():
    # Every anchor a 40x40 box on its cell; target 40x40 at the centre cell.
    t = _targets([0.0, 0.0, 40.0, 40.0])
    assert t.cls1[0, CENTRE] == 1  # IoU 1
    assert t.cls1[0, _cell(10, 11)] == IGNORE  # IoU 32*40 / (3200 - 1280) = 0.667
    iou = box_iou(t.anchors, torch.tensor([[[0.0], [0.0], [40.0], [40.0]]]))
    assert math.isclose(iou[0, _cell(10, 11)].item(), 2 / 3, rel_tol=1e-5)
    assert (t.cls1[0] == 1).sum() == 1
    assert (t.cls1[0] == 0).sum() == 48  # sampled down to 48 negatives
    # loc target of the perfect anchor is zero.
    assert torch.allclose(t.loc[0, :, CENTRE], torch.zeros(4), atol=1e-6)
    # One cell right, the target lies 8 px left of the anchor: dx = -8 / 40.
    assert math.isclose(t.loc[0, 0, _cell(10, 11)].item(), -0.2, rel_tol=1e-5)


def test_negative_pair_has_no_positive_and_no_regression():
    t = _targets([0.0, 0.0, 40.0, 40.0], negative=True)
    assert (t.cls1 == 1).sum() == 0 and (t.cls2 == 1).sum() == 0
    assert t.cls3.sum() == 0 and t.weight.sum() == 0
    assert (t.cls1 == 0).sum() == 48


def test_negative_anchor_sizes_stay_finite():
    t = _targets([0.0, 0.0, 40.0, 40.0], shape_value=-0.5)
    assert torch.isfinite(t.loc).all()


def test_sample_labels_caps_counts_and_is_seeded():
    labels = torch.tensor([[1] * 30 + [0] * 100 + [IGNORE] * 5])
    a = sample_labels(labels, 16, 48, torch.Generator().manual_seed(3))
    b = sample_labels(labels, 16, 48, torch.Generator().manual_seed(3))
    assert torch.equal(a, b)
    assert (a == 1).sum() == 16 and (a == 0).sum() == 48
    assert ((a == 1) <= (labels == 1)).all()
